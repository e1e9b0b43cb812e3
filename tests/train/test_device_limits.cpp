// Device limits as a small device has them, on this one: NERFCL_MAX_ALLOC_BYTES / NERFCL_GLOBAL_MEM_BYTES
// lower the limits nerfcl reads (cl/device.h). A training batch past them is a named error with the
// option that shrinks it and leaves nothing in the model folder; eval and render of a model whose
// training batch no longer fits complete by rendering in smaller chunks, with the same scores.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "nerfcl/train/evaluate.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/orbit.h"
#include "nerfcl/train/scene_device.h"
#include "nerfcl/train/trainer.h"
#include "support/test_context.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
// The `cpu` preset at 25x25: 512 rays x (32 + 64) samples per step. Its images (100 views, 0.8 MB) fit
// in 2 MiB; one layer's activations for the fine pass (512 x 64 samples x 64 wide = 8 MiB) do not.
std::string small_train(const fs::path& out, int steps) {
  return "train --preset cpu --data '" + std::string(NERFCL_SOURCE_DIR) +
         "/data/lego_100' --downscale 4 --time-budget 0 --eval-views 0 --max-test-views 2 --steps " +
         std::to_string(steps) + " --out '" + out.string() + "'";
}

nlohmann::json read_json(const fs::path& path) {
  std::ifstream file(path);
  return nlohmann::json::parse(file);
}
}  // namespace

TEST_CASE("a training batch too big for the device is a named error that leaves nothing behind", "[train][limits]") {
  const fs::path dir = fs::temp_directory_path() / "nerfcl_limits_train";
  fs::remove_all(dir);
  const testing::CommandResult allocation =
      testing::run_command("NERFCL_MAX_ALLOC_BYTES=2M " + std::string(NERFCL_BINARY) + " " + small_train(dir, 2));
  INFO(allocation.output);
  CHECK(allocation.exit_code != 0);
  CHECK_THAT(allocation.output, Catch::Contains("buffer '") && Catch::Contains("CL_DEVICE_MAX_MEM_ALLOC_SIZE") &&
                                    Catch::Contains("2 MiB") && Catch::Contains("lower --batch-rays (now 512)"));
  CHECK_FALSE(fs::exists(dir / "config.json"));
  CHECK_FALSE(fs::exists(dir / "checkpoint.bin"));
  CHECK_FALSE(fs::exists(dir / "train.lock"));
  CHECK(fs::is_empty(dir));  // not even the renders folder

  // The same for the sum of the buffers against the global memory.
  fs::remove_all(dir);
  const testing::CommandResult global =
      testing::run_command("NERFCL_GLOBAL_MEM_BYTES=12M " + std::string(NERFCL_BINARY) + " " + small_train(dir, 2));
  INFO(global.output);
  CHECK(global.exit_code != 0);
  CHECK_THAT(global.output, Catch::Contains("global memory") && Catch::Contains("--batch-rays"));
  CHECK_FALSE(fs::exists(dir / "config.json"));

  // A malformed override is refused by name.
  const testing::CommandResult bad =
      testing::run_command("NERFCL_MAX_ALLOC_BYTES=lots " + std::string(NERFCL_BINARY) + " devices");
  CHECK(bad.exit_code != 0);
  CHECK_THAT(bad.output, Catch::Contains("NERFCL_MAX_ALLOC_BYTES='lots'"));
}

TEST_CASE("eval and render on a device too small for the training batch work in smaller chunks", "[train][limits]") {
  const fs::path model = fs::temp_directory_path() / "nerfcl_limits_model";
  fs::remove_all(model);
  REQUIRE(testing::run_nerfcl(small_train(model, 6)).exit_code == 0);
  const fs::path full = model / "full.json", small = model / "small.json";
  REQUIRE(testing::run_nerfcl("eval --model '" + model.string() + "' --json '" + full.string() + "'").exit_code == 0);
  const testing::CommandResult chunked =
      testing::run_command("NERFCL_MAX_ALLOC_BYTES=2M " + std::string(NERFCL_BINARY) + " eval --model '" +
                           model.string() + "' --json '" + small.string() + "'");
  INFO(chunked.output);
  REQUIRE(chunked.exit_code == 0);
  CHECK_THAT(chunked.output, Catch::Contains("rendering in chunks of 128 rays"));
  // Each ray's render does not depend on the chunk it is in (up to the GEMMs' blocking over rows, which
  // can change the order of a dot product: a few ulp of the colours, far below 1e-3 dB).
  const nlohmann::json a = read_json(full), b = read_json(small);
  REQUIRE(a["views"].size() == b["views"].size());
  for (std::size_t v = 0; v < a["views"].size(); ++v)
    CHECK(b["views"][v]["psnr"].get<double>() == Approx(a["views"][v]["psnr"].get<double>()).margin(1e-3));
  const fs::path renders = model / "renders_small";
  const testing::CommandResult render =
      testing::run_command("NERFCL_MAX_ALLOC_BYTES=2M " + std::string(NERFCL_BINARY) + " render --model '" +
                           model.string() + "' --out '" + renders.string() + "' --orbit 2");
  INFO(render.output);
  CHECK(render.exit_code == 0);
  CHECK(fs::exists(renders / "orbit_0001.png"));
}

