// The real scenes: the bundled data/ (lego_100, tiny npz) and, when present, ../shared/data (lego,
// tiny npz, fern); `nerfcl info` and `nerfcl export-scene` end to end.
#include <catch2/catch.hpp>
#include <limits>
#include <nlohmann/json.hpp>

#include "data_test_util.h"
#include "nerfcl/data/blender_loader.h"
#include "nerfcl/data/image_ops.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/data/scene_export.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

namespace {
std::string bundled(const std::string& relative) { return testing::source_dir() + "/data/" + relative; }

std::string info(const std::string& args) {
  const testing::CommandResult result = testing::run_command(std::string(NERFCL_BINARY) + " info " + args);
  INFO(result.output);
  REQUIRE(result.exit_code == 0);
  return result.output;
}
}  // namespace

TEST_CASE("the bundled lego_100 scene loads: 100 train, 25 test, 100x100", "[data][scenes]") {
  const Scene scene = load_scene(bundled("lego_100"));
  CHECK(scene.format == SceneFormat::Blender);
  REQUIRE(scene.train.size() == 100);
  REQUIRE(scene.test.size() == 25);
  CHECK(scene.val.empty());
  CHECK(scene.test[3].name == "test/r_24");
  for (const auto* split : {&scene.train, &scene.test})
    for (const View& view : *split) {
      CHECK(view.intrinsics.width == 100);
      CHECK(view.intrinsics.height == 100);
      // Focal margins in this file are the literal's 3 decimals (here exact 138.888879: 1.2e-4 off), not rounding.
      CHECK(view.intrinsics.fx == Approx(138.889).margin(1e-3));
    }
  // A white background shows at the corners of every lego view. Exact: the corner is transparent (8-bit alpha
  // 0), so the host composite rgb * 0 + 1 * 1 rounds nothing; the background is a copy of the default.
  CHECK(scene.train[0].rgb[0] == 1.0f);
  CHECK(scene.background == std::array<float, 3>{1, 1, 1});
  // The bundled Tiny NeRF copy.
  const Scene tiny = load_scene(bundled("tiny_nerf/tiny_nerf_lego_derived.npz"));
  CHECK(tiny.train.size() == 100);
  CHECK(tiny.test.size() == 6);
  CHECK(tiny.train[0].intrinsics.fx == Approx(138.889).margin(1e-3));
}

TEST_CASE("lego_100 equals the shared 800x800 lego box-filtered by 8, on any background", "[data][scenes]") {
  if (!testing::have_shared("nerf_synthetic/lego")) return;
  for (const std::array<float, 3>& bg : {std::array<float, 3>{1, 1, 1}, std::array<float, 3>{0, 0, 0}}) {
    LoadOptions options;
    options.splits = {"train"};
    options.max_views_per_split = 2;
    options.background = bg;
    const Scene small = load_scene(bundled("lego_100"), options);
    options.downscale = 8;
    const Scene full = load_scene(testing::shared_data_dir() + "/nerf_synthetic/lego", options);
    REQUIRE(full.train.size() == 2);
    for (std::size_t v = 0; v < 2; ++v) {
      // Exact: export copies the JSON verbatim (round-trip digits), so both parse to the same floats.
      CHECK(full.train[v].camera_to_world == small.train[v].camera_to_world);
      // float(400 / t) / 8 and float(50 / t) are in fact equal (power-of-two scalings round alike); 1e-6 would
      // still cover an independent rounding of each (1 float ulp, 1.1e-7).
      CHECK(full.train[v].intrinsics.fx == Approx(small.train[v].intrinsics.fx).epsilon(1e-6));
      double worst = 0;
      for (std::size_t i = 0; i < full.train[v].rgb.size(); ++i) {
        const double error = std::fabs(static_cast<double>(full.train[v].rgb[i]) - small.train[v].rgb[i]);
        worst = std::max(worst, std::isnan(error) ? std::numeric_limits<double>::infinity() : error);  // NaN fails
      }
      // 8-bit colour and alpha each round by <= 0.5/255 in the export: dC = dc (a + da) + (c - bg) da <= 1/255
      // after compositing; 1e-6 is the float slack (k/255 in float, 4 composite roundings: <= 3e-7).
      CHECK(worst <= 1.0 / 255.0 + 1e-6);
    }
  }
}

