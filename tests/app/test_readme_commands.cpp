// Every `nerfcl ...` command line in the code blocks of README.md and docs/*.md runs through its option
// parser (the line with --help appended: unknown options, misspelt commands, malformed values and stray
// arguments fail there), so a renamed option breaks this test and not a reader's first try.
#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "nerfcl/train/config.h"
#include "support/test_context.h"

namespace fs = std::filesystem;

namespace {

// A shell line's words, split at blanks outside quotes, quotes removed; "&&", "||", ";" and "|" outside
// quotes end a command (the returned list holds one entry per command).
std::vector<std::vector<std::string>> shell_commands(const std::string& line) {
  std::vector<std::vector<std::string>> commands(1);
  std::string word;
  bool in_word = false;
  char quote = 0;
  auto end_word = [&] {
    if (in_word) commands.back().push_back(word);
    word.clear();
    in_word = false;
  };
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quote) {
      if (c == quote)
        quote = 0;
      else
        word += c;
    } else if (c == '\'' || c == '"') {
      quote = c;
      in_word = true;
    } else if (c == '#' && !in_word) {
      break;  // a comment runs to the end of the line
    } else if (c == ' ' || c == '\t') {
      end_word();
    } else if (c == '&' || c == '|' || c == ';') {
      end_word();
      if (i + 1 < line.size() && line[i + 1] == c) ++i;
      commands.emplace_back();
    } else {
      word += c;
      in_word = true;
    }
  }
  end_word();
  return commands;
}

// The arguments of each nerfcl invocation in the fenced code blocks of markdown: continuation lines
// joined, environment assignments and launchers (mpirun and its options) in front of the program
// skipped, the program found by its name (nerfcl, build/nerfcl, bin/nerfcl, ...).
std::vector<std::vector<std::string>> nerfcl_invocations(const std::string& markdown) {
  std::vector<std::vector<std::string>> found;
  std::istringstream lines(markdown);
  std::string line, joined;
  bool in_code = false;
  while (std::getline(lines, line)) {
    if (line.rfind("```", 0) == 0) {
      in_code = !in_code;
      joined.clear();
      continue;
    }
    if (!in_code) continue;
    if (!line.empty() && line.back() == '\\') {
      joined += line.substr(0, line.size() - 1) + " ";
      continue;
    }
    joined += line;
    for (const std::vector<std::string>& words : shell_commands(joined)) {
      for (std::size_t i = 0; i < words.size(); ++i)
        if (fs::path(words[i]).filename() == "nerfcl") {
          found.emplace_back(words.begin() + long(i) + 1, words.end());
          break;
        }
    }
    joined.clear();
  }
  return found;
}

