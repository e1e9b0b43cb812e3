// nerfcl <command> [options]: dispatches to the registered subcommands; the only place that turns
// exceptions into a message and a non-zero exit.
#include <algorithm>
#include <cxxopts.hpp>
#include <exception>
#include <iostream>

#include "command.h"
#include "session.h"

namespace nerfcl::app {
std::map<std::string, Command>& command_table() {
  static std::map<std::string, Command> table;
  return table;
}
}  // namespace nerfcl::app

namespace {
void print_usage() {
  std::cout << "nerfcl: NeRF training and rendering on any OpenCL device\n\nusage: nerfcl <command> [options]\n\n"
            << "commands:\n";
  std::size_t width = 0;
  for (const auto& entry : nerfcl::app::command_table()) width = std::max(width, entry.first.size());
  for (const auto& [name, command] : nerfcl::app::command_table())
    std::cout << "  " << name << std::string(width + 2 - name.size(), ' ') << command.summary << "\n";
  std::cout << "\n`nerfcl <command> --help` describes each command's options.\n";
}
}  // namespace

int main(int argc, char** argv) {
  auto& table = nerfcl::app::command_table();
  if (argc < 2) {
    // No command: the usage, never a run nobody asked for (the main job is `nerfcl train`).
    print_usage();
    return 1;
  }
  const std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    print_usage();
    return 0;
  }
  auto it = table.find(name);
  if (it == table.end()) {
    std::cerr << "nerfcl: unknown command '" << name << "'\n";
    print_usage();
    return 1;
  }
  std::string program = "nerfcl " + name;
  argv[1] = program.data();
  try {
    return it->second.run(argc - 1, argv + 1);
  } catch (const cxxopts::exceptions::exception& error) {
    std::cerr << program << ": invalid options: " << error.what() << "\n(see `" << program << " --help`)\n";
    nerfcl::app::end_ranks_on_error(1);
    return 1;
  } catch (const std::exception& error) {
    std::cerr << program << ": error: " << error.what() << "\n";
    nerfcl::app::end_ranks_on_error(1);  // under mpirun: the other ranks would wait in a collective
    return 1;
  }
}
