// Data-parallel runs end to end: `mpirun -np 2 nerfcl train` against one process at the same global
// batch (same rays, the same weights within float rounding, the same held-out PSNR), eval and render
// shared across ranks against one process, a signal to one rank, a rank killed, bad input.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nerfcl/data/image_io.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "support/test_context.h"

using namespace nerfcl;
using nerfcl::testing::run_command;
using nerfcl::testing::run_nerfcl;
namespace fs = std::filesystem;

namespace {
// "mpirun ... -np N nerfcl"; the build records the launcher (tests/CMakeLists.txt).
std::string on_ranks(int ranks) {
  INFO("this build found no MPI: .ci/install-deps installs libopenmpi-dev and openmpi-bin");
  REQUIRE(std::strlen(NERFCL_MPI_LAUNCH) > 0);
  return std::string(NERFCL_MPI_LAUNCH) + " -np " + std::to_string(ranks) + " " + NERFCL_BINARY;
}

std::string lego() { return std::string(NERFCL_SOURCE_DIR) + "/data/lego_100"; }

fs::path fresh(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / name;
  fs::remove_all(dir);
  return dir;
}

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The loss column of metrics.csv's first row (step 1: the initial weights on step 0's batch).
double first_loss(const fs::path& model) {
  std::ifstream in(model / kMetricsFile);
  std::string header, row;
  std::getline(in, header);
  std::getline(in, row);
  std::stringstream fields(row);
  std::string step, seconds, loss;
  std::getline(fields, step, ',');
  std::getline(fields, seconds, ',');
  std::getline(fields, loss, ',');
  REQUIRE(step == "1");
  return std::stod(loss);
}

struct Distance {
  double relative_l2 = 0, max_abs = 0;
};
// Over every weight array (optimiser moments excluded) of two checkpoints with the same arrays.
Distance weight_distance(const Checkpoint& a, const Checkpoint& b) {
  double diff = 0, norm = 0, max_abs = 0;
  for (const auto& [name, values] : a.arrays) {
    if (name.find("adam") != std::string::npos) continue;
    const std::vector<float>& other = b.array(name);
    REQUIRE(other.size() == values.size());
    for (std::size_t i = 0; i < values.size(); ++i) {
      const double d = double(values[i]) - double(other[i]);
      diff += d * d;
      norm += double(other[i]) * other[i];
      max_abs = std::max(max_abs, std::fabs(d));
      if (std::isnan(d)) return {std::nan(""), std::nan("")};
    }
  }
  return {std::sqrt(diff / norm), max_abs};
}

double eval_psnr(const fs::path& model, const std::string& launch_prefix = "") {
  const fs::path json = model / "eval.json";
  const auto result = launch_prefix.empty()
                          ? run_nerfcl("eval --model " + model.string() + " --json " + json.string())
                          : run_command(launch_prefix + " eval --model " + model.string() + " --json " + json.string());
  INFO(result.output);
  REQUIRE(result.exit_code == 0);
  return nlohmann::json::parse(read_text(json)).at("psnr_mean").get<double>();
}
}  // namespace