std::string quoted(const std::vector<std::string>& args) {
  std::string out;
  for (const std::string& a : args) out += " '" + a + "'";
  return out;
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

TEST_CASE("the README's command lines are found in its code blocks", "[docs][commands]") {
  const std::string markdown =
      "Text with `nerfcl train --not-in-a-block`.\n"
      "```sh\n"
      "bash .ci/setup && build/nerfcl train --out runs/lego && build/nerfcl eval --model runs/lego\n"
      "mpirun -np 2 --oversubscribe build/nerfcl train --out 'runs/two ranks'   # a comment --ignored\n"
      "NERFCL_DEVICE=1 nerfcl bench quality --configs a,b \\\n"
      "    --scenes lego,fern\n"
      "ls runs | nerfcl-bundle/run.sh; bin/nerfcl devices\n"
      "```\n"
      "nerfcl view --model outside\n";
  const std::vector<std::vector<std::string>> expected = {
      {"train", "--out", "runs/lego"},
      {"eval", "--model", "runs/lego"},
      {"train", "--out", "runs/two ranks"},
      {"bench", "quality", "--configs", "a,b", "--scenes", "lego,fern"},
      {"devices"}};
  CHECK(nerfcl_invocations(markdown) == expected);
}

TEST_CASE("every nerfcl command line of README.md and docs/ gets through option parsing", "[docs][commands]") {
  const fs::path source(NERFCL_SOURCE_DIR);
  std::vector<fs::path> files = {source / "README.md"};
  for (const fs::directory_entry& entry : fs::directory_iterator(source / "docs"))
    if (entry.path().extension() == ".md") files.push_back(entry.path());
  // The check can fail: a misspelt option, a misspelt command and a stray word are refused the same way.
  for (const char* broken : {"train --out runs/x --time-budgett 60", "trian --out runs/x", "eval --model m stray"}) {
    INFO(broken);
    CHECK(nerfcl::testing::run_nerfcl(std::string(broken) + " --help").exit_code != 0);
  }
  // Each line is its own process (~0.3 s of CPU here, most of it loading the executable's libraries): four
  // run at once, and Catch's checks stay on this thread.
  struct Line {
    std::string file;
    std::vector<std::string> args;
    std::future<nerfcl::testing::CommandResult> result;
  };
  std::vector<Line> lines;
  std::size_t readme_commands = 0;
  for (const fs::path& file : files) {
    const std::vector<std::vector<std::string>> invocations = nerfcl_invocations(read_text(file));
    if (file.filename() == "README.md") readme_commands = invocations.size();
    for (const std::vector<std::string>& args : invocations) lines.push_back({file.filename().string(), args, {}});
  }
  constexpr std::size_t kAtOnce = 4;
  for (std::size_t first = 0; first < lines.size(); first += kAtOnce) {
    const std::size_t last = std::min(lines.size(), first + kAtOnce);
    for (std::size_t i = first; i < last; ++i) {
      std::vector<std::string> with_help = lines[i].args;
      with_help.push_back("--help");
      lines[i].result = std::async(std::launch::async, nerfcl::testing::run_nerfcl, quoted(with_help));
    }
    for (std::size_t i = first; i < last; ++i) {
      const nerfcl::testing::CommandResult result = lines[i].result.get();
      INFO(lines[i].file << ": nerfcl" << quoted(lines[i].args) << "\n" << result.output);
      CHECK(result.exit_code == 0);
    }
  }
  // The README shows the main job, the quick start, each kind of data, the viewer, meshes, MPI and the
  // benchmarks: far more than this many command lines (a broken extraction finds none).
  CHECK(readme_commands >= 20);
}

TEST_CASE("what the README says of the options holds: every config field a train option but the frames",
          "[docs][commands]") {
  // The README: "Every field of a config is also a train option ... except three that a run resolves from
  // its scene and records in config.json: scene_box, ndc_frame and contract_frame."
  const std::map<std::string, std::string> renamed = {{"near_plane", "near"},
                                                      {"far_plane", "far"},
                                                      {"hash_log2_table_size", "hash-table-size"},
                                                      {"hash_learning_rate", "hash-lr"},
                                                      {"view_dirs", "no-view-dirs"},
                                                      {"include_input", "no-include-input"},
                                                      {"coarse_samples", "samples"},
                                                      {"learning_rate", "lr"}};
  const std::set<std::string> config_file_only = {"scene_box", "ndc_frame", "contract_frame"};
  const nerfcl::testing::CommandResult help = nerfcl::testing::run_nerfcl("train --help");
  REQUIRE(help.exit_code == 0);
  std::size_t fields = 0;
  const nlohmann::json defaults = nerfcl::TrainConfig().to_json();
  for (const auto& [field, value] : defaults.items()) {
    ++fields;
    if (config_file_only.count(field)) continue;
    std::string option = renamed.count(field) ? renamed.at(field) : field;
    std::replace(option.begin(), option.end(), '_', '-');
    INFO("config field " << field << ": no --" << option << " in `nerfcl train --help`");
    CHECK(help.output.find("--" + option + " ") != std::string::npos);
  }
  CHECK(fields > 60);
  for (const std::string& field : config_file_only) CHECK(defaults.contains(field));
}

TEST_CASE("nerfcl alone prints its usage, and info takes train's backgrounds", "[docs][commands]") {
  const nerfcl::testing::CommandResult alone = nerfcl::testing::run_nerfcl("");
  INFO(alone.output);
  CHECK(alone.exit_code == 1);
  CHECK_THAT(alone.output, Catch::Contains("usage: nerfcl <command>") && Catch::Contains("train ") &&
                               Catch::Contains("process ") && !Catch::Contains("step"));
  const std::string lego = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
  for (const char* accepted : {"auto", "white", "black"}) {
    const nerfcl::testing::CommandResult info =
        nerfcl::testing::run_nerfcl("info --data '" + lego + "' --background " + accepted);
    INFO(accepted << ": " << info.output);
    CHECK(info.exit_code == 0);
  }
  for (const char* refused : {"gray", "0.5", "1,0,0"}) {
    const nerfcl::testing::CommandResult info =
        nerfcl::testing::run_nerfcl("info --data '" + lego + "' --background " + refused);
    INFO(refused << ": " << info.output);
    CHECK(info.exit_code == 1);
    CHECK_THAT(info.output, Catch::Contains("--background must be auto, white or black"));
  }
}
