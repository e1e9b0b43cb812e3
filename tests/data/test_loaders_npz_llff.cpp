// The Tiny NeRF .npz and LLFF loaders on synthetic files written here (npz with libzip, PNGs with
// write_image): splits, dtypes, intrinsics scaling, LLFF axis reorder and bounds, and bad input.
#include <catch2/catch.hpp>
#include <limits>

#include "data_test_util.h"
#include "nerfcl/data/llff_loader.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/data/tiny_npz_loader.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

namespace {

struct TinyArrays {
  std::vector<float> images;
  std::vector<double> poses;
  std::vector<float> focal = {25.0f};
};

TinyArrays tiny_arrays(int n, int h, int w) {
  TinyArrays arrays;
  arrays.images = testing::random_8bit_image(w, h * n, 3, 55).data;  // n stacked images
  for (int i = 0; i < n; ++i) {
    const std::array<float, 16> pose = testing::test_pose(0.1 * i, 0.0f, 0.0f, 4.0f + 0.01f * i);
    arrays.poses.insert(arrays.poses.end(), pose.begin(), pose.end());
  }
  return arrays;
}

std::map<std::string, std::vector<std::uint8_t>> tiny_members(const TinyArrays& a, int n, int h, int w) {
  return {
      {"images",
       make_npy({static_cast<std::size_t>(n), static_cast<std::size_t>(h), static_cast<std::size_t>(w), 3}, a.images)},
      {"poses", make_npy({static_cast<std::size_t>(n), 4, 4}, a.poses)},
      {"focal", make_npy({}, a.focal)}};
}

std::string tiny_error(const std::string& path, const std::map<std::string, std::vector<std::uint8_t>>& members) {
  write_npz(path, members, true);
  try {
    load_scene(path);
  } catch (const Error& error) {
    return error.what();
  }
  return "(no error)";
}

// An LLFF folder: n RGB images of w x h in images_<factor>/, full-resolution hwf = (h, w, focal) * factor.
void make_llff(const std::string& folder, int n, int w, int h, int factor, double focal_full) {
  fs::create_directories(folder + "/" + llff_image_folder_name(factor));
  std::vector<double> rows;
  for (int i = 0; i < n; ++i) {
    // LLFF columns [down, right, back] for an OpenGL camera with axes x, y, z rotated about y.
    const double c = std::cos(0.1 * i), s = std::sin(0.1 * i);
    const double right[3] = {c, 0, -s}, up[3] = {0, 1, 0}, back[3] = {s, 0, c};
    for (int r = 0; r < 3; ++r) {
      const double hwf[3] = {static_cast<double>(h * factor), static_cast<double>(w * factor), focal_full};
      rows.insert(rows.end(), {-up[r], right[r], back[r], 0.5 * i + r, hwf[r]});
    }
    rows.push_back(10.0 + i);  // near
    rows.push_back(50.0 + i);  // far
    write_image(folder + "/" + llff_image_folder_name(factor) + "/image" + std::to_string(100 + i) + ".png",
                testing::random_8bit_image(w, h, 3, 600u + static_cast<std::uint32_t>(i)));
  }
  testing::write_bytes(folder + "/poses_bounds.npy", make_npy({static_cast<std::size_t>(n), 17}, rows));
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

TEST_CASE("Tiny NeRF npz: splits, intrinsics, pixels as stored", "[data][loaders][tiny]") {
  TempDir dir;
  for (bool deflate : {true, false}) {
    const TinyArrays a = tiny_arrays(3, 4, 6);
    const std::string path = dir.str(deflate ? "tiny_d.npz" : "tiny_s.npz");
    write_npz(path, tiny_members(a, 3, 4, 6), deflate);
    const Scene scene = load_scene(path);
    CHECK(scene.format == SceneFormat::TinyNpz);
    REQUIRE(scene.train.size() == 2);  // fewer than 101 images: all but the last
    REQUIRE(scene.test.size() == 1);
    CHECK(scene.val.empty());
    // Exact throughout: the loader's constants, and npz values copied (float32 -> double -> float is lossless);
    // 25 / 2 and 0.5 W are exact.
    CHECK(scene.near_plane == 2.0f);
    CHECK(scene.far_plane == 6.0f);
    CHECK(scene.background == std::array<float, 3>{0, 0, 0});
    CHECK_FALSE(scene.bounds.has_value());
    CHECK(scene.test[0].name == "images[2]");
    const Intrinsics& k = scene.train[1].intrinsics;
    CHECK(k.width == 6);
    CHECK(k.height == 4);
    CHECK(k.fx == 25.0f);
    CHECK(k.cx == 3.0f);
    CHECK(k.cy == 2.0f);
    // Pixels exactly as stored: image 2 starts at row 8 of the stacked array.
    const std::vector<float> expected(a.images.begin() + 2 * 4 * 6 * 3, a.images.begin() + 3 * 4 * 6 * 3);
    CHECK(scene.test[0].rgb == expected);
    CHECK(scene.test[0].camera_to_world == testing::test_pose(0.1 * 2, 0.0f, 0.0f, 4.0f + 0.01f * 2));
  }
  CHECK(tiny_train_count(106) == 100);
  CHECK(tiny_train_count(101) == 100);
  CHECK(tiny_train_count(100) == 99);
  CHECK(tiny_train_count(2) == 1);
  CHECK_THROWS_WITH(tiny_train_count(1), Catch::Contains("at least 2 images"));

  // 105 images of 2x2: the first 100 are train; downscale 2 averages the 2x2 block.
  const TinyArrays big = tiny_arrays(105, 2, 2);
  write_npz(dir.str("big.npz"), tiny_members(big, 105, 2, 2), true);
  LoadOptions options;
  options.downscale = 2;
  const Scene scene = load_scene(dir.str("big.npz"), options);
  CHECK(scene.train.size() == 100);
  CHECK(scene.test.size() == 5);
  CHECK(scene.test[4].intrinsics.width == 1);
  CHECK(scene.test[4].intrinsics.fx == 12.5f);
  const float* first = &big.images[104 * 12];
  // A double block mean rounded once to float: <= 3e-8; 1e-6 leaves 30x.
  CHECK(scene.test[4].rgb[1] == Approx((double(first[1]) + first[4] + first[7] + first[10]) / 4).margin(1e-6));
  const SceneSummary summary = inspect_scene(dir.str("big.npz"));
  CHECK(summary.splits[0].views == 100);
  CHECK(summary.splits[2].views == 5);
  CHECK_FALSE(summary.splits[1].present);
}

TEST_CASE("Tiny NeRF npz bad input gives specific errors", "[data][loaders][tiny]") {
  TempDir dir;
  const std::string path = dir.str("t.npz");
  const TinyArrays a = tiny_arrays(3, 4, 6);
  auto members = [&] { return tiny_members(a, 3, 4, 6); };
  REQUIRE(tiny_error(path, members()) == "(no error)");
  auto m = members();
  m.erase("focal");
  CHECK_THAT(tiny_error(path, m), Catch::Contains("has no array 'focal'"));
  m = members();
  m["images"] = make_npy_raw("<i4", {3, 4, 6, 3}, std::vector<std::uint8_t>(3 * 4 * 6 * 3 * 4));
  CHECK_THAT(tiny_error(path, m), Catch::Contains("'images' has dtype '<i4'"));
  m = members();
  m["images"] = make_npy({3, 4, 18}, a.images);
  CHECK_THAT(tiny_error(path, m), Catch::Contains("'images' has shape (3, 4, 18), expected (N, H, W, 3)"));
  m = members();
  m["poses"] = make_npy({2, 4, 4}, std::vector<double>(a.poses.begin(), a.poses.begin() + 32));
  CHECK_THAT(tiny_error(path, m), Catch::Contains("'poses' holds 2 poses but 'images' holds 3 images"));
  m = members();
  m["poses"] = make_npy({3, 3, 4}, std::vector<double>(36, 0.0));
  CHECK_THAT(tiny_error(path, m), Catch::Contains("'poses' has shape (3, 3, 4), expected (N, 4, 4)"));
  m = members();
  m["poses"] = make_npy_raw("<i8", {3, 4, 4}, std::vector<std::uint8_t>(3 * 16 * 8));
  CHECK_THAT(tiny_error(path, m), Catch::Contains("'poses' has dtype int64"));
  for (float bad : {0.0f, -5.0f, std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN()}) {
    m = members();
    m["focal"] = make_npy({}, std::vector<float>{bad});
    CHECK_THAT(tiny_error(path, m), Catch::Contains("must be positive and finite"));
  }
  m = members();
  m["focal"] = make_npy({2}, std::vector<float>{1, 2});
  CHECK_THAT(tiny_error(path, m), Catch::Contains("'focal' has shape (2,), expected a scalar"));
  m = members();
  m["focal"] = make_npy({1}, std::vector<double>{30.0});  // shape (1,) is a scalar too
  CHECK(tiny_error(path, m) == "(no error)");
  std::vector<double> poses = a.poses;
  poses[16 + 5] = std::numeric_limits<double>::quiet_NaN();
  m = members();
  m["poses"] = make_npy({3, 4, 4}, poses);
  CHECK_THAT(tiny_error(path, m), Catch::Contains("pose 1 has a non-finite entry"));
  poses = a.poses;
  for (int k : {0, 1, 2, 4, 5, 6, 8, 9, 10}) poses[32 + k] = 0.0;  // zero rotation: singular
  m = members();
  m["poses"] = make_npy({3, 4, 4}, poses);
  CHECK_THAT(tiny_error(path, m), Catch::Contains("images[2]") && Catch::Contains("singular"));
  poses = a.poses;
  poses[14] = 0.5;
  m = members();
  m["poses"] = make_npy({3, 4, 4}, poses);
  CHECK_THAT(tiny_error(path, m), Catch::Contains("last row"));
  std::vector<float> images = a.images;
  images[100] = 1.5f;
  m = members();
  m["images"] = make_npy({3, 4, 6, 3}, images);
  CHECK_THAT(tiny_error(path, m), Catch::Contains("images[1]") && Catch::Contains("not a finite value in [0, 1]"));
  images[100] = std::numeric_limits<float>::quiet_NaN();
  m = members();
  m["images"] = make_npy({3, 4, 6, 3}, images);
  CHECK_THAT(tiny_error(path, m), Catch::Contains("not a finite value in [0, 1]"));
  m = members();
  m["images"] = make_npy({1, 4, 6, 3}, std::vector<float>(a.images.begin(), a.images.begin() + 72));
  m["poses"] = make_npy({1, 4, 4}, std::vector<double>(a.poses.begin(), a.poses.begin() + 16));
  CHECK_THAT(tiny_error(path, m), Catch::Contains("at least 2 images"));
  LoadOptions options;
  options.downscale = 4;
  write_npz(path, members(), true);
  CHECK_THAT(load_error(path, options), Catch::Contains("downscale 4 does not divide the image size 6x4"));
  // A truncated archive.
  const std::vector<std::uint8_t> bytes = testing::read_bytes(path);
  testing::write_bytes(path, std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + bytes.size() - 30));
  CHECK_THAT(load_error(path), Catch::Contains("cannot open npz"));
}

TEST_CASE("LLFF: axis reorder, focal scaling, every 8th view is test, bounds", "[data][loaders][llff]") {
  TempDir dir;
  make_llff(dir.str(), 10, 8, 6, 2, 40.0);
  LoadOptions options;
  options.llff_factor = 2;
  const Scene scene = load_scene(dir.str(), options);
  CHECK(scene.format == SceneFormat::Llff);
  REQUIRE(scene.test.size() == 2);  // 0 and 8
  REQUIRE(scene.train.size() == 8);
  CHECK(scene.val.empty());
  CHECK(scene.test[1].name == "images_2/image108");
  CHECK(scene.train[0].name == "images_2/image101");
  // Bounds and focal: one double -> float rounding each (6e-8), under Catch's default eps 1.2e-5.
  CHECK(scene.near_plane == Approx(0.9 * 10.0));
  CHECK(scene.far_plane == Approx(59.0));
  CHECK(scene.background == std::array<float, 3>{0, 0, 0});
  const Intrinsics& k = scene.train[0].intrinsics;
  CHECK(k.width == 8);
  CHECK(k.height == 6);
  CHECK(k.fx == Approx(20.0));  // 40 * 8 / 16
  CHECK(k.cx == 4.0f);
  // View 8 was made from an OpenGL rotation about y by 0.8 rad; the loader must recover it.
  const std::array<float, 16>& m = scene.test[1].camera_to_world;
  const double c = std::cos(0.8), s = std::sin(0.8);
  const double expected[16] = {c, 0, s, 4.0, 0, 1, 0, 5.0, -s, 0, c, 6.0, 0, 0, 0, 1};
  // The double rotation (reordered and negated exactly) rounded to float: <= 3e-8 per entry; 1e-6 leaves 30x.
  for (int i = 0; i < 16; ++i) CHECK(m[i] == Approx(expected[i]).margin(1e-6));
  const Image image = read_image(dir.str("images_2/image108.png"));
  CHECK(scene.test[1].rgb == image.data);  // exact: RGB without downscale is copied from the same decode
  options.downscale = 2;
  options.splits = {"test"};
  const Scene half = load_scene(dir.str(), options);
  CHECK(half.train.empty());
  CHECK(half.test[0].intrinsics.width == 4);
  CHECK(half.test[0].intrinsics.fx == Approx(10.0));
  const SceneSummary summary = inspect_scene(dir.str(), options);
  CHECK(summary.splits[0].views == 8);
  CHECK(summary.splits[2].views == 2);
  CHECK(summary.image_folder == "images_2");
  CHECK(summary.splits[0].intrinsics.height == 3);
}

TEST_CASE("LLFF bad input gives specific errors", "[data][loaders][llff]") {
  TempDir dir;
  make_llff(dir.str(), 3, 8, 6, 8, 40.0);
  REQUIRE(load_error(dir.str()) == "(no error)");
  LoadOptions four;
  four.llff_factor = 4;
  CHECK_THAT(load_error(dir.str(), four), Catch::Contains("has no images_4/ folder") && Catch::Contains("images_8"));
  const std::vector<std::uint8_t> good = testing::read_bytes(dir.str("poses_bounds.npy"));
  fs::remove(dir.str("images_8/image102.png"));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("has 3 rows but images_8/ holds 2 images"));
  write_image(dir.str("images_8/image102.png"), testing::random_8bit_image(8, 4, 3, 1));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("different image sizes"));
  write_image(dir.str("images_8/image102.png"), testing::random_8bit_image(8, 6, 3, 1));
  auto with_rows = [&](const std::vector<std::size_t>& shape, std::vector<double> values) {
    testing::write_bytes(dir.str("poses_bounds.npy"), make_npy(shape, values));
    return load_error(dir.str());
  };
  const NpyArray array = parse_npy(good.data(), good.size());
  std::vector<double> rows = npy_to_double(array, "rows");
  CHECK_THAT(with_rows({3, 15}, std::vector<double>(45, 1.0)), Catch::Contains("shape (3, 15), expected (N, 17)"));
  auto changed = [&](std::size_t index, double value) {
    std::vector<double> r = rows;
    r[index] = value;
    return with_rows({3, 17}, r);
  };
  CHECK_THAT(changed(17 + 15, 0.0), Catch::Contains("row 1: bounds near 0") && Catch::Contains("0 < near < far"));
  CHECK_THAT(changed(17 + 16, 5.0), Catch::Contains("row 1: bounds"));
  CHECK_THAT(changed(14, -1.0), Catch::Contains("row 0: focal -1"));
  CHECK_THAT(changed(9, 0.0), Catch::Contains("is not positive"));
  CHECK_THAT(changed(4, 1000.0), Catch::Contains("different aspect ratio"));
  CHECK_THAT(changed(3, std::numeric_limits<double>::infinity()), Catch::Contains("non-finite"));
  std::vector<double> singular = rows;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) singular[17 * 2 + r * 5 + c] = 0.0;
  CHECK_THAT(with_rows({3, 17}, singular), Catch::Contains("row 2") && Catch::Contains("singular"));
  testing::write_bytes(dir.str("poses_bounds.npy"),
                       make_npy_raw("<i8", {3, 17}, std::vector<std::uint8_t>(3 * 17 * 8)));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("dtype int64"));
  testing::write_bytes(dir.str("poses_bounds.npy"), std::vector<std::uint8_t>(good.begin(), good.begin() + 200));
  CHECK_THAT(load_error(dir.str()), Catch::Contains("truncated .npy data"));
}