TEST_CASE("inspect_scene reports the shared scenes without decoding them", "[data][scenes]") {
  if (testing::have_shared("nerf_synthetic/lego")) {
    const SceneSummary lego = inspect_scene(testing::shared_data_dir() + "/nerf_synthetic/lego");
    CHECK(lego.splits[0].views == 100);
    CHECK_FALSE(lego.splits[1].present);
    CHECK(lego.splits[2].views == 200);
    CHECK(lego.splits[0].intrinsics.width == 800);
    CHECK(lego.splits[0].intrinsics.fx == Approx(1111.111).margin(1e-3));  // exact 1111.11103
    CHECK(lego.image_channels == 4);
  }
  if (testing::have_shared("tiny_nerf/tiny_nerf_lego_derived.npz")) {
    const SceneSummary tiny = inspect_scene(testing::shared_data_dir() + "/tiny_nerf/tiny_nerf_lego_derived.npz");
    CHECK(tiny.format == SceneFormat::TinyNpz);
    CHECK(tiny.splits[0].views == 100);
    CHECK(tiny.splits[2].views == 6);
    CHECK(tiny.splits[0].intrinsics.width == 100);
    CHECK(tiny.splits[0].intrinsics.fx == Approx(138.889).margin(1e-3));
  }
  if (testing::have_shared("nerf_llff_data/fern")) {
    const SceneSummary fern = inspect_scene(testing::shared_data_dir() + "/nerf_llff_data/fern");
    CHECK(fern.format == SceneFormat::Llff);
    CHECK(fern.splits[0].views == 17);
    CHECK(fern.splits[2].views == 3);
    CHECK(fern.splits[0].intrinsics.width == 504);
    CHECK(fern.splits[0].intrinsics.height == 378);
    CHECK(fern.splits[0].intrinsics.fx == Approx(407.566).margin(1e-3));  // exact 407.56579
    // Literals rounded from the data (0.9 x min near 16.9853 = 15.2868, max far 80.0021); 0.05 is 10x that.
    CHECK(fern.near_plane == Approx(0.9 * 16.99).margin(0.05));
    CHECK(fern.far_plane == Approx(80.0).margin(0.05));
  }
}

TEST_CASE("the shared fern scene loads, with downscale", "[data][scenes]") {
  if (!testing::have_shared("nerf_llff_data/fern")) return;
  LoadOptions options;
  options.downscale = 2;
  const Scene fern = load_scene(testing::shared_data_dir() + "/nerf_llff_data/fern", options);
  REQUIRE(fern.train.size() == 17);
  REQUIRE(fern.test.size() == 3);
  CHECK(fern.test[1].name == "images_8/image008");
  CHECK(fern.train[0].intrinsics.width == 252);
  CHECK(fern.train[0].intrinsics.height == 189);
  CHECK(fern.train[0].intrinsics.fx == Approx(407.566 / 2).margin(1e-3));  // exact 203.78290
  // Forward-facing: all viewing axes (third rotation column) agree, and the reordered rotation stays
  // right-handed (det +1). The data's smallest axis cosine to view 0 is 0.965 (15 degrees, a geometric
  // fact; 0.9 is 26 degrees). det: the float64 rotations are orthonormal to 3e-16; float storage and the float
  // products add <= ~1e-6, so 1e-4 catches a reflection or a swapped column, not rounding.
  const std::array<float, 16>& first = fern.test[0].camera_to_world;
  for (const View& view : fern.train) {
    const std::array<float, 16>& m = view.camera_to_world;
    CHECK(m[2] * first[2] + m[6] * first[6] + m[10] * first[10] > 0.9f);
    const double det =
        m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) + m[2] * (m[4] * m[9] - m[5] * m[8]);
    CHECK(det == Approx(1.0).margin(1e-4));
  }
}

TEST_CASE("nerfcl info prints counts, sizes and focal; errors exit non-zero", "[data][scenes][cli]") {
  const std::string lego100 = info("--data " + bundled("lego_100"));
  CHECK_THAT(lego100, Catch::Contains("format      blender"));
  CHECK_THAT(lego100, Catch::Contains("train 100 val absent test 25"));
  CHECK_THAT(lego100, Catch::Contains("100x100, fx 138.889"));
  CHECK_THAT(lego100, Catch::Contains("background  white"));
  CHECK_THAT(info("--data " + bundled("lego_100") + " --downscale 2 --background black"),
             Catch::Contains("50x50, fx 69.444") && Catch::Contains("background  black"));
  if (testing::have_shared("nerf_synthetic/lego"))
    CHECK_THAT(info("--data " + testing::shared_data_dir() + "/nerf_synthetic/lego"),
               Catch::Contains("train 100 val absent test 200") && Catch::Contains("800x800, fx 1111.111"));
  // The other shared scenes through the same summary text that info prints (each process start costs
  // about a second on a loaded 2-core machine).
  if (testing::have_shared("tiny_nerf/tiny_nerf_lego_derived.npz"))
    CHECK_THAT(
        format_scene_summary(inspect_scene(testing::shared_data_dir() + "/tiny_nerf/tiny_nerf_lego_derived.npz")),
        Catch::Contains("train 100 val absent test 6") && Catch::Contains("100x100, fx 138.889"));
  if (testing::have_shared("nerf_llff_data/fern"))
    CHECK_THAT(format_scene_summary(inspect_scene(testing::shared_data_dir() + "/nerf_llff_data/fern")),
               Catch::Contains("train 17 val absent test 3") && Catch::Contains("504x378, fx 407.566"));
  const auto missing = testing::run_command(std::string(NERFCL_BINARY) + " info --data /nonexistent/scene");
  CHECK(missing.exit_code != 0);
  CHECK_THAT(missing.output, Catch::Contains("scene path '/nonexistent/scene' does not exist"));
  const auto absurd =
      testing::run_command(std::string(NERFCL_BINARY) + " info --data " + bundled("lego_100") + " --downscale 7");
  CHECK(absurd.exit_code != 0);
  CHECK_THAT(absurd.output, Catch::Contains("downscale 7 does not divide the image size 100x100"));
  const auto no_data = testing::run_command(std::string(NERFCL_BINARY) + " info");
  CHECK(no_data.exit_code != 0);
  CHECK_THAT(no_data.output, Catch::Contains("--data PATH is required"));
}

