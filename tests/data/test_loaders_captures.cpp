// The formats users' captures come in: transforms.json (instant-ngp / nerfstudio) and COLMAP models. Files
// written here, the bundled lego converted to both and loaded back (the same rays up to the stated
// normalisation), and the shared fox and beer captures when present.
#include <catch2/catch.hpp>
#include <cmath>

#include "data_test_util.h"
#include "nerfcl/data/colmap_loader.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/data/scene_convert.h"
#include "nerfcl/data/transforms_loader.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

namespace {

std::string frame_json(const std::string& file, const std::array<float, 16>& pose, const std::string& extra = "") {
  return "{\"file_path\": \"" + file + "\", \"transform_matrix\": " + testing::matrix_json(pose) + extra + "}";
}

// n frames images/f_<i>.png of 16 x 12 RGB and a transforms.json with `header` keys; frames listed in
// `absent` get no image.
void write_capture(const std::string& folder, int n, const std::string& header, const std::vector<int>& absent = {},
                   const std::string& frame_extra = "") {
  fs::create_directories(fs::path(folder) / "images");
  std::string frames;
  for (int i = 0; i < n; ++i) {
    const std::string file = "images/f_" + std::to_string(10 + i) + ".png";
    if (std::find(absent.begin(), absent.end(), i) == absent.end())
      write_image((fs::path(folder) / file).string(), testing::random_8bit_image(16, 12, 3, 70u + i));
    frames += (i ? ", " : "") + frame_json(i % 2 ? file : "./" + file.substr(0, file.size() - 4),
                                           testing::test_pose(0.2 * i, 0.1f, 0.2f, 4.0f), i == 1 ? frame_extra : "");
  }
  testing::write_text((fs::path(folder) / "transforms.json").string(),
                      "{" + header + (header.empty() ? "" : ", ") + "\"frames\": [" + frames + "]}");
}

std::string load_error(const std::string& path) {
  try {
    load_scene(path);
  } catch (const Error& error) {
    return error.what();
  }
  return "";
}

}  // namespace

TEST_CASE("transforms.json: fl_x intrinsics, OPENCV lens, per-frame keys, nerfstudio's split, missing images",
          "[data][transforms]") {
  TempDir dir;
  const std::string folder = dir.str();
  write_capture(folder, 10,
                "\"fl_x\": 20, \"fl_y\": 21, \"cx\": 8.5, \"cy\": 5.5, \"k1\": 0.05, \"k2\": -0.01, \"p1\": 0.001, "
                "\"p2\": -0.001, \"w\": 16, \"h\": 12, \"aabb_scale\": 2, \"scale\": 0.5, \"offset\": [0.5, 0.5, 0.6]",
                {4}, ", \"fl_x\": 30");
  const Scene scene = load_scene(folder);
  CHECK(scene.format == SceneFormat::Transforms);
  // 9 frames with images, sorted by name: ceil(0.9 * 9) = 9 train at floor(linspace(0, 8, 9)) = all of them.
  CHECK(scene.train.size() == 9);
  CHECK(scene.test.empty());
  REQUIRE(scene.notes.size() >= 2);
  CHECK_THAT(scene.notes[0], Catch::Contains("skipped 1 of 10") && Catch::Contains("f_14"));
  const View& first = scene.train[0];
  CHECK(first.name == "images/f_10");
  CHECK((first.intrinsics.fx == 20 && first.intrinsics.fy == 21 && first.intrinsics.cx == 8.5f));
  CHECK((first.intrinsics.k1 == 0.05f && first.intrinsics.k2 == -0.01f && first.intrinsics.p2 == -0.001f));
  CHECK(scene.train[1].intrinsics.fx == 30);  // f_11 carries its own fl_x
  // World = (0.5 p + o - 0.5) / 0.33: the pose (0.1, 0.2, 4) -> (0.05/0.33, 0.1/0.33, 2.1/0.33).
  CHECK(camera_center(first.camera_to_world)[0] == Approx(0.05 / 0.33).epsilon(1e-6));
  CHECK(camera_center(first.camera_to_world)[2] == Approx((2.0 + 0.1) / 0.33).epsilon(1e-6));
  REQUIRE(scene.bounds);
  CHECK(scene.bounds->hi[0] == Approx(1.0 / 0.33).epsilon(1e-6));  // aabb_scale 2 -> half extent 2 / 0.66
  CHECK(scene.near_plane > 0);
  CHECK(scene.far_plane > scene.near_plane);
}

