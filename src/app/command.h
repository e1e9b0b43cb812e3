// Subcommands of the nerfcl executable register themselves here (one file per command), so adding
// a command never touches main.cpp.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

namespace nerfcl::app {

// A command receives its own arguments (argv[0] is "nerfcl <name>") and returns the exit code.
using CommandFn = std::function<int(int argc, char** argv)>;

struct Command {
  std::string summary;
  CommandFn run;
};

std::map<std::string, Command>& command_table();

struct CommandRegistrar {
  CommandRegistrar(const std::string& name, const std::string& summary, CommandFn run) {
    command_table()[name] = Command{summary, std::move(run)};
  }
};

}  // namespace nerfcl::app
