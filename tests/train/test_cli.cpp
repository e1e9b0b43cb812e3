// The nerfcl executable: bad options and inputs give a clear message, a non-zero exit and no output.
#include <sys/wait.h>

#include <array>
#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <string>

#include "support/test_context.h"

namespace {
using Run = nerfcl::testing::CommandResult;
using nerfcl::testing::run_nerfcl;
}  // namespace

TEST_CASE("nerfcl rejects bad commands and options with a message and a non-zero exit", "[train][cli]") {
  namespace fs = std::filesystem;
  const fs::path out = fs::temp_directory_path() / "nerfcl_cli_out";
  fs::remove_all(out);
  struct Case {
    std::string args, message;
  };
  const Case cases[] = {
      {"frobnicate", "unknown command 'frobnicate'"},
      {"train --bogus-option 3", "invalid options"},
      {"train --batch-rays 0 --out " + out.string(), "batch_rays"},
      {"train --lr -1 --out " + out.string(), "learning_rate"},
      {"train --downscale abc --out " + out.string(), "invalid options"},
      {"train --density-activation tanh --out " + out.string(), "must be one of"},
      {"train --resume", "--resume needs --out"},
      {"train --resume --out " + out.string(), "does not exist"},
      {"train --data /nonexistent/scene --out " + out.string(), "/nonexistent/scene"},
      {"train --config /nonexistent.json", "cannot open config file"},
      {"train --preset nosuchpreset", "no preset or config file"},
      {"train --skip-empty --hierarchical --out " + out.string(), "skip_empty trains one network"},
      {"train --skip-empty --march-samples 2 --out " + out.string(), "march_samples"},
      {"train --skip-empty --no-skip-empty --out " + out.string(), "contradict"},
      {"train --skip-empty --early-termination 0.9 --out " + out.string(), "early_termination"},
      {"train --skip-empty --distortion-weight -1 --out " + out.string(), "distortion_weight"},
      {"train --render-supersample 5 --out " + out.string(), "render_supersample"},
      {"train --render-march-samples 3 --out " + out.string(), "render_march_samples"},
      {"eval --model /nonexistent/model --render-supersample -2", "--render-supersample must be in [0, 4]"},
      {"render --model /nonexistent/model --out " + out.string() + " --render-march-samples -1",
       "--render-march-samples must be"},
      {"grid", "--model DIR is required"},
      {"grid --model /nonexistent/model", "does not exist"},
      {"eval", "--model DIR is required"},
      {"eval --model /nonexistent/model", "does not exist"},
      {"render --model /nonexistent/model", "--out DIR is required"},
      {"render --model /nonexistent/model --out " + out.string() + " --orbit 0", "--orbit takes"},
      {"render --model /nonexistent/model --out " + out.string() + " --gif a.gif", "need --orbit"},
      // Numbers in lists are read whole: "2x" is not 2.
      {"bench scale --ranks 1,2x --out " + out.string(), "--ranks (a rank count): '2x' is not an integer in [1, 64]"},
      {"bench scale --ranks 1,,2 --out " + out.string(), "--ranks: empty item"},
      {"bench view --model /nonexistent/model --sizes 64,128px", "--sizes (a frame side): '128px' is not an integer"},
      {"bench view --model /nonexistent/model --sizes 0", "'0' is not an integer in [1, "},
  };
  for (const Case& c : cases) {
    INFO("nerfcl " << c.args);
    const Run run = run_nerfcl(c.args);
    INFO(run.output);
    CHECK(run.exit_code != 0);
    CHECK(run.output.find(c.message) != std::string::npos);
  }
  // The test hooks (nerfcl/util/test_hooks.h) are read strictly too, before the run writes anything.
  const Case hooks[] = {
      {"NERFCL_TEST_DRIFT_AT=7x",
       "NERFCL_TEST_DRIFT_AT (a test hook; unset it for a normal run): '7x' is not an integer"},
      {"NERFCL_TEST_DRIFT_AT=-1", "'-1' is not an integer in [0, "},
      {"NERFCL_FAULT_INJECT=mid-write:3x",
       "NERFCL_FAULT_INJECT='mid-write:3x': expected mid-write:<n> or between-renames:<n>"},
      {"NERFCL_FAULT_INJECT=mid-write:0", "n >= 1"},
      {"NERFCL_FAULT_INJECT=halfway:3", "expected mid-write:<n>"},
  };
  for (const Case& c : hooks) {
    INFO(c.args << " nerfcl train");
    const Run run =
        nerfcl::testing::run_command(c.args + " " + NERFCL_BINARY + " train --steps 2 --out " + out.string());
    INFO(run.output);
    CHECK(run.exit_code != 0);
    CHECK(run.output.find(c.message) != std::string::npos);
  }
  CHECK_FALSE(fs::exists(out));  // nothing half-written by any failed command
}

TEST_CASE("nerfcl devices and --help succeed", "[train][cli]") {
  const Run devices = run_nerfcl("devices");
  CHECK(devices.exit_code == 0);
  CHECK(devices.output.find("[0]") != std::string::npos);
  CHECK(devices.output.find("OpenCL C") != std::string::npos);
  for (const char* command : {"train", "eval", "render", "info", "grid", "tune", "devices", "bench quality"}) {
    const Run help = run_nerfcl(std::string(command) + " --help");
    INFO(command << ": " << help.output);
    CHECK(help.exit_code == 0);
    CHECK(help.output.find("Usage") != std::string::npos);
  }
  // train's help shows every option group, the skipping options included.
  const Run train_help = run_nerfcl("train --help");
  for (const char* option : {"--batch-rays", "--skip-empty", "--march-samples", "--eval-every", "--hash-levels"})
    CHECK(train_help.output.find(option) != std::string::npos);
}
