// COLMAP model parsers: text and binary written here by an independent serializer (COLMAP's documented
// layouts) parse to the same model; each camera model's intrinsics; COLMAP's world-to-camera pose against
// a projection done COLMAP's way; malformed files get named errors.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "nerfcl/data/colmap_loader.h"
#include "nerfcl/data/colmap_model.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;

namespace {

// Little-endian record writer for the binary files.
struct Bytes {
  std::vector<std::uint8_t> data;
  template <typename T>
  void put(T value) {
    const auto* p = reinterpret_cast<const std::uint8_t*>(&value);
    data.insert(data.end(), p, p + sizeof(T));
  }
  void put_string(const std::string& s) {
    data.insert(data.end(), s.begin(), s.end());
    data.push_back(0);
  }
};

const char* const kCamerasText =
    "# Camera list with one line of data per camera:\n"
    "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
    "1 SIMPLE_RADIAL 720 1280 1000.5 360 640 0.0539\n"
    "\n"
    "2 OPENCV 64 48 50 51 31.5 24.5 0.1 -0.02 0.001 -0.002\r\n";
const char* const kImagesText =
    "# Image list with two lines of data per image:\n"
    "1 0.9238795325112867 0 0.3826834323650898 0 0.5 -0.25 3 1 a/0000.jpg\n"
    "10.5 20.25 -1 300 400 7\n"
    "2 1 0 0 0 0 0 4 2 name with spaces.png\n"
    "\n";
const char* const kPointsText =
    "# 3D point list\n"
    "7 0.5 0.2 -0.1 255 128 0 0.7 1 0 2 5\n"
    "9 -1 2 3 1 2 3 0.1\n";

std::vector<std::uint8_t> cameras_binary() {
  Bytes b;
  b.put<std::uint64_t>(2);
  b.put<std::int32_t>(1), b.put<std::int32_t>(2), b.put<std::uint64_t>(720), b.put<std::uint64_t>(1280);
  for (double v : {1000.5, 360.0, 640.0, 0.0539}) b.put(v);
  b.put<std::int32_t>(2), b.put<std::int32_t>(4), b.put<std::uint64_t>(64), b.put<std::uint64_t>(48);
  for (double v : {50.0, 51.0, 31.5, 24.5, 0.1, -0.02, 0.001, -0.002}) b.put(v);
  return b.data;
}

std::vector<std::uint8_t> images_binary() {
  Bytes b;
  b.put<std::uint64_t>(2);
  b.put<std::int32_t>(1);
  for (double v : {0.9238795325112867, 0.0, 0.3826834323650898, 0.0, 0.5, -0.25, 3.0}) b.put(v);
  b.put<std::int32_t>(1);
  b.put_string("a/0000.jpg");
  b.put<std::uint64_t>(2);
  for (int k = 0; k < 2; ++k) b.put(10.5), b.put(20.25), b.put<std::int64_t>(-1);
  b.put<std::int32_t>(2);
  for (double v : {1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0}) b.put(v);
  b.put<std::int32_t>(2);
  b.put_string("name with spaces.png");
  b.put<std::uint64_t>(0);
  return b.data;
}

std::vector<std::uint8_t> points_binary() {
  Bytes b;
  b.put<std::uint64_t>(2);
  b.put<std::uint64_t>(7);
  for (double v : {0.5, 0.2, -0.1}) b.put(v);
  for (std::uint8_t c : {255, 128, 0}) b.put(c);
  b.put(0.7);
  b.put<std::uint64_t>(2);
  b.put<std::int32_t>(1), b.put<std::int32_t>(0), b.put<std::int32_t>(2), b.put<std::int32_t>(5);
  b.put<std::uint64_t>(9);
  for (double v : {-1.0, 2.0, 3.0}) b.put(v);
  for (std::uint8_t c : {1, 2, 3}) b.put(c);
  b.put(0.1);
  b.put<std::uint64_t>(0);
  return b.data;
}

}  // namespace

