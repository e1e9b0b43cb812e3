// The Blender loader and load_scene dispatch on small synthetic scenes written into a temp folder:
// pixel values against a double-precision compositing reference, downscale, options, and every
// bad-input case with its message.
#include <catch2/catch.hpp>

#include "data_test_util.h"
#include "nerfcl/data/blender_loader.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

namespace {
constexpr double kAngle = 0.69111120700836;

// Reference: composite straight RGBA over bg in double, then the mean of factor x factor blocks.
std::vector<double> reference_rgb(const Image& rgba, const std::array<float, 3>& bg, int factor) {
  const int w = rgba.width / factor, h = rgba.height / factor;
  std::vector<double> out(static_cast<std::size_t>(w) * h * 3, 0.0);
  for (int y = 0; y < rgba.height; ++y)
    for (int x = 0; x < rgba.width; ++x) {
      const float* px = &rgba.data[(static_cast<std::size_t>(y) * rgba.width + x) * 4];
      for (int k = 0; k < 3; ++k)
        out[((y / factor) * w + x / factor) * 3 + k] +=
            (static_cast<double>(px[k]) * px[3] + static_cast<double>(bg[k]) * (1.0 - px[3])) / (factor * factor);
    }
  return out;
}

// Host loader: a float composite per pixel (4 roundings of values <= 1, <= 2.4e-7), then a double block mean
// rounded once to float (3e-8), against the same float inputs in double: <= 3e-7; 2e-6 leaves 6x.
void check_pixels(const View& view, const std::vector<double>& ref) {
  REQUIRE(view.rgb.size() == ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) REQUIRE(view.rgb[i] == Approx(ref[i]).margin(2e-6));
}

std::string load_error(const std::string& path, const LoadOptions& options = {}) {
  try {
    load_scene(path, options);
  } catch (const Error& error) {
    return error.what();
  }
  return "(no error)";
}
}  // namespace

TEST_CASE("Blender scenes load with poses, intrinsics and composited pixels", "[data][loaders][blender]") {
  TempDir dir;
  const std::vector<Image> images = testing::make_blender_scene(dir.str(), 3, 2, 12, 8, kAngle);
  const Scene scene = load_scene(dir.str());
  CHECK(scene.format == SceneFormat::Blender);
  REQUIRE(scene.train.size() == 3);
  REQUIRE(scene.test.size() == 2);
  CHECK(scene.val.empty());  // no transforms_val.json: fine
  // Exact: Blender's fixed near/far/box constants, the default background and 0.5 W are copied or exact.
  CHECK(scene.near_plane == 2.0f);
  CHECK(scene.far_plane == 6.0f);
  CHECK(scene.background == std::array<float, 3>{1, 1, 1});  // white by default
  REQUIRE(scene.bounds.has_value());
  CHECK(scene.bounds->lo == std::array<float, 3>{-1.5f, -1.5f, -1.5f});
  CHECK(scene.train[1].name == "train/r_1");
  CHECK(scene.test[0].name == "test/r_0");
  const Intrinsics& k = scene.train[0].intrinsics;
  CHECK(k.width == 12);
  CHECK(k.height == 8);
  CHECK(k.fx == Approx(0.5 * 12 / std::tan(0.5 * kAngle)).epsilon(1e-6));  // the double focal rounded to float: 6e-8
  CHECK(k.fy == k.fx);  // exact: both are the same double cast to float
  CHECK(k.cx == 6.0f);
  CHECK(k.cy == 4.0f);
  // Exact: the pose is written with 17 digits and parsed back to the same floats.
  CHECK(scene.train[2].camera_to_world == testing::test_pose(0.3 * 2, 0.1f * 2, 0.5f, 4.0f));
  for (std::size_t i = 0; i < 3; ++i) check_pixels(scene.train[i], reference_rgb(images[i], {1, 1, 1}, 1));
  check_pixels(scene.test[1], reference_rgb(images[4], {1, 1, 1}, 1));
  CHECK(&scene.split("train") == &scene.train);
  CHECK(&scene.split("val") == &scene.val);
  CHECK_THROWS_WITH(scene.split("validation"), Catch::Contains("unknown split 'validation'"));
  // Min and max of copied camera centres: exact (0.1f * 2 is the float 0.2f, so the Approx is only slack).
  const Aabb box = camera_bounds(scene);
  CHECK(box.lo[0] == 0.0f);
  CHECK(box.hi[0] == Approx(0.2f));
  CHECK(box.lo[2] == 4.0f);
}

