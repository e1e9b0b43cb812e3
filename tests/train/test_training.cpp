// End-to-end training on the bundled lego (downscaled): a quality threshold, bit-exact resume, and
// the NaN stop that keeps the last good checkpoint.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <functional>
#include <sstream>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/trainer.h"
#include "support/test_context.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
// Measured on PoCL (README): 21.6 dB held-out after 100 steps (seed 3, "a small coarse + fine model learns
// ..."), where the white background alone scores 9.4 dB on the first view. 16 dB leaves 5.6 dB for another
// device's rounding (it changes the whole trajectory; not measured elsewhere) and sits 6.6 dB over the trivial
// predictor; the run without the fine network's backward stays at ~7 dB and fails.
constexpr double kE2eThresholdPsnr = 16.0;

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_train_" + name);
  fs::remove_all(dir);
  return dir;
}

// A network small enough for CI on two CPU cores, with the seed's topology (skip, view branch, coarse + fine).
TrainConfig small_config() {
  TrainConfig c;
  c.data = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
  c.downscale = 4;  // 25 x 25
  c.depth = 4;
  c.width = 64;
  c.skip_layer = 2;
  c.view_width = 32;
  c.coarse_samples = 32;
  c.fine_samples = 32;
  c.batch_rays = 512;
  c.learning_rate = 5e-3f;
  c.eval_views = 2;
  c.max_test_views = 2;
  c.eval_every_seconds = 0;
  c.log_every = 10;
  c.checkpoint_every = 100000;
  c.seed = 3;
  return c;
}

// The smallest network of the same topology: for tests of the loop's bookkeeping, not of quality.
TrainConfig tiny_config() {
  TrainConfig c = small_config();
  c.width = 16;
  c.depth = 2;
  c.skip_layer = -1;
  c.batch_rays = 64;
  c.coarse_samples = 8;
  c.fine_samples = 8;
  return c;
}

TrainOptions quiet(const fs::path& dir) {
  TrainOptions options;
  options.out_dir = dir.string();
  options.progress_bar = false;
  return options;
}

// A 10-step run of config with no evaluation, a checkpoint every checkpoint_every steps and one fault
// set by inject; the result and the checkpoint it left, every value of which must be finite.
std::pair<TrainResult, Checkpoint> run_with_fault(TrainConfig config, std::int64_t checkpoint_every,
                                                  const std::string& name,
                                                  const std::function<void(TrainOptions&)>& inject) {
  config.steps = 10;
  config.checkpoint_every = checkpoint_every;
  config.eval_views = 0;
  const fs::path dir = fresh_dir(name);
  TrainOptions options = quiet(dir);
  inject(options);
  const TrainResult result = train(testing::test_context(), config, options);
  const Checkpoint kept = load_checkpoint((dir / kCheckpointFile).string());
  for (const auto& [array, values] : kept.arrays)
    for (float v : values) REQUIRE(std::isfinite(v));
  return {result, kept};
}
}  // namespace

TEST_CASE("a small coarse + fine model learns the lego past a measured PSNR", "[train][e2e]") {
  TrainConfig config = small_config();
  config.steps = 100;
  const fs::path dir = fresh_dir("quality");
  const TrainResult result = train(testing::test_context(), config, quiet(dir));
  REQUIRE(result.status == TrainStatus::Finished);
  CHECK(result.steps == 100);
  INFO("held-out PSNR " << result.test_psnr << ", train PSNR " << result.final_train_psnr);
  CHECK(result.test_psnr > kE2eThresholdPsnr);
  // The trivial predictor (the white background alone) must score at least 4 dB under the threshold on
  // the first view (computed here, not assumed: 9.4 dB measured, 6.6 under), so a model that learned nothing
  // cannot pass. NaN fails both comparisons.
  CHECK(kE2eThresholdPsnr > result.evaluations.back().background_psnr + 4.0);
  CHECK(fs::exists(dir / "metrics.csv"));
  CHECK(fs::exists(dir / "config.json"));
  CHECK(fs::exists(dir / "renders" / "step_00000100.png"));
}