TEST_CASE("COLMAP text and binary models parse to the same cameras, images and points", "[data][colmap]") {
  const auto cameras_t = parse_colmap_cameras_text(kCamerasText, "cameras.txt");
  const auto cameras_b = parse_colmap_cameras_binary(cameras_binary(), "cameras.bin");
  REQUIRE(cameras_t.size() == 2);
  REQUIRE(cameras_b.size() == 2);
  for (std::size_t i = 0; i < 2; ++i) {
    CHECK(cameras_t[i].id == cameras_b[i].id);
    CHECK(cameras_t[i].model == cameras_b[i].model);
    CHECK(cameras_t[i].width == cameras_b[i].width);
    CHECK(cameras_t[i].params == cameras_b[i].params);
  }
  CHECK(cameras_t[0].model == "SIMPLE_RADIAL");
  CHECK(cameras_t[1].model == "OPENCV");
  const auto images_t = parse_colmap_images_text(kImagesText, "images.txt");
  const auto images_b = parse_colmap_images_binary(images_binary(), "images.bin");
  REQUIRE(images_t.size() == 2);
  REQUIRE(images_b.size() == 2);
  for (std::size_t i = 0; i < 2; ++i) {
    CHECK(images_t[i].name == images_b[i].name);
    CHECK(images_t[i].rotation == images_b[i].rotation);
    CHECK(images_t[i].translation == images_b[i].translation);
    CHECK(images_t[i].camera_id == images_b[i].camera_id);
  }
  CHECK(images_t[1].name == "name with spaces.png");
  const auto points_t = parse_colmap_points_text(kPointsText, "points3D.txt");
  const auto points_b = parse_colmap_points_binary(points_binary(), "points3D.bin");
  REQUIRE(points_t.size() == 2);
  REQUIRE(points_b.size() == 2);
  for (std::size_t i = 0; i < 2; ++i) {
    CHECK(points_t[i].position == points_b[i].position);
    CHECK(points_t[i].image_ids == points_b[i].image_ids);
  }
  CHECK(points_t[0].image_ids == std::vector<std::int64_t>{1, 2});
  CHECK(points_t[1].image_ids.empty());
}

TEST_CASE("COLMAP camera models map to pinhole intrinsics and an OpenCV lens", "[data][colmap]") {
  const auto intrinsics = [](const std::string& model, std::vector<double> params) {
    ColmapCamera camera;
    camera.model = model;
    camera.width = 64;
    camera.height = 48;
    camera.params = std::move(params);
    return colmap_intrinsics(camera, "cameras.txt");
  };
  Intrinsics k = intrinsics("SIMPLE_PINHOLE", {50, 31, 23});
  CHECK((k.fx == 50 && k.fy == 50 && k.cx == 31 && k.cy == 23 && k.k1 == 0));
  k = intrinsics("PINHOLE", {50, 52, 31, 23});
  CHECK((k.fx == 50 && k.fy == 52));
  k = intrinsics("SIMPLE_RADIAL", {50, 31, 23, 0.05});
  CHECK((k.k1 == 0.05f && k.k2 == 0 && k.p1 == 0));
  k = intrinsics("RADIAL", {50, 31, 23, 0.05, -0.01});
  CHECK((k.k1 == 0.05f && k.k2 == -0.01f));
  k = intrinsics("OPENCV", {50, 52, 31, 23, 0.1, -0.02, 0.001, -0.002});
  CHECK((k.fy == 52 && k.k1 == 0.1f && k.k2 == -0.02f && k.p1 == 0.001f && k.p2 == -0.002f));
  CHECK_THROWS_WITH(intrinsics("OPENCV_FISHEYE", {50, 50, 31, 23, 0, 0, 0, 0}),
                    Catch::Contains("OPENCV_FISHEYE") && Catch::Contains("supported: SIMPLE_PINHOLE"));
}

TEST_CASE("a COLMAP pose's camera-to-world matches COLMAP's own projection", "[data][colmap]") {
  // COLMAP projects a world point X by x = R X + t (OpenCV camera axes), u = fx x/z + cx, v = fy y/z + cy.
  // nerfcl's camera_to_world must give the same pixel through conventions.h's OpenGL projection.
  ColmapImage image;
  image.rotation = {0.8, 0.2, -0.4, 0.4};  // normalised below
  const double n = std::sqrt(0.64 + 0.04 + 0.16 + 0.16);
  for (double& q : image.rotation) q /= n;
  image.translation = {0.3, -0.2, 2.5};
  const std::array<float, 16> c2w = colmap_camera_to_world(image);
  const double w = image.rotation[0], x = image.rotation[1], y = image.rotation[2], z = image.rotation[3];
  const double r[9] = {w * w + x * x - y * y - z * z, 2 * (x * y - w * z),           2 * (x * z + w * y),
                       2 * (x * y + w * z),           w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
                       2 * (x * z - w * y),           2 * (y * z + w * x),           w * w - x * x - y * y + z * z};
  const double fx = 50, fy = 52, cx = 31, cy = 23;
  for (const std::array<double, 3>& X : {std::array<double, 3>{0.1, 0.2, 0.3}, {-0.5, 0.4, 1.0}, {0.0, 0.0, -0.4}}) {
    double cam[3];
    for (int i = 0; i < 3; ++i)
      cam[i] = r[i * 3] * X[0] + r[i * 3 + 1] * X[1] + r[i * 3 + 2] * X[2] + image.translation[i];
    REQUIRE(cam[2] > 0);
    const double u = fx * cam[0] / cam[2] + cx, v = fy * cam[1] / cam[2] + cy;
    // OpenGL camera-space point: R_c2w^T (X - c).
    const std::array<float, 3> c = camera_center(c2w);
    const std::array<float, 3> rel{static_cast<float>(X[0] - c[0]), static_cast<float>(X[1] - c[1]),
                                   static_cast<float>(X[2] - c[2])};
    const std::array<float, 2> uv = camera_to_image_point(world_to_camera_direction(c2w, rel), fx, fy, cx, cy);
    // float pose and point: ~1e-6 relative, times |u| <= 100 px.
    CHECK(uv[0] == Approx(u).margin(2e-4));
    CHECK(uv[1] == Approx(v).margin(2e-4));
  }
}

