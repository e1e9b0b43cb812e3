// The parts of `nerfcl process` that need no COLMAP run: sharpness and the frame choice, COLMAP's log and
// the model choice, child processes and PATH lookup, photo checks and downscales, the staging folder, and
// the transforms.json of a COLMAP model read back by both of nerfcl's capture loaders.
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "nerfcl/capture/capture_transforms.h"
#include "nerfcl/capture/child_process.h"
#include "nerfcl/capture/colmap_log.h"
#include "nerfcl/capture/colmap_stages.h"
#include "nerfcl/capture/image_inputs.h"
#include "nerfcl/capture/scene_folder.h"
#include "nerfcl/capture/sharpness.h"
#include "nerfcl/data/colmap_loader.h"
#include "nerfcl/data/transforms_loader.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {

fs::path fresh_folder(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_capture_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary);
  file << text;
}

std::string read_text(const fs::path& path) {
  std::ifstream file(path);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

// The variance of the Laplacian by its definition, in double, as the reference.
double reference_laplacian_variance(const std::vector<float>& g, int w, int h) {
  std::vector<double> values;
  for (int y = 1; y < h - 1; ++y)
    for (int x = 1; x < w - 1; ++x)
      values.push_back(double(g[y * w + x - 1]) + g[y * w + x + 1] + g[(y - 1) * w + x] + g[(y + 1) * w + x] -
                       4.0 * g[y * w + x]);
  double mean = 0;
  for (double v : values) mean += v / values.size();
  double var = 0;
  for (double v : values) var += (v - mean) * (v - mean) / values.size();
  return var;
}

}  // namespace

TEST_CASE("laplacian_variance: exact on known patterns, falls with blur, matches its definition", "[capture]") {
  // A plane and a paraboloid have a constant Laplacian (0 and 2a + 2b): variance 0.
  std::vector<float> plane(12 * 9), bowl(12 * 9);
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 12; ++x) {
      plane[y * 12 + x] = 0.01f * x + 0.02f * y;
      bowl[y * 12 + x] = 0.001f * x * x + 0.002f * y * y;
    }
  CHECK(laplacian_variance(plane, 12, 9) == Approx(0).margin(1e-12));
  CHECK(laplacian_variance(bowl, 12, 9) == Approx(0).margin(1e-10));
  // A one-pixel checkerboard of 0 and 1: L = +4 on the 0s and -4 on the 1s, equally many in an 8 x 8
  // interior, so the variance is 16.
  std::vector<float> checker(10 * 10);
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) checker[y * 10 + x] = static_cast<float>((x + y) % 2);
  CHECK(laplacian_variance(checker, 10, 10) == Approx(16).epsilon(1e-12));
  // Seeded noise against the double definition, and its 3 x 3 box blur scores far lower.
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> uniform(0, 1);
  const int w = 64, h = 48;
  std::vector<float> noise(w * h), blurred(w * h);
  for (float& v : noise) v = uniform(rng);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float sum = 0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) sum += noise[std::clamp(y + dy, 0, h - 1) * w + std::clamp(x + dx, 0, w - 1)];
      blurred[y * w + x] = sum / 9;
    }
  CHECK(laplacian_variance(noise, w, h) == Approx(reference_laplacian_variance(noise, w, h)).epsilon(1e-9));
  CHECK(laplacian_variance(blurred, w, h) < 0.1 * laplacian_variance(noise, w, h));
  CHECK_THROWS_AS(laplacian_variance(std::vector<float>(4), 2, 2), Error);
  CHECK_THROWS_AS(laplacian_variance(std::vector<float>(10), 4, 4), Error);
}