TEST_CASE("resume after an interruption ends with the same weights as an uninterrupted run", "[train][resume]") {
  TrainConfig config = small_config();
  config.width = 32;
  config.depth = 2;
  config.skip_layer = 0;
  config.batch_rays = 128;
  config.coarse_samples = 8;
  config.fine_samples = 8;
  config.steps = 12;
  config.eval_views = 0;
  const fs::path straight = fresh_dir("straight"), resumed = fresh_dir("resumed");
  Context& ctx = testing::test_context();
  REQUIRE(train(ctx, config, quiet(straight)).status == TrainStatus::Finished);

  TrainOptions interrupted = quiet(resumed);
  interrupted.interrupt_after = 5;
  const TrainResult first = train(ctx, config, interrupted);
  REQUIRE(first.status == TrainStatus::Interrupted);
  CHECK(first.steps == 5);
  CHECK(load_checkpoint((resumed / kCheckpointFile).string()).meta.at("step") == 5);
  TrainOptions resume = quiet(resumed);
  resume.resume = true;
  REQUIRE(train(ctx, read_model_config(resumed.string()), resume).status == TrainStatus::Finished);

  const Checkpoint a = load_checkpoint((straight / kCheckpointFile).string());
  const Checkpoint b = load_checkpoint((resumed / kCheckpointFile).string());
  CHECK(b.meta.at("step") == 12);
  REQUIRE(a.arrays.size() == b.arrays.size());
  // Bit-exact, because it is one deterministic run compared with itself on one device: fixed-order reductions
  // and no float atomics, Philox randomness keyed by (seed, step, ray), and the resume starts from the
  // checkpoint's exact bits. Not a cross-device guarantee: another device's FMA or exp gives other weights.
  for (const auto& [name, values] : a.arrays) {
    INFO(name);
    CHECK(values == b.array(name));  // bit-exact
  }
  // Starting over into a folder that holds a model is refused.
  CHECK_THROWS_WITH(train(ctx, config, quiet(straight)), Catch::Contains("--resume"));
}

TEST_CASE("a NaN loss stops training and keeps the last good checkpoint", "[train][nan]") {
  const auto [result, kept] =
      run_with_fault(tiny_config(), 3, "nan", [](TrainOptions& options) { options.inject_nan_at = 7; });
  CHECK(result.status == TrainStatus::NonFinite);
  CHECK_THAT(result.message, Catch::Contains("at step 7") && Catch::Contains("step 6"));
  CHECK(kept.meta.at("step") == 6);
}

TEST_CASE("weights an update made NaN never reach a checkpoint, though the loss was finite", "[train][nan]") {
  // NaN Adam moments before step 7: step 7's loss is computed before its update (finite), the update
  // writes NaN weights; the optimiser's flags stop the run at that very step, before its checkpoint.
  const auto [result, kept] =
      run_with_fault(tiny_config(), 1, "nan_update", [](TrainOptions& options) { options.inject_nan_moments_at = 7; });
  CHECK(result.status == TrainStatus::NonFinite);
  CHECK_THAT(result.message, Catch::Contains("coarse field: non-finite update of 'vanilla MLP layer") &&
                                 Catch::Contains("at step 7") && Catch::Contains("loss was still finite") &&
                                 Catch::Contains("step 7)"));
  CHECK(kept.meta.at("step") == 7);
}

