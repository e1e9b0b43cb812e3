// The device memory plan against the device tally of what a run really allocates (the bundled lego with
// the default preset, and an 800-pixel-like scene at detail level 3 with the sparse update), and the
// refusal of a run that does not fit: a clear error, a non-zero exit, nothing written.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "nerfcl/data/conventions.h"
#include "nerfcl/nn/pixels8.h"
#include "nerfcl/train/memory_plan.h"
#include "nerfcl/train/pipeline.h"
#include "nerfcl/train/scene_scale.h"
#include "nerfcl/train/train_step.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// What train() allocates for a resolved config, after two steps (the lazily allocated buffers: gradients,
// the density pass, the fixed-point sums, an occupancy update's lists): the tally's growth in bytes. The
// grid is updated at both steps and its warm-up ends after the first, so the second update picks cells.
std::size_t allocated_by_training(Context& ctx, TrainConfig config, const Scene& scene) {
  config.occupancy_update_interval = 1;
  config.occupancy_warmup = 1;
  const std::size_t before = ctx.allocated_device_memory();
  std::size_t peak = 0;
  {
    DeviceSplit train(ctx, scene.train, "train", true, scene.background);
    DeviceSplit test(ctx, scene.test, "test", false, scene.background);
    BatchSource batches(ctx, train, config);
    const auto pipeline = make_training_pipeline(ctx, config, batches.batch(), scene.background);
    TrainStepBuffers buffers(ctx, batches.batch());
    for (std::int64_t step = 0; step < 2; ++step) {
      enqueue_train_step(ctx, *pipeline, train, batches, buffers, step, config.seed);
      pipeline->read_loss();
    }
    peak = ctx.allocated_device_memory() - before;
  }
  return peak;
}

// A scene of `views` W x W RGBA views whose pixels are 8-bit levels, cameras on a ring at distance 4.
Scene ring_scene(int width, int views) {
  Scene scene;
  scene.background = {1, 1, 1};
  scene.near_plane = 2;
  scene.far_plane = 6;
  scene.bounds = Aabb{{-1.5f, -1.5f, -1.5f}, {1.5f, 1.5f, 1.5f}};
  const float f = 0.5f * float(width) / std::tan(0.5f * 0.6911112f);
  for (int i = 0; i < views + 1; ++i) {
    View v;
    v.name = "ring/" + std::to_string(i);
    const float a = 6.2831853f * float(i) / float(views + 1), c = std::cos(a), s = std::sin(a);
    // Camera looking at the origin from (4 s, 0, 4 c): its -z axis points inwards.
    v.camera_to_world = {c, 0, s, 4 * s, 0, 1, 0, 0, -s, 0, c, 4 * c, 0, 0, 0, 1};
    v.intrinsics.fx = v.intrinsics.fy = f;
    v.intrinsics.cx = v.intrinsics.cy = 0.5f * float(width);
    v.intrinsics.width = v.intrinsics.height = width;
    const std::size_t pixels = std::size_t(width) * width;
    v.rgb.assign(pixels * 3, 1.0f);
    v.alpha.assign(pixels, 0.0f);
    for (std::size_t p = 0; p < pixels; p += 7) {
      v.alpha[p] = level_value(200);
      for (int k = 0; k < 3; ++k)
        v.rgb[3 * p + std::size_t(k)] = composite_over_background(level_value(40 * k), v.alpha[p], 1.0f);
    }
    (i < views ? scene.train : scene.test).push_back(std::move(v));
  }
  return scene;
}

}  // namespace

TEST_CASE("the memory plan matches what a run allocates", "[train][memory]") {
  Context& ctx = test_context();
  SECTION("the bundled lego with the default preset") {
    TrainConfig config = TrainConfig::load(std::string(NERFCL_SOURCE_DIR) + "/configs/cpu-hash-skip.json");
    config.data = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
    LoadOptions load;
    load.splits = {"train", "test"};
    const Scene scene = load_scene(config.data, load);
    resolve_config_from_scene(config, scene);
    const MemoryPlan plan = plan_training_memory(config, scene);
    const std::size_t real = allocated_by_training(ctx, config, scene);
    INFO("plan " << plan.describe() << ", allocated " << real << " bytes");
    // The plan leaves out buffers of a few KiB (scan sums, the loss partials, per-level layouts) and rounds
    // nothing else: within 2% of the tally (and never the other way by more, it counts every large buffer).
    CHECK(double(plan.total()) == Approx(double(real)).epsilon(0.02));
    // 8-bit RGBA levels: 4 bytes a pixel, and every view's camera.
    CHECK(plan.train_images ==
          scene.train.size() * 100u * 100u * 4u + (scene.train.size() + scene.test.size()) * sizeof(nerfcl_camera));
  }
  SECTION("an 800-pixel-like scene at detail level 3, with the sparse update") {
    const Scene scene = ring_scene(lane_size(800, 200), 3);
    TrainConfig config = TrainConfig::load(std::string(NERFCL_SOURCE_DIR) + "/configs/cpu-hash-skip.json");
    config.hash_sparse_update = true;
    config.batch_rays = 1024;
    resolve_config_from_scene(config, scene);
    if (!on_simulator()) REQUIRE(config.hash_log2_table_size == 19);
    const MemoryPlan plan = plan_training_memory(config, scene);
    const std::size_t real = allocated_by_training(ctx, config, scene);
    INFO("plan " << plan.describe() << ", allocated " << real << " bytes");
    CHECK(double(plan.total()) == Approx(double(real)).epsilon(0.02));
  }
}

TEST_CASE("a run that does not fit is refused with its plan, before anything is written", "[train][memory]") {
  DeviceInfo small;
  small.device_name = "small device";
  small.global_memory = 64u << 20;
  small.max_allocation = 16u << 20;
  MemoryPlan plan;
  plan.train_images = 40u << 20;
  plan.model = 30u << 20;
  plan.largest = 40u << 20;
  CHECK_THROWS_WITH(require_plan_fits(plan, small, TrainConfig()),
                    Catch::Contains("needs about 70 MiB") &&
                        Catch::Contains("more than small device's 64 MiB of global memory") &&
                        Catch::Contains("lower --batch-rays (now 1024)"));
  plan.model = 10u << 20;
  CHECK_THROWS_WITH(require_plan_fits(plan, small, TrainConfig()),
                    Catch::Contains("a buffer of about 40 MiB") && Catch::Contains("CL_DEVICE_MAX_MEM_ALLOC_SIZE"));
  plan.largest = 8u << 20;
  CHECK_NOTHROW(require_plan_fits(plan, small, TrainConfig()));

  // End to end: the bundled lego on a device said to hold 40 MiB.
  namespace fs = std::filesystem;
  const fs::path out = fs::temp_directory_path() / "nerfcl_memory_refusal";
  fs::remove_all(out);
  const CommandResult r = run_command("NERFCL_GLOBAL_MEM_BYTES=40M " + std::string(NERFCL_BINARY) + " train --out " +
                                      out.string() + " --steps 5 --time-budget 0 2>&1");
  INFO(r.output);
  CHECK(r.exit_code == 1);
  CHECK(r.output.find("this run needs about") != std::string::npos);
  CHECK(r.output.find("more than") != std::string::npos);
  CHECK_FALSE(fs::exists(out / "config.json"));
  CHECK_FALSE(fs::exists(out / "checkpoint.bin"));
  fs::remove_all(out);
}
