// nerfcl bench report: the README's results table from the records under bench/results/ (results_report.h):
// printed, checked against the README (--check) or written into it between its markers (--write).
#include <cxxopts.hpp>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "bench_registry.h"
#include "command_line.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"
#include "results_report.h"
#include "train_options.h"

namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw nerfcl::Error("cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The first line where two texts differ, for a message a person can act on.
std::string first_difference(const std::string& a, const std::string& b) {
  std::istringstream sa(a), sb(b);
  std::string la, lb;
  for (int line = 1;; ++line) {
    const bool ga = static_cast<bool>(std::getline(sa, la)), gb = static_cast<bool>(std::getline(sb, lb));
    if (!ga && !gb) return "";
    if (!ga || !gb || la != lb)
      return "table line " + std::to_string(line) + ":\n  README:    " + (ga ? la : "(none)") +
             "\n  generated: " + (gb ? lb : "(none)") + "\n";
  }
}

int run_bench_report(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "The README's results table, built from the records under bench/results/ (each "
                           "record.json: the command, commit, date, device, tuning record and the figures or the "
                           "raw file that holds them)");
  options.add_options()("results", "folder of the records (default: the source tree's bench/results)",
                        cxxopts::value<std::string>())(
      "readme", "the README whose table --check / --write use (default: the source tree's README.md)",
      cxxopts::value<std::string>())("check", "exit 1 when the README's table differs from the generated one")(
      "write", "replace the README's table (between its two marker lines) with the generated one")("h,help",
                                                                                                   "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (parsed.count("check") && parsed.count("write")) throw nerfcl::Error("--check and --write exclude each other");
  const std::string results = parsed.count("results") ? parsed["results"].as<std::string>()
                                                      : nerfcl::app::resolve_project_path("bench/results");
  const std::string readme =
      parsed.count("readme") ? parsed["readme"].as<std::string>() : nerfcl::app::resolve_project_path("README.md");
  const std::string base = std::filesystem::absolute(readme).parent_path().string();
  const std::string table = nerfcl::app::format_results_table(nerfcl::app::load_result_rows(results, base));
  if (!parsed.count("check") && !parsed.count("write")) {
    std::cout << table;
    return 0;
  }
  const std::string text = read_text(readme);
  const std::string current = nerfcl::app::results_section(text);
  if (parsed.count("check")) {
    if (current == table) {
      std::cout << readme << ": the results table matches the records\n";
      return 0;
    }
    std::cerr << readme << ": the results table differs from the records under " << results
              << " (run `nerfcl bench report --write`)\n"
              << first_difference(current, table);
    return 1;
  }
  if (current == table) {
    std::cout << readme << ": the results table is up to date\n";
    return 0;
  }
  nerfcl::write_file_atomic(readme, nerfcl::app::replace_results_section(text, table));
  std::cout << "wrote the results table into " << readme << "\n";
  return 0;
}

const nerfcl::app::BenchRegistrar report_bench("report", "the README's results table from bench/results/ records",
                                               run_bench_report);

}  // namespace
