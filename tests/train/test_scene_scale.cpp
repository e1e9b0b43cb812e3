// Settings by the scene's scale: the box's size in pixels against a hand computation for each space,
// the detail level's thresholds, the values each level gives, given values kept, and the bundled
// 100×100 lego resolving to the level-0 values the default preset was measured with.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/data/scene.h"
#include "nerfcl/render/contraction.h"
#include "nerfcl/train/scene_scale.h"

using namespace nerfcl;

namespace {

// A camera at distance d on the +z axis, looking at the origin, with focal f and a W x W image.
View camera_at(double d, float f, int width) {
  View v;
  v.name = "synthetic";
  v.camera_to_world = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, float(d), 0, 0, 0, 1};
  v.intrinsics.fx = v.intrinsics.fy = f;
  v.intrinsics.cx = v.intrinsics.cy = 0.5f * float(width);
  v.intrinsics.width = v.intrinsics.height = width;
  return v;
}

// Three views at distances 3, 4 and 6 (the median is 4): the lego's box [-1.5, 1.5]^3 at W pixels.
Scene scene_of(int width) {
  Scene scene;
  const float f = 0.5f * float(width) / std::tan(0.5f * 0.6911112f);  // the lego's camera_angle_x
  for (double d : {3.0, 4.0, 6.0}) scene.train.push_back(camera_at(d, f, width));
  return scene;
}

TrainConfig world_config() {
  TrainConfig c;
  c.scene_space = "world";
  c.scene_box = {-1.5f, -1.5f, -1.5f, 1.5f, 1.5f, 1.5f};
  for (int* field :
       {&c.hash_finest_resolution, &c.hash_log2_table_size, &c.occupancy_resolution, &c.march_refined_samples,
        &c.render_march_samples, &c.supersample, &c.render_supersample, &c.occupancy_update_interval})
    *field = kByTheScene;
  c.occupancy_probe_fraction = kByTheScene;
  return c;
}

}  // namespace

TEST_CASE("box pixels: the box's size in training pixels, by space", "[train][scale]") {
  // World: E f / d at the median distance 4, f = 0.5 W / tan(0.5 · 0.6911112) = 1.39 W. The box
  // [-1, 1]^3 (E = 2): 0.69 W, under the frame; the lego's [-1.5, 1.5]^3 (E = 3): 1.04 W, the frame's W.
  TrainConfig small_box = world_config();
  small_box.scene_box = {-1, -1, -1, 1, 1, 1};
  for (int w : {100, 800}) {
    const double f = 0.5 * w / std::tan(0.5 * double(0.6911112f));
    CHECK(box_pixels(small_box, scene_of(w)) == Approx(2.0 * f / 4.0).epsilon(1e-6));
    CHECK(box_pixels(world_config(), scene_of(w)) == double(w));
  }
  // Cameras close to the box: E f / d = 3 · 139 / {1, 1.2, 2} = 417, 347, 208 for W = 100, each more than
  // the frame, so every view counts its 100 pixels.
  Scene close;
  const float f100 = 0.5f * 100.0f / std::tan(0.5f * 0.6911112f);
  for (double d : {1.0, 1.2, 2.0}) close.train.push_back(camera_at(d, f100, 100));
  CHECK(box_pixels(world_config(), close) == 100.0);
  close.train[2] = camera_at(6.0, f100, 100);  // E f / d = 69.5: the median is still a capped view
  CHECK(box_pixels(world_config(), close) == 100.0);
  close.train[1] = camera_at(5.0, f100, 100);  // 83.4: the median view, under its frame
  CHECK(box_pixels(world_config(), close) == Approx(3.0 * f100 / 5.0).epsilon(1e-6));
  // NDC: the box's x width (3) times W / 2.
  TrainConfig ndc = world_config();
  ndc.scene_space = "ndc";
  CHECK(box_pixels(ndc, scene_of(504)) == Approx(3.0 * 504 / 2.0).epsilon(1e-9));
  // Contracted: twice the inner cube's side 2 h (h = 1 / unit = 0.25 here), from the frame's centre
  // (0, 0, 1) at the median distance |4 - 1| = 3: 2 · 0.5 · 278 / 3 = 92.6 of the views' 200 pixels.
  TrainConfig contract = world_config();
  contract.scene_space = "contract";
  contract.contract_frame = ContractionFrame{{0.0f, 0.0f, 1.0f}, 4.0f}.to_values();
  contract.scene_box = {-2, -2, -2, 2, 2, 2};
  const double f = 0.5 * 200 / std::tan(0.5 * double(0.6911112f));
  CHECK(box_pixels(contract, scene_of(200)) == Approx(2.0 * 0.5 * f / 3.0).epsilon(1e-6));
  // A larger inner cube (h = 2), as a capture whose cameras stand inside it: 741 px, capped at the frame.
  contract.contract_frame = ContractionFrame{{0.0f, 0.0f, 1.0f}, 0.5f}.to_values();
  CHECK(box_pixels(contract, scene_of(200)) == 200.0);
}