TEST_CASE("two ranks train the run one process trains at the same global batch", "[distributed][mpi_e2e]") {
  struct Case {
    const char* name;
    std::string args;
    int steps;            // the length of the held-out comparison (0: the noise-floor test below holds it)
    double weight_bound;  // relative L2 of the weights after two steps (see below)
  };
  // The hash preset (grid updates split over the ranks; test_mpi_collectives proves them bit-identical
  // after warm-up too) with a march budget no ray can exceed and no sample target (batch_samples cuts each
  // rank's share of the batch, as the budget does): a batch whose samples overflow the budget
  // drops rays, and ranks drop the tail of their own share where one device drops the tail of the whole
  // batch (README: "Past one device"). The vanilla preset: coarse + fine, two gradient sums per step.
  // The PSNR check stops before the hash model takes off (~150 steps at this batch): from there on any
  // two roundings of a training drift apart (1 process / 2 / 3 ranks at 800 steps: 27.15 / 27.02 dB,
  // README), and 0.05 dB would be a coin toss, not a test.
  // The hash cases render as they train (--render-supersample 0 --render-march-samples 0): the preset's finer
  // rendering costs each young, mostly occupied model's evaluations ~4.5x and changes nothing a rank does; the
  // shared-eval test below renders with it.
  const std::vector<Case> cases = {
      {"hash-skip",
       "--preset cpu-hash-skip --batch-rays 1024 --march-budget 130 --batch-samples 0 --render-supersample 0 "
       "--render-march-samples 0",
       100, 1e-4},
      // 2 x 2 rays per pixel from the first step: each rank's sub-pixel rays, backgrounds and march jitter are
      // keyed by the pixel's index in the global batch, so the ranks trace one process's rays.
      {"hash-skip-supersampled",
       "--preset cpu-hash-skip --batch-rays 512 --march-budget 130 --batch-samples 0 --supersample 2 "
       "--supersample-after 0 --render-supersample 0 --render-march-samples 0",
       60, 1e-4},
      {"vanilla", "--preset cpu --batch-rays 256 --samples 16 --fine-samples 16", 0, 1e-5},
  };
  for (const Case& c : cases) {
    DYNAMIC_SECTION(c.name) {
      auto train_pair = [&](int steps, const std::string& tag) {
        const fs::path one = fresh(std::string("nerfcl_mpi_one_") + c.name + tag);
        const fs::path two = fresh(std::string("nerfcl_mpi_two_") + c.name + tag);
        const std::string common = " train --data " + lego() + " " + c.args + " --steps " + std::to_string(steps) +
                                   " --time-budget 0 --log-every 1 --eval-every 0 --eval-every-seconds 0"
                                   " --max-test-views 3 --eval-views 3 --checkpoint-every 100 --no-progress";
        const auto single = run_nerfcl(common + " --out " + one.string());
        INFO(single.output);
        REQUIRE(single.exit_code == 0);
        const auto ranks = run_command(on_ranks(2) + common + " --out " + two.string() + " --run-stats " +
                                       (two / "stats.json").string());
        INFO(ranks.output);
        REQUIRE(ranks.exit_code == 0);
        return std::make_pair(one, two);
      };
      // Weights after two steps. Bound: the ranks' sums associate each gradient differently, float
      // rounding of ~n·2^-24 relative to the sum of |terms| (the table's fixed point sums exactly), and
      // Adam's first steps move each weight by about lr·g/|g|, so a gradient's relative difference δ moves it
      // by at most lr·δ. δ is ~1e-7 for most gradients but large for the few that nearly cancel, and Adam
      // gives those full steps too (ε = 1e-15 in the hash model, 1e-7 in the vanilla one): measured
      // 7.0e-6 (hash) and 5.6e-7 (vanilla) relative L2 after two steps; the bounds leave >10x. A wrong
      // share, a rank counted twice or a field left unsummed moves weights by lr itself: 1e-2 and more.
      // (Later the runs drift apart as any two roundings of a training do: the grid's threshold, ReLU
      // kinks and Adam amplify 1e-7 to 1e-2 within ~150 steps, README.)
      const auto [one_early, two_early] = train_pair(2, "_early");
      const Distance d = weight_distance(load_checkpoint((two_early / kCheckpointFile).string()),
                                         load_checkpoint((one_early / kCheckpointFile).string()));
      WARN(c.name << ": weights after 2 steps differ by " << d.relative_l2 << " relative L2, " << d.max_abs
                  << " at most");
      CHECK(d.relative_l2 < c.weight_bound);
      if (c.steps == 0) return;
      const auto [one, two] = train_pair(c.steps, "");
      // Same rays: step 0's loss is the initial weights on the batch; other rays would differ by ~1e-2.
      CHECK(std::fabs(first_loss(two) - first_loss(one)) <= 1e-5 * first_loss(one));
      const double psnr_one = eval_psnr(one), psnr_two = eval_psnr(two);
      WARN(c.name << ": held-out PSNR after " << c.steps << " steps, one process " << psnr_one << " dB, two ranks "
                  << psnr_two << " dB");
      // Rounding drift only: 0.004 dB measured (the hash preset's MLP is small, its table sums exact); 0.1 dB
      // leaves >10x. A wrong share is caught by the two-step weights above (Adam normalises a uniformly scaled
      // gradient, so the PSNR alone would not see it). The vanilla preset's drift is larger: the next test.
      CHECK(std::fabs(psnr_two - psnr_one) < 0.1);
      const auto stats = nlohmann::json::parse(read_text(two / "stats.json"));
      CHECK(stats.at("ranks") == 2);
      CHECK(stats.at("sync_seconds").get<double>() > 0);
      CHECK(stats.at("gradient_bytes_per_step").get<double>() > 0);
      CHECK(stats.at("replica_repairs") == 0);  // the replicas never drifted (checked at every checkpoint)
    }
  }
}