TEST_CASE("Blender load options: background, downscale, splits, view limit", "[data][loaders][blender]") {
  TempDir dir;
  const std::vector<Image> images = testing::make_blender_scene(dir.str(), 2, 1, 12, 8, kAngle);
  LoadOptions black;
  black.background = std::array<float, 3>{0, 0, 0};
  check_pixels(load_scene(dir.str(), black).train[0], reference_rgb(images[0], {0, 0, 0}, 1));
  LoadOptions custom;
  custom.background = parse_background("0.2,0.5,0.9");
  custom.threads = 1;
  check_pixels(load_scene(dir.str(), custom).train[1], reference_rgb(images[1], {0.2f, 0.5f, 0.9f}, 1));

  LoadOptions half;
  half.downscale = 4;
  const Scene small = load_scene(dir.str(), half);
  const Intrinsics& k = small.train[0].intrinsics;
  CHECK(k.width == 3);
  CHECK(k.height == 2);
  CHECK(k.fx == Approx(0.5 * 12 / std::tan(0.5 * kAngle) / 4).epsilon(1e-6));  // float rounding 6e-8; / 4 exact
  CHECK(k.cx == 1.5f);                                                         // exact: 6 / 4 and 4 / 4
  CHECK(k.cy == 1.0f);
  check_pixels(small.train[0], reference_rgb(images[0], {1, 1, 1}, 4));
  check_pixels(small.test[0], reference_rgb(images[2], {1, 1, 1}, 4));

  LoadOptions only_train;
  only_train.splits = {"train"};
  only_train.max_views_per_split = 1;
  const Scene limited = load_scene(dir.str(), only_train);
  CHECK(limited.train.size() == 1);
  CHECK(limited.test.empty());

  // Exact: constants, and "0.5" parses to the float 0.5.
  CHECK(parse_background("white") == std::array<float, 3>{1, 1, 1});
  CHECK(parse_background("black") == std::array<float, 3>{0, 0, 0});
  CHECK(parse_background("0.5") == std::array<float, 3>{0.5f, 0.5f, 0.5f});
  CHECK_THROWS_WITH(parse_background("blue"), Catch::Contains("background 'blue'"));
  CHECK_THROWS_WITH(parse_background("0.1,2,0"), Catch::Contains("[0, 1]"));
  CHECK_THROWS_WITH(parse_background("0.1,0.2"), Catch::Contains("r,g,b"));
}

TEST_CASE("Blender file_path with an extension and inspect_scene", "[data][loaders][blender]") {
  TempDir dir;
  testing::make_blender_scene(dir.str(), 2, 0, 8, 4, kAngle);
  CHECK(blender_image_path("/a/b", "./train/r_0") == "/a/b/train/r_0.png");
  CHECK(blender_image_path("/a/b", "train/r_0.PNG") == "/a/b/train/r_0.PNG");
  CHECK(blender_view_name("./train/r_0.png") == "train/r_0");
  // Rewrite the JSON with explicit extensions: same scene.
  const std::string text = testing::transforms_json(
      kAngle, "train", {testing::test_pose(0, 0, 0.5f, 4), testing::test_pose(0.3, 0.1f, 0.5f, 4)});
  std::string with_ext = text;
  with_ext.replace(with_ext.find("/r_0\""), 5, "/r_0.png\"");  // one frame with, one without an extension
  testing::write_text(dir.str("transforms_train.json"), with_ext);
  CHECK(load_scene(dir.str()).train.size() == 2);

  LoadOptions options;
  options.downscale = 2;
  const SceneSummary summary = inspect_scene(dir.str(), options);
  CHECK(summary.format == SceneFormat::Blender);
  REQUIRE(summary.splits.size() == 3);
  CHECK(summary.splits[0].present);
  CHECK(summary.splits[0].views == 2);
  CHECK_FALSE(summary.splits[1].present);
  CHECK_FALSE(summary.splits[2].present);
  CHECK(summary.splits[0].intrinsics.width == 4);
  CHECK(summary.splits[0].intrinsics.height == 2);
  CHECK(summary.image_channels == 4);
  const std::string text_summary = format_scene_summary(summary);
  CHECK_THAT(text_summary, Catch::Contains("train 2 val absent test absent"));
  CHECK_THAT(text_summary, Catch::Contains("4x2"));
}