TEST_CASE("a model whose training batch exceeds the device's real memory renders in chunks",
          "[train][limits][strict-render]") {
  // On Oclgrind (the strict lane) this is its real 128 MiB device, no override: a tiny hash model is
  // trained on the device, then its config claims a training batch of 2^15 rays, as a model trained on
  // a big GPU would. Those buffers (256K samples x 64-wide activations are 64 MiB per layer, several layers) do not
  // fit, so load_model halves the chunk until they do, and a rendered view must equal the one rendered with the small
  // batch's chunks (per-ray results do not depend on the chunk beyond the GEMMs' row blocking: a few ulp, far below
  // 1e-4).
  Context& ctx = testing::test_context();
  TrainConfig config;
  config.data = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
  config.downscale = 20;  // 5 x 5
  config.model = "hash";
  config.hierarchical = false;
  config.density_activation = "softplus";
  config.hash_levels = 4;
  config.hash_log2_table_size = 10;
  config.hash_finest_resolution = 32;
  config.batch_rays = 64;
  config.coarse_samples = 8;
  config.steps = 1;  // the weights only need to exist: every Oclgrind step costs seconds
  config.eval_views = 0;
  config.max_test_views = 1;
  config.eval_every_seconds = 0;
  config.checkpoint_every = 100000;
  const fs::path dir = fs::temp_directory_path() / "nerfcl_limits_big_batch";
  fs::remove_all(dir);
  TrainOptions options;
  options.out_dir = dir.string();
  options.progress_bar = false;
  REQUIRE(train(ctx, config, options).status == TrainStatus::Finished);

  LoadOptions load = scene_load_options(read_model_config(dir.string()), {"test"});
  load.max_views_per_split = 1;
  const Scene scene = load_scene(config.data, load);
  const DeviceSplit cameras(ctx, scene.test, "test", false, scene.background);
  const RenderedView reference = [&] {
    LoadedModel small = load_model(ctx, dir.string(), scene.background);
    CHECK_FALSE(small.chunk_reduced);
    return render_view(ctx, *small.pipeline, cameras.cameras, 0, cameras.width, cameras.height);
  }();

  nlohmann::json json = read_json(dir / kConfigFile);
  json["batch_rays"] = 1 << 15;
  std::ofstream(dir / kConfigFile) << json.dump(2);
  const LoadedModel big = load_model(ctx, dir.string(), scene.background);
  // Where the device holds 2^15 rays' buffers (PoCL on a host with the memory) nothing is reduced;
  // Oclgrind's 128 MiB must reduce.
  const std::uint64_t memory = ctx.info().global_memory;
  INFO("device memory " << memory << " bytes, chunk " << big.pipeline->capacity_rays() << " rays");
  if (testing::on_simulator()) CHECK(big.chunk_reduced);
  if (big.chunk_reduced) CHECK(big.pipeline->capacity_rays() < std::size_t(1) << 18);
  const RenderedView chunked = render_view(ctx, *big.pipeline, cameras.cameras, 0, cameras.width, cameras.height);
  REQUIRE(chunked.rgb.size() == reference.rgb.size());
  for (std::size_t i = 0; i < reference.rgb.size(); ++i) REQUIRE(std::fabs(chunked.rgb[i] - reference.rgb[i]) <= 1e-4f);
  for (std::size_t i = 0; i < reference.acc.size(); ++i) REQUIRE(std::fabs(chunked.acc[i] - reference.acc[i]) <= 1e-4f);
  fs::remove_all(dir);
}