TEST_CASE("transforms.json: nerfstudio's 90% rule on 10 frames holds out frame 8", "[data][transforms]") {
  TempDir dir;
  write_capture(dir.str(), 10, "\"camera_angle_x\": 0.9");
  const Scene scene = load_scene(dir.str());
  // numpy: np.linspace(0, 9, 9, dtype=int) = [0 1 2 3 4 5 6 7 9]; the rest, [8], is the eval split.
  REQUIRE(scene.test.size() == 1);
  CHECK(scene.test[0].name == "images/f_18");
  CHECK(scene.train.size() == 9);
  CHECK(scene.train[0].intrinsics.fx == Approx(8.0 / std::tan(0.45)).epsilon(1e-6));
  CHECK(scene.train[0].intrinsics.fy == scene.train[0].intrinsics.fx);
  CHECK(scene.train[0].intrinsics.k1 == 0);
}

TEST_CASE("transforms.json: bad intrinsics and unsupported lenses get named errors", "[data][transforms]") {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"\"w\": 16, \"h\": 12", "no focal length"},
      {"\"fl_x\": 20, \"k3\": 0.1", "k3"},
      {"\"fl_x\": 20, \"camera_model\": \"OPENCV_FISHEYE\"", "OPENCV_FISHEYE"},
      {"\"fl_x\": 20, \"w\": 17", "but the images are 16x12"},
      {"\"fl_x\": 20, \"aabb_scale\": 0.5", "aabb_scale"},
      {"\"fl_x\": 20, \"scale\": -1", "\"scale\" must be positive"},
      {"\"fl_x\": 5, \"k1\": -0.5", "cannot be inverted"},
      {"\"fl_x\": \"twenty\"", "\"fl_x\" is not a number"},
  };
  for (const auto& [header, message] : cases) {
    INFO(header);
    TempDir dir;
    write_capture(dir.str(), 3, header);
    CHECK_THAT(load_error(dir.str()), Catch::Contains(message));
  }
  TempDir none;
  write_capture(none.str(), 2, "\"fl_x\": 20", {0, 1});
  CHECK_THAT(load_error(none.str()), Catch::Contains("none of its 2 frames has an image file"));
}

TEST_CASE("the bundled lego in three formats: the same views, rays and pixels", "[data][transforms][colmap]") {
  TempDir dir;
  const std::string blender = testing::source_dir() + "/data/lego_100";
  const std::string as_json = dir.str() + "/transforms", as_colmap = dir.str() + "/colmap";
  CHECK(convert_blender_scene(blender, as_json, ConvertFormat::Transforms).views_written == 125);
  CHECK(convert_blender_scene(blender, as_colmap, ConvertFormat::ColmapText).views_written == 125);
  LoadOptions options;
  options.background = std::array<float, 3>{1, 1, 1};
  const Scene a = load_scene(blender, options), b = load_scene(as_json, options), c = load_scene(as_colmap, options);
  CHECK(b.format == SceneFormat::Transforms);
  CHECK(c.format == SceneFormat::Colmap);
  // COLMAP's rule moves and scales the world; the test computes it from the Blender poses in the order the
  // loader sorts images (by name).
  std::vector<const View*> by_name;
  for (const auto* split : {&a.train, &a.test})
    for (const View& view : *split) by_name.push_back(&view);
  std::sort(by_name.begin(), by_name.end(), [](const View* x, const View* y) { return x->name < y->name; });
  std::vector<std::array<float, 16>> poses;
  for (const View* view : by_name) poses.push_back(view->camera_to_world);
  const PoseNormalization norm = colmap2nerf_normalization(poses);
  CHECK(norm.scale == Approx(4.0 / 4.03).epsilon(0.01));
  for (const std::string split : {"train", "test"}) {
    const std::vector<View>&va = a.split(split), &vb = b.split(split), &vc = c.split(split);
    REQUIRE(va.size() == vb.size());
    REQUIRE(va.size() == vc.size());
    // Both loaders order views by name, as nerfstudio does.
    std::vector<const View*> sorted_a;
    for (const View& view : va) sorted_a.push_back(&view);
    std::sort(sorted_a.begin(), sorted_a.end(), [](const View* x, const View* y) { return x->name < y->name; });
    for (std::size_t i = 0; i < va.size(); ++i) {
      INFO(split << " view " << i);
      // transforms.json keeps the Blender world exactly (scale/offset at instant-ngp's defaults:
      // (0.33 p + 0.5 - 0.5) / 0.33 rounds back to p in float).
      const View& blender_view = *sorted_a[i];
      CHECK(vb[i].name == blender_view.name);
      for (int k = 0; k < 16; ++k)
        CHECK(vb[i].camera_to_world[k] == Approx(blender_view.camera_to_world[k]).margin(1e-6));
      CHECK((vb[i].intrinsics.fx == Approx(blender_view.intrinsics.fx) &&
             vb[i].intrinsics.cx == blender_view.intrinsics.cx));
      CHECK((vb[i].rgb == blender_view.rgb && vb[i].alpha == blender_view.alpha));
      // COLMAP: pose = normalisation of the Blender pose. A quaternion holds an exact rotation, the Blender
      // matrices are orthonormal only to their JSON's float digits (~1e-6), so entries move by up to a few
      // 1e-6; 1e-5 bounds it.
      CHECK(vc[i].name == blender_view.name);
      const std::array<float, 16> expected = norm.apply_pose(blender_view.camera_to_world);
      for (int k = 0; k < 16; ++k) CHECK(vc[i].camera_to_world[k] == Approx(expected[k]).margin(1e-5));
      CHECK(vc[i].intrinsics.fx == Approx(blender_view.intrinsics.fx).epsilon(1e-7));
      CHECK((vc[i].intrinsics.cx == blender_view.intrinsics.cx && vc[i].intrinsics.cy == blender_view.intrinsics.cy));
      CHECK(vc[i].rgb == blender_view.rgb);
      // The same pixel's ray: direction R d_cam maps by the normalisation's rotation, origin by the similarity.
      const std::array<float, 3> d_cam = image_to_camera_direction(
          17.5f, 60.5f, vc[i].intrinsics.fx, vc[i].intrinsics.fy, vc[i].intrinsics.cx, vc[i].intrinsics.cy);
      const std::array<float, 3> d_blender = camera_to_world_direction(blender_view.camera_to_world, d_cam);
      const std::array<float, 3> d_colmap = camera_to_world_direction(vc[i].camera_to_world, d_cam);
      const std::array<double, 3> rotated = norm.apply_point(
          {norm.centre[0] + d_blender[0], norm.centre[1] + d_blender[1], norm.centre[2] + d_blender[2]});
      for (int k = 0; k < 3; ++k) CHECK(d_colmap[k] == Approx(rotated[k] / norm.scale).margin(1e-5));
    }
  }
}