TEST_CASE("colmap2nerf normalisation: up to +z, centre at the axes' meeting point, mean distance 4", "[data][colmap]") {
  // Cameras on a tilted circle of radius 3 around (1, 2, 3), each looking at it: the optical axes all meet
  // there, the mean up axis is the circle's normal.
  const std::array<double, 3> target{1, 2, 3};
  const double tilt = 0.4;
  std::vector<std::array<float, 16>> poses;
  for (int i = 0; i < 12; ++i) {
    const double a = 2 * M_PI * i / 12;
    // Circle in the plane with normal nrm = (0, -sin t, cos t) (tilted about x).
    const std::array<double, 3> e1{1, 0, 0}, e2{0, std::cos(tilt), std::sin(tilt)};
    const std::array<double, 3> nrm{0, -std::sin(tilt), std::cos(tilt)};
    std::array<double, 3> c, back, right;
    for (int k = 0; k < 3; ++k) c[k] = target[k] + 3 * (std::cos(a) * e1[k] + std::sin(a) * e2[k]);
    for (int k = 0; k < 3; ++k) back[k] = (c[k] - target[k]) / 3;  // the camera looks down -z = towards target
    right = {nrm[1] * back[2] - nrm[2] * back[1], nrm[2] * back[0] - nrm[0] * back[2],
             nrm[0] * back[1] - nrm[1] * back[0]};
    std::array<float, 16> m{};
    for (int k = 0; k < 3; ++k) {
      m[k * 4 + 0] = static_cast<float>(right[k]);
      m[k * 4 + 1] = static_cast<float>(nrm[k]);
      m[k * 4 + 2] = static_cast<float>(back[k]);
      m[k * 4 + 3] = static_cast<float>(c[k]);
    }
    m[15] = 1;
    poses.push_back(m);
  }
  const PoseNormalization norm = colmap2nerf_normalization(poses);
  for (int k = 0; k < 3; ++k) CHECK(norm.centre[k] == Approx(target[k]).margin(1e-5));
  CHECK(norm.scale == Approx(4.0 / 3.0).epsilon(1e-5));
  for (const auto& pose : poses) {
    const std::array<float, 16> out = norm.apply_pose(pose);
    CHECK(out[2 * 4 + 1] == Approx(1.0).margin(1e-5));  // the camera's up axis is +z
    const double distance = std::sqrt(out[3] * out[3] + out[7] * out[7] + out[11] * out[11]);
    CHECK(distance == Approx(4.0).epsilon(1e-5));
    validate_camera_to_world(out, "normalised");
  }
}

