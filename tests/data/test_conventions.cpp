// Conventions (camera, pixel centres, focal, LLFF axes, compositing) and their inverses, plus the
// composite / box-filter image operations, against double-precision references written here.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "data_test_util.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/image_ops.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;

namespace {
// Rotation matrix (row-major 3x3, double) about a unit axis by an angle (Rodrigues).
std::array<double, 9> rotation(double ax, double ay, double az, double angle) {
  const double n = std::sqrt(ax * ax + ay * ay + az * az);
  ax /= n, ay /= n, az /= n;
  const double c = std::cos(angle), s = std::sin(angle), t = 1 - c;
  return {t * ax * ax + c,      t * ax * ay - s * az, t * ax * az + s * ay, t * ax * ay + s * az, t * ay * ay + c,
          t * ay * az - s * ax, t * ax * az - s * ay, t * ay * az + s * ax, t * az * az + c};
}
}  // namespace

TEST_CASE("focal length and camera_angle_x are inverses", "[data][conventions]") {
  // The lego scene: 800 px and its stated field of view give the well-known 1111.111 px. Host double math
  // (tan, multiply, divide: a few ulp, ~1e-15). 1e-7 is the literal's 8 digits (exact 1111.11103119, 2.8e-8 off);
  // the 17-digit literal gets 1e-12, ~4500 double ulp.
  CHECK(focal_from_camera_angle_x(800, 0.6911112070083618) == Approx(1111.1110).epsilon(1e-7));
  CHECK(focal_from_camera_angle_x(100, 0.6911112070083618) == Approx(138.88887889922103).epsilon(1e-12));
  for (double width : {1.0, 100.0, 504.0, 4032.0})
    for (double angle : {0.01, 0.6911112070083618, 1.5, 3.0}) {
      const double focal = focal_from_camera_angle_x(width, angle);
      // tan, divide, atan and the scalings in double: a few ulp (~1e-15) with condition ~1; 1e-12 leaves 1000x.
      CHECK(camera_angle_x_from_focal(width, focal) == Approx(angle).epsilon(1e-12));
    }
}

TEST_CASE("pixel centres, camera directions and projection round-trip", "[data][conventions]") {
  // Exact: i + 0.5 is representable for i < 2^23, floor of it is i.
  for (int i : {0, 1, 99, 799}) CHECK(pixel_index(pixel_center(i)) == i);
  CHECK(pixel_center(0) == 0.5f);
  // Image centre looks down -z; row 0 (top) has camera +y; the last column has camera +x.
  const float fx = 138.9f, fy = 140.0f, cx = 50.0f, cy = 40.0f;
  const auto centre = image_to_camera_direction(cx, cy, fx, fy, cx, cy);
  // Exact: (c - c) / f is +-0 and z the constant -1, in IEEE arithmetic with or without FMA.
  CHECK(centre[0] == 0.0f);
  CHECK(centre[1] == 0.0f);
  CHECK(centre[2] == -1.0f);
  CHECK(image_to_camera_direction(pixel_center(10), pixel_center(0), fx, fy, cx, cy)[1] > 0.0f);
  CHECK(image_to_camera_direction(pixel_center(99), pixel_center(10), fx, fy, cx, cy)[0] > 0.0f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> coordinate(0.0f, 100.0f), depth(0.5f, 10.0f);
  for (int trial = 0; trial < 100; ++trial) {
    const float u = coordinate(rng), v = coordinate(rng), t = depth(rng);
    const auto d = image_to_camera_direction(u, v, fx, fy, cx, cy);
    // Reference in double: the pinhole formula spelled out.
    const double ref_x = (static_cast<double>(u) - cx) / fx, ref_y = -(static_cast<double>(v) - cy) / fy;
    // Float: a subtract and a divide, 2 roundings of 2^-24 on |d| <= 0.43: <= 5.1e-8; 1e-6 leaves 20x.
    CHECK(d[0] == Approx(ref_x).margin(1e-6));
    CHECK(d[1] == Approx(ref_y).margin(1e-6));
    const auto p = camera_to_image_point({d[0] * t, d[1] * t, d[2] * t}, fx, fy, cx, cy);
    // 5 roundings on the offset fx d t / t (<= 60 px) and one on the sum (< 128 px): <= 2.2e-5 px; 1e-4 leaves 4x.
    CHECK(p[0] == Approx(u).margin(1e-4));
    CHECK(p[1] == Approx(v).margin(1e-4));
  }
}

TEST_CASE("camera-to-world direction transform and its transpose inverse", "[data][conventions]") {
  const std::array<double, 9> r = rotation(0.3, -1.0, 0.5, 0.77);
  std::array<float, 16> c2w{};
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) c2w[row * 4 + col] = static_cast<float>(r[row * 3 + col]);
  c2w[3] = 1.5f, c2w[7] = -2.0f, c2w[11] = 4.0f, c2w[15] = 1.0f;
  const std::array<float, 3> d = {0.2f, -0.4f, -1.0f};
  const auto w = camera_to_world_direction(c2w, d);
  for (int row = 0; row < 3; ++row) {
    const double ref = r[row * 3 + 0] * d[0] + r[row * 3 + 1] * d[1] + r[row * 3 + 2] * d[2];
    // R rounded to float (2^-25 per entry) and 3 products + 2 sums in float over sum|r d| <= 1.6: worst 4e-7,
    // 3.6e-8 at these inputs (float emulation without FMA); 1e-6 leaves 2.5x on the worst case.
    CHECK(w[row] == Approx(ref).margin(1e-6));
  }
  // R^T w: twice the rounding above plus float R's distance from orthonormal (~1e-7): worst ~1.1e-6, 4.5e-8 at
  // these fixed inputs (emulated, no FMA; FMA moves single roundings); Catch's eps adds 1.2e-5 |d| >= 2.4e-6.
  const auto back = world_to_camera_direction(c2w, w);
  for (int k = 0; k < 3; ++k) CHECK(back[k] == Approx(d[k]).margin(1e-6));
  const auto centre = camera_center(c2w);
  CHECK(centre == std::array<float, 3>{1.5f, -2.0f, 4.0f});  // exact: a copy of the translation column
}