TEST_CASE("Blender bad input gives specific errors", "[data][loaders][blender]") {
  TempDir dir;
  testing::make_blender_scene(dir.str(), 2, 1, 8, 4, kAngle);
  const std::string json = dir.str("transforms_train.json");
  const std::string good =
      testing::transforms_json(kAngle, "train", {testing::test_pose(0, 0, 0, 4), testing::test_pose(0.3, 0, 0, 4)});
  auto with_json = [&](const std::string& text) {
    testing::write_text(json, text);
    return load_error(dir.str());
  };
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [ {\"file_path\": "), Catch::Contains("invalid JSON"));
  CHECK_THAT(with_json(good.substr(0, good.size() / 2)), Catch::Contains("invalid JSON"));
  CHECK_THAT(with_json(""), Catch::Contains("invalid JSON"));
  CHECK_THAT(with_json("[1, 2]"), Catch::Contains("root is not an object"));
  CHECK_THAT(with_json(std::string(100, '[') + std::string(100, ']')), Catch::Contains("nested deeper than 64"));
  CHECK_THAT(with_json("{\"frames\": []}"), Catch::Contains("missing \"camera_angle_x\""));
  CHECK_THAT(with_json("{\"camera_angle_x\": \"wide\", \"frames\": []}"), Catch::Contains("is not a number"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0, \"frames\": []}"), Catch::Contains("must be in (0, pi)"));
  CHECK_THAT(with_json("{\"camera_angle_x\": -0.5, \"frames\": []}"), Catch::Contains("must be in (0, pi)"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5}"), Catch::Contains("missing \"frames\""));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": []}"), Catch::Contains("empty split"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"transform_matrix\": []}]}"),
             Catch::Contains("frame 0 has no \"file_path\""));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"file_path\": \"./train/r_0\"}]}"),
             Catch::Contains("no \"transform_matrix\""));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"file_path\": \"./train/r_0\", \"transform_matrix\": "
                       "[[1,0,0,0],[0,1,0,0],[0,0,1,4]]}]}"),
             Catch::Contains("is not 4x4"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"file_path\": \"./train/r_0\", \"transform_matrix\": "
                       "[[1,0,0,0],[0,1,0,0],[0,0,1,\"x\"],[0,0,0,1]]}]}"),
             Catch::Contains("transform_matrix[2][3] is not a number"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"file_path\": \"./train/r_0\", \"transform_matrix\": "
                       "[[1,0,0,0],[0,1,0,0],[0,0,1,1e39],[0,0,0,1]]}]}"),
             Catch::Contains("not a finite float"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"file_path\": \"./train/r_0\", \"transform_matrix\": "
                       "[[1,0,0,0],[0,1,0,0],[0,0,0,4],[0,0,0,1]]}]}"),
             Catch::Contains("singular"));
  CHECK_THAT(with_json("{\"camera_angle_x\": 0.5, \"frames\": [{\"file_path\": \"./train/r_0\", \"transform_matrix\": "
                       "[[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,1,1]]}]}"),
             Catch::Contains("last row"));
  // Image problems: missing, corrupt, truncated, a different size.
  testing::write_text(json, good);
  REQUIRE(load_error(dir.str()) == "(no error)");
  fs::remove(dir.str("train/r_1.png"));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("train/r_1.png' does not exist"));
  testing::write_text(dir.str("train/r_1.png"), "not a png");
  CHECK_THAT(load_error(dir.str()), Catch::Contains("cannot read image") && Catch::Contains("r_1.png"));
  const std::vector<std::uint8_t> png = testing::read_bytes(dir.str("train/r_0.png"));
  testing::write_bytes(dir.str("train/r_1.png"), std::vector<std::uint8_t>(png.begin(), png.begin() + png.size() / 2));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("r_1.png"));
  write_image(dir.str("train/r_1.png"), testing::random_8bit_image(4, 4, 4, 9));
  CHECK_THAT(load_error(dir.str()),
             Catch::Contains("different image sizes: 'train/r_1' is 4x4 but 'train/r_0' is 8x4"));
  CHECK_THROWS_WITH(inspect_scene(dir.str()), Catch::Contains("different image sizes"));
  write_image(dir.str("train/r_1.png"), testing::random_8bit_image(8, 4, 4, 9));
  // Downscale problems and option checks, before any pixel is decoded.
  LoadOptions options;
  options.downscale = 3;
  CHECK_THAT(load_error(dir.str(), options), Catch::Contains("downscale 3 does not divide the image size 8x4"));
  options.downscale = 8;
  CHECK_THAT(load_error(dir.str(), options), Catch::Contains("larger than the image size 8x4"));
  options.downscale = 1000;
  CHECK_THAT(load_error(dir.str(), options), Catch::Contains("downscale must be in [1, 256], got 1000"));
  options.downscale = 0;
  CHECK_THAT(load_error(dir.str(), options), Catch::Contains("got 0"));
  LoadOptions bad_split;
  bad_split.splits = {"train", "holdout"};
  CHECK_THAT(load_error(dir.str(), bad_split), Catch::Contains("unknown split 'holdout'"));
  LoadOptions bad_bg;
  bad_bg.background = std::array<float, 3>{0, 1.5f, 0};
  CHECK_THAT(load_error(dir.str(), bad_bg), Catch::Contains("background"));
  // An empty (present) test split.
  testing::write_text(dir.str("transforms_test.json"), "{\"camera_angle_x\": 0.5, \"frames\": []}");
  CHECK_THAT(load_error(dir.str()), Catch::Contains("transforms_test.json") && Catch::Contains("empty split"));
}

TEST_CASE("load_scene rejects paths that are no scene", "[data][loaders]") {
  TempDir dir;
  CHECK_THAT(load_error(dir.str("nothing")), Catch::Contains("does not exist"));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("is not a scene folder") && Catch::Contains("poses_bounds.npy"));
  testing::write_text(dir.str("notes.txt"), "hello");
  CHECK_THAT(load_error(dir.str("notes.txt")), Catch::Contains("is not a scene"));
  CHECK_THAT(load_error(""), Catch::Contains("no scene path"));
  testing::write_text(dir.str("fake.npz"), "PK but not really");
  CHECK_THAT(load_error(dir.str("fake.npz")), Catch::Contains("cannot open npz"));
}