TEST_CASE("two ranks differ from one process by no more than another split-k plan of one process does",
          "[distributed][mpi_e2e]") {
  // Why not bit-identical: each rank's GEMM adds its slice's weight-gradient partials (split-k) before the
  // ranks' sums are added in rank order, where one process adds all slices in one order; a sum in fixed
  // row blocks, independent of the rank count, would mean per-block partial gradients through every GEMM
  // and a rank-to-rank chain of them (and the skipping presets' per-rank sample budget cuts rays by rank).
  // So the bound is the noise floor of that rounding: one process whose split-k plan differs (PoCL's
  // single-threaded "basic" device: 1 compute unit, so 16 slices of each dW where 2 give 32; the
  // same compiler and builtins) moves the held-out PSNR as much as two ranks do. The vanilla preset at its
  // 512 rays (32 + 32 samples: dW sums of 16 384 and 32 768 rows), 40 steps, seeds 1, 2, 3: the basic
  // device 0.096, 0.004, 0.043 dB from one process, two ranks 0.051, 0.024, 0.006 (three ranks at seed 3:
  // 0.075); at 150 steps (a longer run) 0.070, 0.132, 0.010 against 0.038, 0.155, 0.110 (three ranks at
  // seed 3: 0.121): the same spread. 0.2 dB is twice the widest floor seen at 40 steps, for both.
  // A share counted twice, a rank left out or another batch per rank moves the weights far past the
  // two-step bound of the test above.
  if (nerfcl::testing::test_context().info().platform_name != "Portable Computing Language") {
    WARN("the noise floor is measured on PoCL's devices; this suite runs on "
         << nerfcl::testing::test_context().info().platform_name << ": skipped");
    return;
  }
  const std::string common = " train --data " + lego() +
                             " --preset cpu --downscale 4 --seed 3 --steps 40 --time-budget 0 --eval-every 0"
                             " --eval-every-seconds 0 --eval-views 0 --max-test-views 8 --no-progress";
  const fs::path one = fresh("nerfcl_mpi_floor_one"), plan = fresh("nerfcl_mpi_floor_plan"),
                 two = fresh("nerfcl_mpi_floor_two");
  const std::vector<std::pair<fs::path, std::string>> runs = {
      {one, std::string(NERFCL_BINARY)},
      {plan, "env POCL_DEVICES=basic " + std::string(NERFCL_BINARY)},
      {two, on_ranks(2)}};
  for (const auto& [dir, launch] : runs) {
    const auto run = run_command(launch + common + " --out " + dir.string());
    INFO(run.output);
    REQUIRE(run.exit_code == 0);
  }
  // The floor run did take another plan: its device has one compute unit where the default has more.
  CHECK_THAT(run_command("env POCL_DEVICES=basic " + std::string(NERFCL_BINARY) + " devices").output,
             Catch::Contains("compute units: 1,"));
  CHECK(nerfcl::testing::test_context().info().compute_units > 1);
  const double psnr_one = eval_psnr(one), psnr_plan = eval_psnr(plan), psnr_two = eval_psnr(two);
  WARN("held-out PSNR after 40 steps: one process " << psnr_one << " dB, another split-k plan " << psnr_plan
                                                    << " dB, two ranks " << psnr_two << " dB");
  CHECK(std::fabs(psnr_plan - psnr_one) < 0.2);  // the floor is what the bound says it is
  CHECK(std::fabs(psnr_two - psnr_one) < 0.2);
}