TEST_CASE("export-scene writes a premultiplied box-filtered Blender copy that loads back", "[data][scenes][export]") {
  TempDir dir;
  const std::string source = dir.str("src"), out = dir.str("out");
  const std::vector<Image> images = testing::make_blender_scene(source, 2, 5, 8, 4);
  const auto result = testing::run_command(std::string(NERFCL_BINARY) + " export-scene --data " + source + " --out " +
                                           out + " --downscale 2 --splits train,test --test-every 2");
  INFO(result.output);
  REQUIRE(result.exit_code == 0);
  CHECK_THAT(result.output, Catch::Contains("wrote 5 views (train, test)"));
  // The JSON keeps camera_angle_x and each frame's other keys; test keeps frames 0, 2, 4.
  const nlohmann::json test = nlohmann::json::parse(testing::read_bytes(out + "/transforms_test.json"));
  REQUIRE(test["frames"].size() == 3);
  CHECK(test["frames"][1]["file_path"] == "./test/r_2");
  CHECK(test["frames"][1]["rotation"] == 0.1);  // exact: the double is copied through round-trip JSON text
  CHECK_FALSE(fs::exists(out + "/transforms_val.json"));
  // Reloaded on any background, the export equals the downscaled composite of the source (<= 1/255).
  for (const std::array<float, 3>& bg : {std::array<float, 3>{1, 1, 1}, std::array<float, 3>{0.3f, 0.6f, 0.0f}}) {
    LoadOptions exported_options;
    exported_options.background = bg;
    const Scene exported = load_scene(out, exported_options);
    REQUIRE(exported.test.size() == 3);
    REQUIRE(exported.train.size() == 2);
    LoadOptions source_options = exported_options;
    source_options.downscale = 2;
    const Scene reference = load_scene(source, source_options);
    for (std::size_t i : {0u, 1u}) {
      const View& a = exported.train[i];
      const View& b = reference.train[i];
      // float(2 / t) against float(4 / t) / 2: equal by power-of-two scaling; Catch's eps 1.2e-5 is slack.
      CHECK(a.intrinsics.fx == Approx(b.intrinsics.fx));
      CHECK(a.camera_to_world == b.camera_to_world);  // exact: the JSON is copied with round-trip digits
      // <= 1/255 from the 8-bit colour and alpha as above, 1e-6 float slack; NaN fails the <=.
      for (std::size_t p = 0; p < a.rgb.size(); ++p) REQUIRE(std::fabs(a.rgb[p] - b.rgb[p]) <= 1.0f / 255.0f + 1e-6f);
    }
    CHECK(exported.test[2].name == "test/r_4");
    CHECK(exported.test[2].camera_to_world == reference.test[4].camera_to_world);  // exact, as above
  }
  // The stored RGBA is straight: alpha is the block mean, colour the alpha-weighted mean; each value is
  // rounded to the nearest 8-bit level (<= 0.5/255), 1e-6 float slack.
  const Image stored = read_image(out + "/train/r_0.png");
  const Image expected = downscale_box(images[0], 2);
  for (std::size_t p = 0; p < stored.data.size(); ++p)
    CHECK(stored.data[p] == Approx(expected.data[p]).margin(0.5 / 255 + 1e-6));
  CHECK_THROWS_WITH(export_blender_scene(dir.str(), ExportOptions{out, 1, {"train"}, 1, 0}),
                    Catch::Contains("not a Blender scene folder"));
  CHECK_THROWS_WITH(export_blender_scene(source, ExportOptions{source, 1, {"train"}, 1, 0}),
                    Catch::Contains("output folder is the source"));
  CHECK_THROWS_WITH(export_blender_scene(source, ExportOptions{out, 3, {"train"}, 1, 0}),
                    Catch::Contains("does not divide"));
}
