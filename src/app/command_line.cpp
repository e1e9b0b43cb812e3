// Shared argument handling of the commands (see command_line.h).
#include "command_line.h"

#include <iostream>

#include "nerfcl/util/error.h"

namespace nerfcl::app {

std::optional<cxxopts::ParseResult> parse_command_line(cxxopts::Options& options, int argc, char** argv,
                                                       const std::string& epilogue) {
  cxxopts::ParseResult parsed = options.parse(argc, argv);
  // Strays first: `--help` answers only a command line that would parse (the README's test relies on it).
  if (!parsed.unmatched().empty()) throw Error("unexpected argument '" + parsed.unmatched().front() + "'");
  if (parsed.count("help")) {
    std::cout << options.help() << "\n" << epilogue;
    return std::nullopt;
  }
  return parsed;
}

}  // namespace nerfcl::app