TEST_CASE("a one-process run resumed on two ranks ends within the ranks' rounding of the unmoved run",
          "[distributed][mpi_e2e]") {
  // The vanilla case above, 4 steps in one process against 2 there and 2 more on two ranks (every rank
  // reads the checkpoint): the same global batch, so only the ranks' association of the gradient sums
  // differs, within the two-step bound above (measured 5.6e-7 there; see it for the reasoning).
  const std::string common = " train --data " + lego() +
                             " --preset cpu --batch-rays 256 --samples 16 --fine-samples 16 --time-budget 0"
                             " --eval-every 0 --eval-every-seconds 0 --eval-views 0 --max-test-views 1"
                             " --checkpoint-every 100 --no-progress";
  const fs::path straight = fresh("nerfcl_mpi_resume_straight"), moved = fresh("nerfcl_mpi_resume_moved");
  for (const auto& [dir, steps] : {std::pair{straight, 4}, std::pair{moved, 2}}) {
    const auto run = run_nerfcl(common + " --steps " + std::to_string(steps) + " --out " + dir.string());
    INFO(run.output);
    REQUIRE(run.exit_code == 0);
  }
  const auto resumed =
      run_command(on_ranks(2) + " train --out " + moved.string() + " --resume --steps 4 --no-progress");
  INFO(resumed.output);
  REQUIRE(resumed.exit_code == 0);
  CHECK_THAT(resumed.output, Catch::Contains("data-parallel: 2 ranks"));
  const Checkpoint ended = load_checkpoint((moved / kCheckpointFile).string());
  CHECK(ended.meta.at("step") == 4);
  const Distance d = weight_distance(ended, load_checkpoint((straight / kCheckpointFile).string()));
  WARN("resumed on two ranks: weights " << d.relative_l2 << " (relative L2) from the one-process run's");
  CHECK(d.relative_l2 < 1e-5);
}

TEST_CASE("eval and render shared across two ranks give one process's scores and images", "[distributed][mpi_e2e]") {
  const fs::path model = fresh("nerfcl_mpi_render_model");
  const auto trained = run_nerfcl("train --data " + lego() +
                                  " --preset cpu-hash-skip --steps 60 --time-budget 0 --max-test-views 5 --eval-views 1"
                                  " --no-progress --out " +
                                  model.string());
  INFO(trained.output);
  REQUIRE(trained.exit_code == 0);
  // Scores: every view's, bit for bit (a view renders the same on any rank of the same device).
  const auto one =
      run_nerfcl("eval --model " + model.string() + " --max-views 5 --json " + (model / "one.json").string());
  const auto two = run_command(on_ranks(2) + " eval --model " + model.string() + " --max-views 5 --json " +
                               (model / "two.json").string());
  INFO(one.output << two.output);
  REQUIRE((one.exit_code == 0 && two.exit_code == 0));
  const auto a = nlohmann::json::parse(read_text(model / "one.json"));
  const auto b = nlohmann::json::parse(read_text(model / "two.json"));
  REQUIRE(a.at("views").size() == 5);
  CHECK(b.at("views") == a.at("views"));
  CHECK(b.at("ranks") == 2);
  // Images: test views (an odd count, so one rank renders fewer) and an orbit with its GIF.
  for (const std::string& what : {std::string("--split test --max-views 5"), std::string("--orbit 3 --gif ")}) {
    const fs::path out_one = fresh("nerfcl_mpi_render_one"), out_two = fresh("nerfcl_mpi_render_two");
    const bool orbit = what.find("orbit") != std::string::npos;
    const auto r1 = run_nerfcl("render --model " + model.string() + " --out " + out_one.string() + " " + what +
                               (orbit ? (out_one / "orbit.gif").string() : ""));
    const auto r2 = run_command(on_ranks(2) + " render --model " + model.string() + " --out " + out_two.string() + " " +
                                what + (orbit ? (out_two / "orbit.gif").string() : ""));
    INFO(r1.output << r2.output);
    REQUIRE((r1.exit_code == 0 && r2.exit_code == 0));
    std::size_t files = 0;
    for (const auto& entry : fs::directory_iterator(out_one)) {
      const fs::path other = out_two / entry.path().filename();
      INFO(entry.path().filename());
      REQUIRE(fs::exists(other));
      if (entry.path().extension() == ".exr")  // its header holds the time it was written: compare pixels
        CHECK(read_image(other.string()).data == read_image(entry.path().string()).data);
      else
        CHECK(read_text(other) == read_text(entry.path()));
      ++files;
    }
    CHECK(files == (orbit ? 3 * 4 + 1 : 5 * 4));  // colour, depth PNG, depth EXR, opacity per view (+ GIF)
  }
}