TEST_CASE("malformed COLMAP files get named errors", "[data][colmap]") {
  CHECK_THROWS_WITH(parse_colmap_cameras_text("1 FANCY 64 48 1 2 3\n", "cameras.txt"),
                    Catch::Contains("cameras.txt:1") && Catch::Contains("unknown camera model 'FANCY'"));
  CHECK_THROWS_WITH(parse_colmap_cameras_text("1 PINHOLE 64 48 1 2 3\n", "cameras.txt"),
                    Catch::Contains("missing PARAMS"));
  CHECK_THROWS_WITH(parse_colmap_cameras_text("1 PINHOLE 64 48 1 2 3 4 5\n", "cameras.txt"),
                    Catch::Contains("more parameters"));
  CHECK_THROWS_WITH(parse_colmap_cameras_text("1 PINHOLE 0 48 1 2 3 4\n", "cameras.txt"),
                    Catch::Contains("out of range"));
  CHECK_THROWS_WITH(parse_colmap_cameras_text("1 PINHOLE 64 48 1 nan 3 4\n", "cameras.txt"),
                    Catch::Contains("not a finite number"));
  CHECK_THROWS_WITH(parse_colmap_images_text("1 2 0 0 0 0 0 4 1 a.png\n\n", "images.txt"),
                    Catch::Contains("images.txt:1") && Catch::Contains("norm 2"));
  CHECK_THROWS_WITH(parse_colmap_images_text("1 1 0 0 0 0 0 4 1\n\n", "images.txt"), Catch::Contains("missing NAME"));
  CHECK_THROWS_WITH(parse_colmap_points_text("7 0.5 0.2 -0.1 255 128 0 0.7 1\n", "points3D.txt"),
                    Catch::Contains("POINT2D_IDX"));

  std::vector<std::uint8_t> bytes = cameras_binary();
  bytes.resize(bytes.size() - 3);
  CHECK_THROWS_WITH(parse_colmap_cameras_binary(bytes, "cameras.bin"), Catch::Contains("cameras.bin: truncated"));
  bytes = cameras_binary();
  bytes.push_back(0);
  CHECK_THROWS_WITH(parse_colmap_cameras_binary(bytes, "cameras.bin"), Catch::Contains("1 bytes after"));
  bytes = cameras_binary();
  bytes[12] = 99;  // the first camera's model id
  CHECK_THROWS_WITH(parse_colmap_cameras_binary(bytes, "cameras.bin"), Catch::Contains("unknown camera model id 99"));
  bytes = cameras_binary();
  bytes[7] = 0x40;  // a camera count of ~4.6e18: refused before any allocation
  CHECK_THROWS_WITH(parse_colmap_cameras_binary(bytes, "cameras.bin"), Catch::Contains("does not fit"));
  bytes = images_binary();
  bytes.resize(70);  // inside the first name, before its terminator
  CHECK_THROWS_WITH(parse_colmap_images_binary(bytes, "images.bin"), Catch::Contains("images.bin"));
  bytes = points_binary();
  bytes[8 + 8 + 24 + 3 + 8] = 0xff;  // the first track length
  CHECK_THROWS_WITH(parse_colmap_points_binary(bytes, "points3D.bin"), Catch::Contains("track length"));
}

TEST_CASE("colmap2nerf normalisation: axes that never meet in front count at the cameras", "[data][colmap]") {
  // Camera A at the origin looks along +x, camera B at (0, 2, 0) along (1, 1, 0)/sqrt 2: their axes cross at
  // (-2, 0, 0), behind both cameras, so each closest point is clamped to its camera centre and the pair's
  // point is the midpoint (0, 1, 0). A third camera parallel to A adds a pair of weight 0 (left out) and a
  // pair with B clamped the same way, at the midpoint of C and B.
  const auto pose = [](std::array<double, 3> centre, std::array<double, 3> view) {
    const double n = std::sqrt(view[0] * view[0] + view[1] * view[1] + view[2] * view[2]);
    const std::array<double, 3> back{-view[0] / n, -view[1] / n, -view[2] / n}, up{0, 0, 1};
    const std::array<double, 3> right{up[1] * back[2] - up[2] * back[1], up[2] * back[0] - up[0] * back[2],
                                      up[0] * back[1] - up[1] * back[0]};
    std::array<float, 16> m{};
    for (int k = 0; k < 3; ++k) {
      m[k * 4 + 0] = static_cast<float>(right[k]);
      m[k * 4 + 1] = static_cast<float>(up[k]);
      m[k * 4 + 2] = static_cast<float>(back[k]);
      m[k * 4 + 3] = static_cast<float>(centre[k]);
    }
    m[15] = 1;
    return m;
  };
  const PoseNormalization two = colmap2nerf_normalization({pose({0, 0, 0}, {1, 0, 0}), pose({0, 2, 0}, {1, 1, 0})});
  CHECK(two.centre[0] == Approx(0).margin(1e-6));
  CHECK(two.centre[1] == Approx(1).margin(1e-6));
  CHECK(two.centre[2] == Approx(0).margin(1e-6));
  CHECK(two.scale == Approx(4.0).epsilon(1e-6));  // both cameras 1 from the centre
  const PoseNormalization three =
      colmap2nerf_normalization({pose({0, 0, 0}, {1, 0, 0}), pose({0, 2, 0}, {1, 1, 0}), pose({0, 0, 1}, {1, 0, 0})});
  // Pairs (A, B) and (C, B) have the same weight (|x_a x x_b|^2 = 1/2): centre = mean of (0, 1, 0), (0, 1, 0.5).
  CHECK(three.centre[1] == Approx(1).margin(1e-6));
  CHECK(three.centre[2] == Approx(0.25).margin(1e-6));
}