TEST_CASE("detail level: powers of two of the reference box, clamped to [0, 3]", "[train][scale]") {
  CHECK(detail_level(kReferenceBoxPixels) == 0);
  CHECK(detail_level(kReferenceBoxPixels * 1.41) == 0);  // below sqrt(2): rounds down
  CHECK(detail_level(kReferenceBoxPixels * 1.42) == 1);
  CHECK(detail_level(kReferenceBoxPixels * 4) == 2);
  CHECK(detail_level(kReferenceBoxPixels * 8) == 3);
  CHECK(detail_level(kReferenceBoxPixels * 64) == 3);
  CHECK(detail_level(kReferenceBoxPixels / 4) == 0);
  CHECK(detail_level(0.0) == 0);
  CHECK(detail_level(std::nan("")) == 0);
}

TEST_CASE("resolve_scene_scale: the values of each level, given values kept", "[train][scale]") {
  struct Expected {
    int width, level, finest, table, grid, refined, render, ss, render_ss, interval;
    float probes;
  };
  // Widths whose box (3 f / 4 px) lands on levels 0-3: 100 -> 103 px, 200 -> 207, 400 -> 414, 800 -> 827.
  for (const Expected& e : {Expected{100, 0, 256, 16, 64, 256, 512, 2, 3, 8, 0.25f},
                            Expected{200, 1, 512, 17, 64, 512, 1024, 1, 1, 8, 0.25f},
                            Expected{400, 2, 1024, 18, 128, 1024, 1024, 1, 1, 16, 0.03125f},
                            Expected{800, 3, 2048, 19, 128, 1024, 1024, 1, 1, 16, 0.03125f}}) {
    INFO("width " << e.width);
    const Scene scene = scene_of(e.width);
    TrainConfig c = world_config();
    REQUIRE(detail_level(box_pixels(c, scene)) == e.level);
    resolve_scene_scale(c, scene);
    CHECK(c.hash_finest_resolution == e.finest);
    CHECK(c.hash_log2_table_size == e.table);
    CHECK(c.occupancy_resolution == e.grid);
    CHECK(c.march_refined_samples == e.refined);
    CHECK(c.render_march_samples == e.render);
    CHECK(c.supersample == e.ss);
    CHECK(c.render_supersample == e.render_ss);
    CHECK(c.occupancy_update_interval == e.interval);
    CHECK(c.occupancy_probe_fraction == e.probes);
    CHECK_NOTHROW(c.validate());
    CHECK(describe_scene_scale(c, scene).find("detail level " + std::to_string(e.level)) != std::string::npos);
  }
  // A value the user gave is not the scene's to choose.
  TrainConfig given = world_config();
  given.hash_finest_resolution = 700;
  given.supersample = 4;
  resolve_scene_scale(given, scene_of(800));
  CHECK(given.hash_finest_resolution == 700);
  CHECK(given.supersample == 4);
  CHECK(given.hash_log2_table_size == 19);
}

TEST_CASE("the default preset's scale fields are by the scene and give the 100x100 lego its values", "[train][scale]") {
  TrainConfig preset = TrainConfig::load(std::string(NERFCL_SOURCE_DIR) + "/configs/cpu-hash-skip.json");
  CHECK(preset.hash_finest_resolution == kByTheScene);
  CHECK_NOTHROW(preset.validate());
  preset.data = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
  LoadOptions options;
  options.splits = {"train"};
  const Scene scene = load_scene(preset.data, options);
  resolve_config_from_scene(preset, scene);
  CHECK(box_pixels(preset, scene) == 100.0);  // E f / d is about 103: the views frame 100 pixels
  CHECK(preset.hash_finest_resolution == 256);
  CHECK(preset.hash_log2_table_size == 16);
  CHECK(preset.occupancy_resolution == 64);
  CHECK(preset.march_refined_samples == 256);
  CHECK(preset.render_march_samples == 512);
  CHECK(preset.supersample == 2);
  CHECK(preset.render_supersample == 3);
  CHECK(preset.occupancy_update_interval == 8);
  CHECK(preset.occupancy_probe_fraction == 0.25f);
}
