// What every command does with its arguments: parse them, answer --help, refuse strays.
#pragma once

#include <cxxopts.hpp>
#include <optional>
#include <string>

namespace nerfcl::app {

// Parses argv with options. On --help prints every option group, then epilogue (if any), and returns
// nullopt (the command exits 0); throws Error naming the first positional argument nobody asked for.
std::optional<cxxopts::ParseResult> parse_command_line(cxxopts::Options& options, int argc, char** argv,
                                                       const std::string& epilogue = "");

}  // namespace nerfcl::app
