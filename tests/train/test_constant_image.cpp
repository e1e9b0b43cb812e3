// The default preset must find a thin object from its first steps: trained on the analytic thin scene
// it must leave the constant image (everything transparent) far behind, where training over the fixed
// white background sits at exactly that image (the plateau the random background removes).
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "nerfcl/train/trainer.h"
#include "support/test_context.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
// The default preset (configs/cpu-hash-skip.json) on data/thin_100 at 50 x 50, 250 steps of 512 rays.
TrainConfig thin_scene_run(const std::string& train_background) {
  TrainConfig c = TrainConfig::load(std::string(NERFCL_SOURCE_DIR) + "/configs/cpu-hash-skip.json");
  c.data = std::string(NERFCL_SOURCE_DIR) + "/data/thin_100";
  c.downscale = 2;
  c.train_background = train_background;
  c.batch_rays = 512;
  c.steps = 250;
  c.time_budget = 0;
  c.eval_views = 3;
  c.max_test_views = 3;
  c.eval_every = 0;
  c.eval_every_seconds = 0;
  c.checkpoint_every = 100000;
  c.log_every = 50;
  return c;
}

TrainResult run(const TrainConfig& config, const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_constant_" + name);
  fs::remove_all(dir);
  TrainOptions options;
  options.out_dir = dir.string();
  options.progress_bar = false;
  return train(testing::test_context(), config, options);
}
}  // namespace

TEST_CASE("the default preset learns a thin object instead of sitting at the constant image", "[skip][e2e]") {
  const TrainResult result = run(thin_scene_run("random"), "random");
  REQUIRE(result.status == TrainStatus::Finished);
  REQUIRE(!result.evaluations.empty());
  const EvalPoint& last = result.evaluations.back();
  INFO("held-out PSNR " << last.psnr << " dB; the background alone scores " << last.background_psnr << " dB");
  // Measured on PoCL with a softplus-density default: 31.15 dB over 3 views, where the plain background scores 15.99 dB
  // (the fixed-background run below, stuck at it): 15.2 dB above it. A model stuck at "everything transparent" scores
  // the background's PSNR exactly, so the 8 dB bar leaves 7.2 dB for another device's rounding (which changes the whole
  // training trajectory) and 8 dB over the trivial predictor. NaN fails the >. The exp-density default with the refined
  // step passes it too (suite runs).
  CHECK_FALSE(last.constant_image);
  CHECK(last.psnr > last.background_psnr + 8.0);
}

TEST_CASE("training over the fixed background is caught sitting at the constant image", "[skip][e2e]") {
  // The same run over the fixed white background: measured 15.99 dB after 250 steps, the plain
  // background's score. This is the failure the trainer now reports ("still a constant image") and the test above
  // guards against; if this one ever learns, the trap is gone for fixed backgrounds too.
  const TrainResult result = run(thin_scene_run("fixed"), "fixed");
  REQUIRE(result.status == TrainStatus::Finished);
  const EvalPoint& last = result.evaluations.back();
  INFO("held-out PSNR " << last.psnr << " dB; the background alone scores " << last.background_psnr << " dB");
  CHECK(last.constant_image);
  // Stuck means within 1 dB of the background's score (measured 15.99 dB against its 15.99, equal to 2
  // decimals, so nearly the whole 1 dB is margin; other devices not measured). NaN fails the <.
  CHECK(std::fabs(last.psnr - last.background_psnr) < 1.0);
  CHECK_THAT(result.message, Catch::Contains("constant image"));
}