TEST_CASE("grey_of uses Rec. 601 luma; sharpest_per_window takes each window's best", "[capture]") {
  Image rgb;
  rgb.width = 2;
  rgb.height = 1;
  rgb.channels = 4;
  rgb.data = {1, 0, 0, 0.5f, 0.2f, 0.4f, 0.6f, 1};
  const std::vector<float> g = grey_of(rgb);
  CHECK(g[0] == Approx(0.299f));
  CHECK(g[1] == Approx(0.299f * 0.2f + 0.587f * 0.4f + 0.114f * 0.6f));
  // 10 scores in 3 windows: [0, 3), [3, 6), [6, 10).
  const std::vector<double> scores{1, 5, 2, 7, 7, 3, 0, 1, 9, 4};
  CHECK(sharpest_per_window(scores, 3) == std::vector<std::size_t>{1, 3, 8});
  CHECK(sharpest_per_window(scores, 10) == std::vector<std::size_t>{0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
  CHECK(sharpest_per_window(scores, 50).size() == 10);
  CHECK(sharpest_per_window(scores, 1) == std::vector<std::size_t>{8});
  CHECK_THROWS_AS(sharpest_per_window(scores, 0), Error);
}

TEST_CASE("parse_extraction_log reads COLMAP 3.8's feature extractor blocks", "[capture]") {
  // Verbatim shape of `colmap feature_extractor` output (the ERROR block as COLMAP prints an unreadable file).
  const std::string log =
      "WARNING: Your current options use the maximum number of threads on the machine\n\n"
      "==============================================================================\n"
      "Feature extraction\n"
      "==============================================================================\n\n"
      "Processed file [1/3]\n  Name:            0001.jpg\n  Dimensions:      1080 x 1920\n"
      "  Camera:          #1 - OPENCV\n  Focal Length:    2304.00px\n  Features:        9154\n"
      "Processed file [2/3]\n  Name:            broken.jpg\n  ERROR: Failed to read image file format.\n"
      "Processed file [3/3]\n  Name:            0003.jpg\n  Dimensions:      1080 x 1920\n"
      "  Camera:          #1 - OPENCV\n  Features:        812\r\n"
      "Elapsed time: 3.531 [minutes]\n";
  const std::vector<ExtractedImage> images = parse_extraction_log(log);
  REQUIRE(images.size() == 3);
  CHECK(images[0].name == "0001.jpg");
  CHECK(images[0].features == 9154);
  CHECK(images[0].error.empty());
  CHECK(images[1].name == "broken.jpg");
  CHECK(images[1].features == -1);
  CHECK(images[1].error == "Failed to read image file format.");
  CHECK(images[2].features == 812);
  CHECK(parse_elapsed_minutes(log) == Approx(3.531));
  CHECK(parse_elapsed_minutes("no timing here") == -1);
  CHECK(parse_extraction_log("Feature extraction\n").empty());
}

TEST_CASE("choose_model keeps the largest model, names what did not register, fails below the fraction", "[capture]") {
  std::vector<std::string> inputs;
  for (int i = 0; i < 32; ++i) inputs.push_back("img_" + std::to_string(100 + i) + ".jpg");
  // Inputs 0-9 in a small model, 10-29 in a large one, 30 and 31 in none.
  MapperModel small, large;
  for (int i = 0; i < 10; ++i) small.image_names.push_back(inputs[i]);
  for (int i = 10; i < 30; ++i) large.image_names.push_back(inputs[i]);
  const ModelChoice choice = choose_model({small, large}, inputs, 0.5);
  CHECK(choice.kept == 1);
  REQUIRE(choice.unregistered.size() == 12);
  CHECK(choice.unregistered.front() == "img_100.jpg");
  CHECK(choice.unregistered.back() == "img_131.jpg");
  CHECK(choice.note == "COLMAP made 2 disconnected models (10, 20 images); kept the largest (20 images)");
  // 20 of 32 is below 0.8: the error counts them, names the twelve and says how the images split.
  try {
    choose_model({small, large}, inputs, 0.8);
    FAIL("choose_model accepted 20 of 32 images at --min-registered 0.8");
  } catch (const Error& error) {
    const std::string text = error.what();
    CHECK_THAT(text, Catch::Contains("registered 20 of the 32 images"));
    CHECK_THAT(text, Catch::Contains("--min-registered 0.8"));
    CHECK_THAT(text, Catch::Contains("2 disconnected models (10, 20 images)"));
    CHECK_THAT(text, Catch::Contains("not registered: img_100.jpg, img_101.jpg"));
    CHECK_THAT(text, Catch::Contains("img_131.jpg"));
  }
  // One model with every image: no note, nothing unregistered.
  MapperModel all;
  all.image_names = inputs;
  const ModelChoice whole = choose_model({all}, inputs, 1.0);
  CHECK(whole.note.empty());
  CHECK(whole.unregistered.empty());
  CHECK_THROWS_WITH(choose_model({}, inputs, 0.5), Catch::Contains("registered none of the 32 images"));
  CHECK(list_names({"a", "b", "c"}, 2) == "a, b, ... (1 more)");
}

TEST_CASE("find_on_path and run_child: lookup, exit status, signals, environment, the log", "[capture]") {
  const fs::path dir = fresh_folder("child");
  const fs::path tool = dir / "bin" / "tool", plain = dir / "bin" / "plain";
  fs::create_directories(tool.parent_path());
  write_text(tool, "#!/bin/sh\necho \"tool says $GREETING\"\nexit 3\n");
  write_text(plain, "not executable\n");
  ::chmod(tool.c_str(), 0755);
  const std::string bin = (dir / "bin").string();
  CHECK(find_on_path("tool", "/nonexistent:" + bin) == bin + "/tool");
  CHECK(find_on_path("plain", bin).empty());  // not executable
  CHECK(find_on_path("tool", "/nonexistent").empty());
  CHECK(find_on_path("tool", "").empty());
  const std::string log = (dir / "tool.log").string();
  const ChildOutcome outcome = run_child(bin + "/tool", {}, log, {"GREETING=hello"});
  CHECK(outcome.exit_code == 3);
  CHECK_FALSE(outcome.succeeded());
  CHECK(describe_outcome(outcome) == "exited with status 3");
  CHECK_THAT(read_text(log), Catch::Contains("tool says hello"));
  CHECK_THAT(file_tail(log, 5), Catch::Contains("  tool says hello"));
  const ChildOutcome killed = run_child("/bin/sh", {"-c", "echo before; kill -9 $$"}, log);
  CHECK(killed.signal == 9);
  CHECK_THAT(describe_outcome(killed), Catch::Contains("signal 9"));
  CHECK(run_child("/bin/sh", {"-c", "exit 0"}, log).succeeded());
  CHECK_THROWS_WITH(run_child((dir / "missing").string(), {}, log), Catch::Contains("cannot start"));
  fs::remove_all(dir);
}

TEST_CASE("photo checks: at least 3, images only, decodable, one size; downscales crop then box-filter", "[capture]") {
  const fs::path dir = fresh_folder("photos");
  Image image;
  image.width = 10;
  image.height = 7;
  image.channels = 3;
  for (int i = 0; i < 10 * 7 * 3; ++i) image.data.push_back(static_cast<float>((i * 37) % 255) / 255.0f);
  write_capture_image((dir / "a.png").string(), image);
  write_capture_image((dir / "b.PNG").string(), image);
  write_text(dir / ".DS_Store", "hidden files are skipped");
  CHECK_THROWS_WITH(list_capture_images(dir.string()), Catch::Contains("holds 2 photos; a capture needs at least 3"));
  write_capture_image((dir / "c.jpg").string(), image);
  CHECK(list_capture_images(dir.string()) == std::vector<std::string>{"a.png", "b.PNG", "c.jpg"});
  const ImageHeader size = check_capture_images(dir.string(), list_capture_images(dir.string()));
  CHECK(size.width == 10);
  CHECK(size.height == 7);
  write_text(dir / "notes.txt", "a note");
  CHECK_THROWS_WITH(list_capture_images(dir.string()), Catch::Contains("notes.txt' is not an image"));
  fs::remove(dir / "notes.txt");
  write_text(dir / "d.jpg", "text, not a JPEG");
  CHECK_THROWS_WITH(check_capture_images(dir.string(), list_capture_images(dir.string())),
                    Catch::Contains("d.jpg' is not an image nerfcl can read"));
  fs::remove(dir / "d.jpg");
  Image other = image;
  other.width = 7;
  other.height = 10;
  write_capture_image((dir / "e.png").string(), other);
  CHECK_THROWS_WITH(check_capture_images(dir.string(), list_capture_images(dir.string())),
                    Catch::Contains("differ in size"));
  CHECK_THROWS_WITH(list_capture_images((dir / "none").string()), Catch::Contains("does not exist"));

  // 10 x 7 by 2: the last column and row are cropped, then each output pixel is the mean of a 2 x 2 block.
  const Image half = crop_and_downscale(image, 2, "test image");
  REQUIRE(half.width == 5);
  REQUIRE(half.height == 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 5; ++x)
      for (int c = 0; c < 3; ++c) {
        double sum = 0;
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) sum += image.data[((2 * y + dy) * 10 + 2 * x + dx) * 3 + c];
        CHECK(half.data[(y * 5 + x) * 3 + c] == Approx(sum / 4).margin(1e-6));
      }
  CHECK_THROWS_AS(crop_and_downscale(image, 8, "test image"), Error);  // 7 rows < 8
  CHECK(factor_for_max_size(4032, 3024, 0) == 1);
  CHECK(factor_for_max_size(4032, 3024, 4032) == 1);
  CHECK(factor_for_max_size(4032, 3024, 1600) == 3);  // 1344 x 1008
  CHECK(factor_for_max_size(1080, 1920, 960) == 2);
  fs::remove_all(dir);
}

TEST_CASE("StagingFolder writes beside the target and renames only on commit", "[capture]") {
  const fs::path dir = fresh_folder("staging");
  const std::string target = (dir / "scene").string();
  std::string temporary;
  {
    StagingFolder staging(target, false, "--overwrite");
    temporary = staging.path();
    CHECK(fs::path(temporary).parent_path() == dir);
    write_text(fs::path(temporary) / "half.txt", "half-written");
  }  // not committed: gone, and no target
  CHECK_FALSE(fs::exists(temporary));
  CHECK_FALSE(fs::exists(target));
  {
    StagingFolder staging(target + "/", false, "--overwrite");
    write_text(fs::path(staging.path()) / "first.txt", "first");
    staging.commit();
  }
  CHECK(read_text(fs::path(target) / "first.txt") == "first");
  CHECK_THROWS_WITH(StagingFolder(target, false, "--overwrite"),
                    Catch::Contains("is not empty; pass --overwrite to replace it"));
  {
    StagingFolder staging(target, true, "--overwrite");
    write_text(fs::path(staging.path()) / "second.txt", "second");
    CHECK(fs::exists(fs::path(target) / "first.txt"));  // the old scene stays until the new one is whole
    staging.commit();
  }
  CHECK(read_text(fs::path(target) / "second.txt") == "second");
  CHECK_FALSE(fs::exists(fs::path(target) / "first.txt"));
  std::size_t siblings = 0;
  for (const auto& entry : fs::directory_iterator(dir)) siblings += entry.path() != fs::path(target);
  CHECK(siblings == 0);
  write_text(dir / "file", "x");
  CHECK_THROWS_WITH(StagingFolder((dir / "file").string(), true, "--overwrite"), Catch::Contains("not a folder"));
  fs::remove_all(dir);
}

TEST_CASE("capture_transforms: both capture loaders read the scene with the same cameras", "[capture]") {
  // A COLMAP text model of 6 cameras on a ring looking inwards (OPENCV lens), 16 x 12 photos, and points.
  const fs::path dir = fresh_folder("transforms");
  fs::create_directories(dir / "sparse" / "0");
  fs::create_directories(dir / "images");
  Image photo;
  photo.width = 16;
  photo.height = 12;
  photo.channels = 3;
  photo.data.assign(16 * 12 * 3, 0.5f);
  std::ostringstream images;
  for (int i = 0; i < 6; ++i) {
    const std::string name = "view_" + std::to_string(i) + ".png";
    write_capture_image((dir / "images" / name).string(), photo);
    // World-to-camera rotation about y by angle a (camera looks along +z at the origin from distance 5):
    // q = (cos(a/2), 0, sin(a/2), 0), t = (0, 0, 5).
    const double a = 0.4 * i;
    images << i + 1 << " " << std::cos(a / 2) << " 0 " << std::sin(a / 2) << " 0 0 0.3 5 1 " << name << "\n\n";
  }
  write_text(dir / "sparse" / "0" / "images.txt", images.str());
  write_text(
      dir / "sparse" / "0" / "points3D.txt",
      "1 0.1 0.2 0.3 255 0 0 0.5 1 0 2 0\n2 -0.4 0.1 0.2 0 255 0 0.5 3 0 4 0\n3 0.5 -0.5 0 0 0 255 0.5 5 0 6 0\n");
  write_text(dir / "sparse" / "0" / "cameras.txt", "1 OPENCV 16 12 20 21 8.5 6.25 0.01 -0.02 0.001 0.002\n");

  const ColmapModel model = read_colmap_model((dir / "sparse" / "0").string());
  const CaptureTransforms transforms = capture_transforms(model, "images");
  CHECK(transforms.frames == 6);
  CHECK(transforms.camera_model == "OPENCV");
  write_text(dir / "transforms.json", transforms.text);
  const TransformsFile file = parse_transforms_json(transforms.text);
  CHECK(file.aabb_scale == transforms.aabb_scale);
  CHECK(*file.camera.fl_x == Approx(20));
  CHECK(*file.camera.k2 == Approx(-0.02));
  CHECK(file.frames.front().file_path == "images/view_0.png");

  LoadOptions load;
  load.threads = 1;
  const Scene via_json = load_transforms_scene(dir.string(), load);
  const Scene via_colmap = load_colmap_scene(dir.string(), load);
  std::map<std::string, View> colmap_views;
  for (const auto* split : {&via_colmap.train, &via_colmap.test})
    for (const View& view : *split) colmap_views["images/" + view.name] = view;
  std::size_t compared = 0;
  for (const auto* split : {&via_json.train, &via_json.test})
    for (const View& view : *split) {
      REQUIRE(colmap_views.count(view.name));
      const View& other = colmap_views.at(view.name);
      for (int k = 0; k < 16; ++k) CHECK(view.camera_to_world[k] == Approx(other.camera_to_world[k]).margin(1e-6));
      CHECK(view.intrinsics.fx == other.intrinsics.fx);
      CHECK(view.intrinsics.cy == other.intrinsics.cy);
      CHECK(view.intrinsics.k1 == other.intrinsics.k1);
      CHECK(view.intrinsics.p2 == other.intrinsics.p2);
      ++compared;
    }
  CHECK(compared == 6);
  // The box (half width aabb_scale / 0.66) holds every camera, and half of it would not: the smallest
  // power of two (the points lie well inside the ring of cameras).
  double reach = 0;
  for (const auto* split : {&via_json.train, &via_json.test})
    for (const View& view : *split)
      for (int a = 0; a < 3; ++a) reach = std::max(reach, double(std::fabs(view.camera_to_world[a * 4 + 3])));
  CHECK(reach <= transforms.aabb_scale / (2 * kNgpDefaultScale));
  CHECK(reach > transforms.aabb_scale / 2 / (2 * kNgpDefaultScale));

  write_text(dir / "sparse" / "0" / "cameras.txt", "1 OPENCV_FISHEYE 16 12 20 21 8.5 6.25 0.01 -0.02 0 0\n");
  CHECK_THROWS_AS(capture_transforms(read_colmap_model((dir / "sparse" / "0").string()), "images"), Error);
  fs::remove_all(dir);
}