TEST_CASE("LLFF [down, right, back] columns map to OpenGL [right, up, back] and back", "[data][conventions]") {
  // An LLFF camera whose world axes are OpenGL's: down = -y, right = +x, back = +z.
  const std::array<double, 9> llff = {0, 1, 0, -1, 0, 0, 0, 0, 1};  // columns (0,-1,0), (1,0,0), (0,0,1)
  const auto gl = llff_to_opengl_rotation(llff);
  // Exact (all three): the reorder is pure data movement and negation.
  CHECK(gl == std::array<double, 9>{1, 0, 0, 0, 1, 0, 0, 0, 1});
  const std::array<double, 9> any = rotation(1, 2, 3, 0.4);
  CHECK(opengl_to_llff_rotation(llff_to_opengl_rotation(any)) == any);
  CHECK(llff_to_opengl_rotation(opengl_to_llff_rotation(any)) == any);
}

TEST_CASE("background compositing on straight alpha and its inverse", "[data][conventions]") {
  // Exact: products with 0 and 1 and sums with 0 round nothing, FMA or not.
  CHECK(composite_over_background(0.8f, 1.0f, 1.0f) == 0.8f);
  CHECK(composite_over_background(0.8f, 0.0f, 1.0f) == 1.0f);
  CHECK(composite_over_background(0.8f, 0.0f, 0.0f) == 0.0f);
  CHECK(composite_over_background(0.6f, 0.5f, 1.0f) == Approx(0.8));  // 0.6f's 2.4e-8 + 1 rounding; eps 1.2e-5
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f), alpha(0.05f, 1.0f);
  for (int trial = 0; trial < 200; ++trial) {
    const float rgb = unit(rng), a = alpha(rng), bg = unit(rng);
    const double ref = static_cast<double>(rgb) * a + static_cast<double>(bg) * (1.0 - a);
    const float c = composite_over_background(rgb, a, bg);
    // Float, values <= 1: 4 roundings (1 - a, 2 products, the sum) of 2^-24: <= 2.4e-7; 1e-6 leaves 4x.
    CHECK(c == Approx(ref).margin(1e-6));
    // The inverse: 3 to 5 roundings of values <= 1 (c's, bg (1 - a) unless both sides round it alike, the
    // subtract) amplified by 1 / alpha <= 20, plus the divide: <= 6e-6; 1e-5 leaves 1.7x.
    CHECK(uncomposite_from_background(c, a, bg) == Approx(rgb).margin(1e-5));
    // A multiply and a divide: <= 2 roundings on rgb <= 1, 1.2e-7; 1e-6 leaves 8x.
    CHECK(unpremultiply(premultiply(rgb, a), a) == Approx(rgb).margin(1e-6));
  }
  CHECK(unpremultiply(0.0f, 0.0f) == 0.0f);  // exact: the alpha = 0 branch returns the constant 0
}