TEST_CASE("a hash-grid gradient overflow stops the step it happens in, naming the table", "[train][nan][strict-step]") {
  // A loss gradient scaled by 1e30 at step 5 overflows the hash grid's fixed-point accumulator (its flag
  // turns the table's gradient into NaN) while the loss itself stays finite. Adam's flags stop the run
  // at step 5 naming the table; without them the NaN table would surface only at the next checkpoint,
  // under a different message.
  TrainConfig config = tiny_config();
  config.model = "hash";
  config.hierarchical = false;
  config.density_activation = "softplus";
  config.hash_levels = 4;
  config.hash_log2_table_size = 10;
  config.hash_finest_resolution = 32;
  config.hash_learning_rate = 1e-2f;
  const auto [result, kept] =
      run_with_fault(config, 1, "nan_gradient", [](TrainOptions& options) { options.inject_gradient_overflow_at = 5; });
  CHECK(result.status == TrainStatus::NonFinite);
  CHECK_THAT(result.message, Catch::Contains("non-finite gradient in 'hash table' at step 5") &&
                                 Catch::Contains("loss was still finite") && Catch::Contains("(step 5)"));
  CHECK(kept.meta.at("step") == 5);
}

TEST_CASE("a torn newest checkpoint falls back to the previous one", "[train][resume]") {
  TrainConfig config = tiny_config();
  config.steps = 5;  // checkpoints at step 3 and at the end (5)
  config.checkpoint_every = 3;
  config.eval_views = 0;
  const fs::path dir = fresh_dir("torn");
  Context& ctx = testing::test_context();
  REQUIRE(train(ctx, config, quiet(dir)).status == TrainStatus::Finished);
  const std::string newest = (dir / kCheckpointFile).string();
  REQUIRE(fs::exists(previous_checkpoint_path(newest)));
  CHECK(load_checkpoint(previous_checkpoint_path(newest)).meta.at("step") == 3);
  fs::resize_file(newest, fs::file_size(newest) / 2);  // a torn write (power loss before the data hit disk)
  CHECK_THROWS_WITH(load_checkpoint(newest), Catch::Contains("truncated"));
  std::ostringstream log;
  const Checkpoint fallback = load_checkpoint_or_previous(newest, &log);
  CHECK(fallback.meta.at("step") == 3);
  CHECK_THAT(log.str(), Catch::Contains("previous checkpoint"));
  // Resume continues from the previous copy and ends where an uninterrupted run ends.
  config.steps = 9;
  TrainOptions resume = quiet(dir);
  resume.resume = true;
  const TrainResult resumed = train(ctx, config, resume);
  CHECK(resumed.status == TrainStatus::Finished);
  CHECK(load_checkpoint(newest).meta.at("step") == 9);
  fs::remove(newest);
  fs::remove(previous_checkpoint_path(newest));
  CHECK_THROWS_WITH(load_checkpoint_or_previous(newest, nullptr), Catch::Contains("cannot open"));
}

TEST_CASE("resume refuses options that would make it another run, unless overridden", "[train][resume]") {
  TrainConfig config = tiny_config();
  config.steps = 4;
  config.checkpoint_every = 2;
  config.eval_views = 0;
  const fs::path dir = fresh_dir("mismatch");
  Context& ctx = testing::test_context();
  REQUIRE(train(ctx, config, quiet(dir)).status == TrainStatus::Finished);
  TrainOptions resume = quiet(dir);
  resume.resume = true;
  TrainConfig changed = read_model_config(dir.string());
  changed.steps = 6;  // a longer run is the same run
  changed.learning_rate *= 2;
  changed.batch_rays = 32;
  CHECK_THROWS_WITH(train(ctx, changed, resume), Catch::Contains("learning_rate") && Catch::Contains("batch_rays") &&
                                                     Catch::Contains("--resume-override"));
  CHECK(load_checkpoint((dir / kCheckpointFile).string()).meta.at("step") == 4);  // nothing was trained
  resume.resume_override = true;
  CHECK(train(ctx, changed, resume).status == TrainStatus::Finished);
  CHECK(load_checkpoint((dir / kCheckpointFile).string()).meta.at("step") == 6);
  // Only the length and the outputs changed: accepted without the override.
  TrainConfig longer = read_model_config(dir.string());
  longer.steps = 8;
  longer.log_every = 1;
  resume.resume_override = false;
  CHECK(train(ctx, longer, resume).status == TrainStatus::Finished);
}