TEST_CASE("instant-ngp's fox loads from its transforms.json", "[data][transforms][scenes]") {
  if (!testing::have_shared("captures/fox")) return;
  LoadOptions options;
  options.downscale = 8;
  const SceneSummary summary = inspect_scene(testing::shared_data_dir() + "/captures/fox", options);
  CHECK(summary.format == SceneFormat::Transforms);
  // 67 frames, 50 with images: 45 train, 5 test by nerfstudio's rule.
  CHECK(summary.splits[0].views == 45);
  CHECK(summary.splits[2].views == 5);
  const Intrinsics& k = summary.splits[0].intrinsics;
  CHECK((k.width == 135 && k.height == 240));
  CHECK(k.fx == Approx(1375.52 / 8).epsilon(1e-6));
  CHECK(k.cy == Approx(965.268 / 8).epsilon(1e-6));
  CHECK(k.k1 == Approx(0.0578421).epsilon(1e-6));
  REQUIRE(summary.bounds);
  CHECK(summary.bounds->hi[0] == Approx(4 / 0.66).epsilon(1e-6));
  CHECK_THAT(summary.notes[0], Catch::Contains("skipped 17 of 67"));
}

TEST_CASE("the beer capture loads from its COLMAP binary model", "[data][colmap][scenes]") {
  if (!testing::have_shared("captures/beer_colmap")) return;
  LoadOptions options;
  options.downscale = 8;
  const SceneSummary summary = inspect_scene(testing::shared_data_dir() + "/captures/beer_colmap", options);
  CHECK(summary.format == SceneFormat::Colmap);
  CHECK(summary.splits[0].views == 62);  // 71 images, every 8th (9 of them) held out
  CHECK(summary.splits[2].views == 9);
  const Intrinsics& k = summary.splits[0].intrinsics;
  CHECK((k.width == 90 && k.height == 160));
  CHECK(k.k1 != 0);  // SIMPLE_RADIAL
  CHECK(k.k2 == 0);
  CHECK(summary.near_plane > 0);
  CHECK(summary.far_plane > 2 * summary.near_plane);
  REQUIRE(summary.bounds);  // from the 4 414 sparse points
  // The mean camera distance from the centre is 4 after normalisation.
  const Aabb& cams = summary.camera_bounds;
  for (int a = 0; a < 3; ++a) CHECK(std::fabs(cams.lo[a]) < 8);
}