TEST_CASE("composite_to_rgb handles gray, gray+alpha, RGB and RGBA", "[data][conventions]") {
  const std::array<float, 3> bg = {1.0f, 0.5f, 0.0f};
  // The == checks are exact: gray and RGB are copied, and alpha 0 gives rgb * 0 + bg * 1 = bg without rounding.
  // The Approx ones are 0.2f's representation error (3e-9) and 3 float roundings, under Catch's eps 1.2e-5.
  CHECK(composite_to_rgb(Image{1, 1, 1, {0.25f}}, bg) == std::vector<float>{0.25f, 0.25f, 0.25f});
  const auto ga = composite_to_rgb(Image{1, 1, 2, {0.2f, 0.5f}}, bg);
  CHECK(ga[0] == Approx(0.2 * 0.5 + 1.0 * 0.5));
  CHECK(ga[1] == Approx(0.2 * 0.5 + 0.5 * 0.5));
  CHECK(ga[2] == Approx(0.2 * 0.5));
  CHECK(composite_to_rgb(Image{1, 1, 3, {0.1f, 0.2f, 0.3f}}, bg) == std::vector<float>{0.1f, 0.2f, 0.3f});
  const auto rgba = composite_to_rgb(Image{1, 1, 4, {0.1f, 0.2f, 0.3f, 0.0f}}, bg);
  CHECK(rgba == std::vector<float>{1.0f, 0.5f, 0.0f});
}

TEST_CASE("box downscale averages RGB and premultiplied RGBA", "[data][conventions]") {
  // One opaque red pixel among three transparent ones: colour stays red, alpha becomes 1/4.
  const Image block{2, 2, 4, {1, 0, 0, 1, 0.3f, 0.9f, 0.1f, 0, 0.7f, 0.7f, 0.7f, 0, 0.2f, 0.4f, 0.6f, 0}};
  const Image one = downscale_box(block, 2);
  REQUIRE(one.width == 1);
  REQUIRE(one.height == 1);
  // Exact: the double sums are of 0s and 1s, and 1 / 1 and 1 / 4 are representable.
  CHECK(one.data == std::vector<float>{1, 0, 0, 0.25f});
  const Image clear =
      downscale_box(Image{2, 2, 2, {0.5f, 0, 0.9f, 0, 0.1f, 0, 0.3f, 0}}, 2);  // all transparent: colour 0
  CHECK(clear.data == std::vector<float>{0, 0});

  for (int factor : {1, 2, 3, 5}) {
    const int w = 3 * factor * 2, h = factor * 3;  // non-square, several blocks
    Image rgba = testing::random_8bit_image(w, h, 4, 40u + static_cast<std::uint32_t>(factor));
    const Image small = downscale_box(rgba, factor);
    REQUIRE(small.width == w / factor);
    REQUIRE(small.height == h / factor);
    // downscale-then-composite must equal composite-then-mean (double reference) for any background.
    for (const std::array<float, 3>& bg : {std::array<float, 3>{1, 1, 1}, {0, 0, 0}, {0.2f, 0.7f, 0.4f}}) {
      const std::vector<float> got = composite_to_rgb(small, bg);
      for (int y = 0; y < small.height; ++y)
        for (int x = 0; x < small.width; ++x)
          for (int k = 0; k < 3; ++k) {
            double ref = 0;
            for (int dy = 0; dy < factor; ++dy)
              for (int dx = 0; dx < factor; ++dx) {
                const float* px = &rgba.data[((y * factor + dy) * w + x * factor + dx) * 4];
                ref += static_cast<double>(px[k]) * px[3] + static_cast<double>(bg[k]) * (1.0 - px[3]);
              }
            ref /= factor * factor;
            // Stored C and A each rounded once to float (double sums before), then composited in float
            // (4 roundings, values <= 1): <= 3.6e-7 in all; 2e-6 leaves 5x.
            CHECK(got[(y * small.width + x) * 3 + k] == Approx(ref).margin(2e-6));
          }
    }
    // RGB: plain mean.
    const Image rgb = testing::random_8bit_image(w, h, 3, 90u + static_cast<std::uint32_t>(factor));
    const Image rgb_small = downscale_box(rgb, factor);
    double ref = 0;
    for (int dy = 0; dy < factor; ++dy)
      for (int dx = 0; dx < factor; ++dx) ref += rgb.data[(dy * w + dx) * 3 + 1];
    CHECK(rgb_small.data[1] == Approx(ref / (factor * factor)).margin(1e-6));  // double mean, 1 float rounding: 3e-8
  }
  CHECK_THROWS_WITH(downscale_box(Image{4, 4, 3, std::vector<float>(48)}, 3, "img"),
                    Catch::Contains("downscale 3 does not divide the image size 4x4"));
  CHECK_THROWS_WITH(downscale_box(Image{4, 4, 3, std::vector<float>(48)}, 0, "img"), Catch::Contains(">= 1"));
}
