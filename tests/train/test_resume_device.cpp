// A run resumed on another device continues the same run: `nerfcl train --resume` of a checkpoint PoCL's
// threaded device wrote, on PoCL's single-threaded "basic" device (another driver, one compute unit, so
// another split-k plan for long sums) and on Oclgrind (a simulator: its own builtins, CLBlast's GEMMs),
// ends within float rounding of the run that never moved (docs/reliability.md states the bound).
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "support/shared_data.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;
namespace fs = std::filesystem;

namespace {
// Relative L2 distance of every weight array (optimiser moments excluded) of two checkpoints.
double weight_distance(const Checkpoint& a, const Checkpoint& b) {
  double diff = 0, norm = 0;
  for (const auto& [name, values] : a.arrays) {
    if (name.find("adam") != std::string::npos) continue;
    const std::vector<float>& other = b.array(name);
    REQUIRE(other.size() == values.size());
    for (std::size_t i = 0; i < values.size(); ++i) {
      const double d = double(values[i]) - double(other[i]);
      diff += d * d;
      norm += double(other[i]) * other[i];
    }
  }
  return std::sqrt(diff / norm);  // NaN when a value is: the bound check below fails
}

fs::path fresh(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / name;
  fs::remove_all(dir);
  return dir;
}

// The smallest vanilla network (test_training's tiny_config) at 25 x 25 with no evaluation: on Oclgrind,
// ~10^3 times slower than PoCL, one step of it takes seconds.
std::string tiny_train(const fs::path& out, int steps) {
  return "train --preset cpu --data " + std::string(NERFCL_SOURCE_DIR) +
         "/data/lego_100 --downscale 4 --batch-rays 32 --samples 4 --fine-samples 4 --width 16 --depth 2 "
         "--skip-layer -1 --view-width 16 --time-budget 0 --eval-every 0 --eval-every-seconds 0 --eval-views 0 "
         "--max-test-views 1 --checkpoint-every 1 --no-progress --steps " +
         std::to_string(steps) + " --out " + out.string();
}
}  // namespace

TEST_CASE("a run resumed on another device (PoCL basic, Oclgrind) ends within rounding of the unmoved run",
          "[train][resume_device]") {
  const fs::path straight = fresh("nerfcl_resume_device_straight"), start = fresh("nerfcl_resume_device_start");
  for (const auto& [dir, steps] : {std::pair{straight, 3}, std::pair{start, 2}}) {
    const CommandResult run = run_nerfcl(tiny_train(dir, steps));
    INFO(run.output);
    REQUIRE(run.exit_code == 0);
  }
  const Checkpoint reference = load_checkpoint((straight / kCheckpointFile).string());
  struct Device {
    std::string name, launch, says;
  };
  std::vector<Device> devices = {{"basic", "env POCL_DEVICES=basic " + std::string(NERFCL_BINARY), "basic-"}};
  if (std::string(NERFCL_OCLGRIND).empty()) {
    if (running_in_ci()) FAIL("oclgrind was not found at configure time, and CI=true: the Oclgrind resume must run");
    WARN("oclgrind not found at configure time: the resume on Oclgrind is skipped");
  } else {
    devices.push_back({"oclgrind", std::string(NERFCL_OCLGRIND) + " " + NERFCL_BINARY, "Oclgrind"});
  }
  for (const Device& device : devices) {
    INFO("resumed on " << device.name);
    const fs::path moved = fresh("nerfcl_resume_device_" + device.name);
    fs::copy(start, moved, fs::copy_options::recursive);
    const CommandResult resumed =
        run_command(device.launch + " train --out " + moved.string() + " --resume --steps 3 --no-progress");
    INFO(resumed.output);
    REQUIRE(resumed.exit_code == 0);
    CHECK_THAT(resumed.output, Catch::Contains("device: [0] " + device.says));
    const Checkpoint ended = load_checkpoint((moved / kCheckpointFile).string());
    CHECK(ended.meta.at("step") == 3);
    // Bound: another device may round the step's sums in another order (split-k plans, GEMM engines,
    // builtins to the last bit), and Adam's first steps move a weight by at most lr · (the gradient's
    // relative difference): test_mpi_training's reasoning for two ranks, whose measured 5.6e-7 after two
    // steps of the vanilla network is bounded there by 1e-5, as here. Measured here: 0 (bit-identical) on
    // both devices, this network's sums being short enough to run unsplit, in one order, everywhere.
    const double distance = weight_distance(ended, reference);
    WARN("resumed on " << device.name << ": weights " << distance << " (relative L2) from the unmoved run's");
    CHECK(distance < 1e-5);
    fs::remove_all(moved);
  }
  fs::remove_all(straight);
  fs::remove_all(start);
}