TEST_CASE("speed balancing and replica checks: a drifted replica is repaired from rank 0's", "[distributed][mpi_e2e]") {
  const fs::path out = fresh("nerfcl_mpi_balance");
  // Rank 1 nudges a weight before step 7; the check every 5 steps finds it at step 10 and adopts rank 0's
  // state; the checks after that (step 15, the final checkpoint) find the replicas equal again.
  const auto result = run_command("NERFCL_TEST_DRIFT_AT=7 " + on_ranks(2) + " train --data " + lego() +
                                  " --preset cpu-hash-skip --batch-rays 512 --steps 20 --time-budget 0"
                                  " --eval-views 0 --balance-speed --replica-check-every 5 --no-progress --out " +
                                  out.string() + " --run-stats " + (out / "stats.json").string());
  INFO(result.output);
  REQUIRE(result.exit_code == 0);
  CHECK(result.output.find("batch split by measured speed: rank 0 ") != std::string::npos);
  CHECK(result.output.find("drifted apart by step 10") != std::string::npos);
  const auto stats = nlohmann::json::parse(read_text(out / "stats.json"));
  CHECK(stats.at("replica_repairs") == 1);
  const auto weights = stats.at("batch_weights").get<std::vector<double>>();
  REQUIRE(weights.size() == 2);
  CHECK((weights[0] > 0 && weights[1] > 0));
}

TEST_CASE("a signal to one rank stops both with a checkpoint; a killed rank ends the run", "[distributed][mpi_e2e]") {
  const fs::path out = fresh("nerfcl_mpi_signal");
  const std::string train = on_ranks(2) + " train --data " + lego() +
                            " --preset cpu-hash-skip --batch-rays 512 --steps 100000 --time-budget 0 --checkpoint-every"
                            " 20 --eval-every 0 --eval-every-seconds 0 --max-test-views 1 --no-progress --out " +
                            out.string();
  // Starts the run, waits for its first checkpoint, sends `signal` to rank 1 alone, waits for mpirun.
  auto run_and_signal = [&](const std::string& signal) {
    const fs::path script = out.string() + ".sh";
    std::ofstream(script) << train << " > " << out.string() << ".log 2>&1 &\nMP=$!\n"
                          << "for i in $(seq 1200); do [ -f " << (out / kCheckpointFile).string()
                          << " ] && break; sleep 0.1; done\nsleep 1\n"
                          << "for p in $(pgrep -P $MP); do\n"
                          << "  tr '\\0' '\\n' < /proc/$p/environ | grep -qx OMPI_COMM_WORLD_RANK=1 && kill -" << signal
                          << " $p\ndone\n"
                          << "timeout 120 tail --pid=$MP -f /dev/null || kill -9 $MP\nwait $MP\necho exit=$?\n";
    return run_command("bash " + script.string());
  };
  SECTION("SIGTERM to rank 1: every rank stops at the same step, rank 0 checkpoints, exit 143, resumable") {
    const auto result = run_and_signal("TERM");
    INFO(result.output << read_text(out.string() + ".log"));
    CHECK(result.output.find("exit=143") != std::string::npos);
    const Checkpoint checkpoint = load_checkpoint((out / kCheckpointFile).string());
    const std::int64_t stopped = checkpoint.meta.at("step").get<std::int64_t>();
    CHECK(stopped > 20);
    CHECK(read_text(out.string() + ".log").find("interrupted at step " + std::to_string(stopped)) != std::string::npos);
    const auto resumed = run_command(on_ranks(2) + " train --out " + out.string() + " --resume --steps " +
                                     std::to_string(stopped + 10) + " --no-progress");
    INFO(resumed.output);
    CHECK(resumed.exit_code == 0);
    CHECK(load_checkpoint((out / kCheckpointFile).string()).meta.at("step") == stopped + 10);
  }
  SECTION("SIGKILL of rank 1: mpirun ends the run with an error; the last checkpoint loads") {
    const auto result = run_and_signal("KILL");
    INFO(result.output << read_text(out.string() + ".log"));
    CHECK(result.output.find("exit=0") == std::string::npos);
    CHECK(result.output.find("exit=") != std::string::npos);
    CHECK(read_text(out.string() + ".log").find("signal 9") != std::string::npos);  // mpirun names the cause
    CHECK_NOTHROW(load_checkpoint_or_previous((out / kCheckpointFile).string(), nullptr));
  }
}

TEST_CASE("an error on one rank only: it says so and every rank ends", "[distributed][mpi_e2e]") {
  // Rank 1 cannot open its device while rank 0 goes on towards its first collective: without MPI_Abort
  // rank 0 would wait there forever (the timeout would end it with 124).
  const auto result = run_command("timeout 120 " + on_ranks(2) + " train --data " + lego() +
                                  " --device 0,nosuchdevice --steps 5 --out " + fresh("nerfcl_mpi_bad").string());
  INFO(result.output);
  CHECK(result.exit_code != 0);
  CHECK(result.exit_code != 124);
  CHECK(result.output.find("nosuchdevice") != std::string::npos);
}
