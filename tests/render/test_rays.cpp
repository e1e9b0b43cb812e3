// rays_generate / rays_generate_jittered / rays_generate_range against a double-precision pinhole reference.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>

#include "nerfcl/data/conventions.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/render/rays.h"
#include "nerfcl/shared/philox.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

std::vector<nerfcl_camera> random_cameras(std::size_t n, int width, int height, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  std::vector<nerfcl_camera> cameras(n);
  for (std::size_t i = 0; i < n; ++i) {
    nerfcl_camera& c = cameras[i];
    ref::random_rotation(seed * 100 + static_cast<std::uint32_t>(i), c.rotation);
    for (float& o : c.origin) o = 4.0f * unit(gen);
    c.fx = 400.0f + 100.0f * unit(gen);
    c.fy = c.fx * (1.0f + 0.1f * unit(gen));
    c.cx = 0.5f * width + 3.0f * unit(gen);
    c.cy = 0.5f * height + 3.0f * unit(gen);
    c.width = width;
    c.height = height;
  }
  return cameras;
}

// |device - reference| <= 1e-6 |reference| + 1e-6 per component. Origins are copied (exact). d = R d_cam: d_cam's
// (col + 0.5 - cx) / fx is off by <= 3 ulp (subtraction, 2.5-ulp division) of |x| <= 0.08, and the 3-term dot
// products with |R row| = 1, |d_cam| <= 1.01 round by <= ~3u (u = 2^-24): <= ~2e-7 absolute, 5x under 1e-6.
void check_ray(const std::vector<float>& o, const std::vector<float>& d, std::size_t i, const double ro[3],
               const double rd[3]) {
  for (int a = 0; a < 3; ++a) {
    INFO("ray " << i << " axis " << a);
    REQUIRE(std::fabs(o[3 * i + a] - ro[a]) <= 1e-6 * std::fabs(ro[a]) + 1e-6);
    REQUIRE(std::fabs(d[3 * i + a] - rd[a]) <= 1e-6 * std::fabs(rd[a]) + 1e-6);
  }
}

RayBuffers poisoned_rays(Context& ctx, std::size_t n) {
  RayBuffers rays;
  rays.origins = poisoned_floats(ctx, 3 * n, "test.origins");
  rays.directions = poisoned_floats(ctx, 3 * n, "test.directions");
  rays.keys = poisoned_uints(ctx, n, "test.keys");
  return rays;
}

}  // namespace

TEST_CASE("rays_generate matches the pinhole reference for random pixels of random cameras", "[render][rays]") {
  Context& ctx = test_context();
  const int width = 37, height = 23;
  const std::vector<nerfcl_camera> cameras = random_cameras(5, width, height, 11);
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  for (std::size_t n : {std::size_t(1), std::size_t(63), std::size_t(1000), std::size_t(4097)}) {
    INFO("rays " << n);
    std::mt19937 gen(static_cast<std::uint32_t>(n));
    std::uniform_int_distribution<cl_uint> pick(0, 5 * width * height - 1);
    std::vector<cl_uint> ids(n);
    for (cl_uint& p : ids) p = pick(gen);
    ids[0] = 5 * width * height - 1;  // the last pixel of the last image
    DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.pixel_ids");
    RayBuffers rays = poisoned_rays(ctx, n);
    rays_generate(ctx, cameras_dev, ids_dev, n, rays);
    const std::vector<float> o = rays.origins.download(), d = rays.directions.download();
    const std::vector<cl_uint> keys = rays.keys.download();
    for (std::size_t i = 0; i < n; ++i) {
      const cl_uint image = ids[i] / (width * height), pixel = ids[i] % (width * height);
      double ro[3], rd[3];
      ref::camera_ray(cameras[image], pixel / width, pixel % width, ro, rd);
      check_ray(o, d, i, ro, rd);
      REQUIRE(keys[i] == ids[i]);
    }
    CHECK(guard_damage(o, 3 * n) == 0);
    CHECK(guard_damage(d, 3 * n) == 0);
    CHECK(guard_damage(keys, n) == 0);
  }
}

TEST_CASE("rays_generate_jittered passes through the Philox point of each pixel, on any batch split",
          "[render][rays]") {
  // Ray i goes through (col + j_x, row + j_y), (j_x, j_y) = uniform01 of Philox (seed, PIXEL_JITTER, step,
  // first_ray + i): the reference computes the same point in double. The offsets are exact 24-bit fractions
  // and col + j_x (< 38) rounds by <= 2^-19 px, 1e-8 of a ray direction: check_ray's bound holds unchanged.
  Context& ctx = test_context();
  const int width = 37, height = 23;
  const std::vector<nerfcl_camera> cameras = random_cameras(4, width, height, 13);
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  const std::size_t n = 3001;
  const cl_uint seed = 9, step = 41, split = 1234;
  std::mt19937 gen(3);
  std::uniform_int_distribution<cl_uint> pick(0, 4 * width * height - 1);
  std::vector<cl_uint> ids(n);
  for (cl_uint& p : ids) p = pick(gen);
  DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.pixel_ids");
  RayBuffers whole = poisoned_rays(ctx, n);
  rays_generate_jittered(ctx, cameras_dev, ids_dev, n, 0, seed, step, whole);
  const std::vector<float> o = whole.origins.download(), d = whole.directions.download();
  const std::vector<cl_uint> keys = whole.keys.download();
  double lo = 1, hi = 0, mean = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_PIXEL_JITTER, step, cl_uint(i), 0, 0);
    const double jx = nerfcl_uniform01(bits.x), jy = nerfcl_uniform01(bits.y);
    const cl_uint image = ids[i] / (width * height), pixel = ids[i] % (width * height);
    double ro[3], rd[3];
    ref::camera_ray(cameras[image], pixel / width + jy - 0.5, pixel % width + jx - 0.5, ro, rd);
    check_ray(o, d, i, ro, rd);
    REQUIRE(keys[i] == ids[i]);
    lo = std::min({lo, jx, jy});
    hi = std::max({hi, jx, jy});
    mean += (jx + jy) / (2.0 * n);
  }
  // The points cover the pixel, not its centre: 6002 uniform draws reach within 0.01 of both edges.
  CHECK(lo < 0.01);
  CHECK(hi > 0.99);
  CHECK(std::fabs(mean - 0.5) < 0.02);  // 4.4 sigma of a uniform mean over 6002 draws (sigma 0.0037)
  CHECK(guard_damage(o, 3 * n) == 0);
  CHECK(guard_damage(d, 3 * n) == 0);

  // A rank that holds rays [split, n) of the same step (first_ray = split) draws the same points, bit for bit.
  const std::vector<cl_uint> tail_ids(ids.begin() + split, ids.end());
  DeviceBuffer<cl_uint> tail_dev(ctx, tail_ids, "test.tail_ids");
  RayBuffers tail = poisoned_rays(ctx, n - split);
  rays_generate_jittered(ctx, cameras_dev, tail_dev, n - split, split, seed, step, tail);
  const std::vector<float> to = tail.origins.download(), td = tail.directions.download();
  REQUIRE(std::equal(td.begin(), td.end(), d.begin() + 3 * split));
  REQUIRE(std::equal(to.begin(), to.end(), o.begin() + 3 * split));
}

TEST_CASE("rays_generate_range covers contiguous pixels of one camera", "[render][rays]") {
  Context& ctx = test_context();
  const int width = 19, height = 13;
  const std::vector<nerfcl_camera> cameras = random_cameras(3, width, height, 5);
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  struct Case {
    cl_uint camera, first;
    std::size_t n;
  };
  for (const Case& c : {Case{0, 0, 1}, Case{2, 7, 100}, Case{1, 0, std::size_t(width * height)}}) {
    INFO("camera " << c.camera << " first " << c.first << " rays " << c.n);
    RayBuffers rays = poisoned_rays(ctx, c.n);
    rays_generate_range(ctx, cameras_dev, c.camera, c.first, c.n, rays);
    const std::vector<float> o = rays.origins.download(), d = rays.directions.download();
    const std::vector<cl_uint> keys = rays.keys.download();
    for (std::size_t i = 0; i < c.n; ++i) {
      const cl_uint pixel = c.first + static_cast<cl_uint>(i);
      double ro[3], rd[3];
      ref::camera_ray(cameras[c.camera], pixel / width, pixel % width, ro, rd);
      check_ray(o, d, i, ro, rd);
      REQUIRE(keys[i] == c.camera * width * height + pixel);
    }
    CHECK(guard_damage(o, 3 * c.n) == 0);
    CHECK(guard_damage(keys, c.n) == 0);
  }
}

TEST_CASE("the ray through the image centre points down the camera's -z axis", "[render][rays]") {
  Context& ctx = test_context();
  // Odd image with the principal point at the centre of the middle pixel: d_cam = (0, 0, -1) exactly.
  nerfcl_camera camera{};
  ref::random_rotation(3, camera.rotation);
  camera.origin[0] = 1.5f;
  camera.origin[1] = -2.0f;
  camera.origin[2] = 0.25f;
  camera.fx = camera.fy = 555.0f;
  camera.width = 5;
  camera.height = 3;
  camera.cx = 2.5f;
  camera.cy = 1.5f;
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, std::vector<nerfcl_camera>{camera}, "test.camera");
  RayBuffers rays = poisoned_rays(ctx, 1);
  rays_generate_range(ctx, cameras_dev, 0, 1 * 5 + 2, 1, rays);
  const std::vector<float> d = rays.directions.download(), o = rays.origins.download();
  // x = y = 0 exactly (col + 0.5 - cx = 0, 0 / fx = 0), so d = R (0, -0, -1) = -(third column of R) to the bit; the
  // 1e-7 margin is slack. The origin is copied: exact.
  for (int a = 0; a < 3; ++a) {
    CHECK(d[a] == Approx(-camera.rotation[3 * a + 2]).margin(1e-7));
    CHECK(o[a] == camera.origin[a]);
  }
  // An identity camera looks down world -z; the pixel left of centre goes to -x, the one above to +y.
  nerfcl_camera identity = camera;
  for (int i = 0; i < 9; ++i) identity.rotation[i] = (i % 4 == 0) ? 1.0f : 0.0f;
  DeviceBuffer<nerfcl_camera> identity_dev(ctx, std::vector<nerfcl_camera>{identity}, "test.identity");
  RayBuffers three = poisoned_rays(ctx, 3);
  rays_generate_range(ctx, identity_dev, 0, 1 * 5 + 1, 3, three);  // row 1, columns 1..3
  const std::vector<float> dd = three.directions.download();
  // Exact: products with 0 and 1 and sums with zeros are exact in any order, FMA or not.
  CHECK(dd[0] < 0.0f);
  CHECK(dd[3 * 1 + 0] == 0.0f);
  CHECK(dd[3 * 1 + 1] == 0.0f);
  CHECK(dd[3 * 1 + 2] == -1.0f);
  CHECK(dd[3 * 2 + 0] > 0.0f);
  RayBuffers above = poisoned_rays(ctx, 1);
  rays_generate_range(ctx, identity_dev, 0, 0 * 5 + 2, 1, above);  // row 0 is the top row
  CHECK(above.directions.download()[1] > 0.0f);
}

TEST_CASE("invalid pixels give NaN rays and undersized buffers are named", "[render][rays]") {
  Context& ctx = test_context();
  const std::vector<nerfcl_camera> cameras = random_cameras(2, 4, 4, 9);
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  DeviceBuffer<cl_uint> ids(ctx, std::vector<cl_uint>{31, 32, 0xFFFFFFFFu}, "test.pixel_ids");
  RayBuffers rays = poisoned_rays(ctx, 3);
  rays_generate(ctx, cameras_dev, ids, 3, rays);
  const std::vector<float> d = rays.directions.download();
  CHECK(std::isfinite(d[0]));
  CHECK(std::isnan(d[3]));
  CHECK(std::isnan(d[6]));
  RayBuffers range = poisoned_rays(ctx, 4);
  rays_generate_range(ctx, cameras_dev, 1, 14, 4, range);  // pixels 14, 15 valid; 16, 17 past the image
  const std::vector<float> rd = range.directions.download();
  CHECK(std::isfinite(rd[3]));
  CHECK(std::isnan(rd[6]));
  CHECK(std::isnan(rd[9]));
  RayBuffers small(ctx, 2, "test.small");
  CHECK_THROWS_WITH(rays_generate(ctx, cameras_dev, ids, 3, small), Catch::Contains("test.small.origins"));
  CHECK_THROWS_WITH(rays_generate(ctx, cameras_dev, ids, 4, rays), Catch::Contains("test.pixel_ids"));
  CHECK_THROWS_WITH(rays_generate_range(ctx, cameras_dev, 2, 0, 1, rays), Catch::Contains("test.cameras"));
}

TEST_CASE("rays of OpenCV-distorted cameras project back onto their pixel centres (double reference)",
          "[render][rays][distortion]") {
  // The reference does not invert the lens: it takes the kernel's ray, rotates it into the camera in
  // double, projects it and applies the FORWARD distortion (conventions.h), which must land on the pixel
  // centre the ray was made for. Tolerance: the kernel's Newton iterate stops at float rounding of the
  // residual, ~10 roundings of terms <= 1.5 in magnitude (<= 1e-6 in normalised units); the world rotation
  // and back adds ~6u (4e-7). The forward map's Jacobian is <= 1.6 here, so the landing point is within
  // 2.5e-6 normalised units: 2.5e-6 fx pixels (3e-4 px at fx = 120). Lenses: mild (the fox's), strong barrel
  // (k1 = -0.3 with a k2 that keeps it invertible over the image), pincushion with tangential terms.
  Context& ctx = test_context();
  const int width = 64, height = 48;
  struct Lens {
    float k1, k2, p1, p2;
  };
  const Lens lenses[] = {
      {0.0578f, -0.0805f, -0.00098f, 0.00016f}, {-0.3f, 0.08f, 0.0f, 0.0f}, {0.12f, 0.02f, 0.004f, -0.003f}};
  std::vector<nerfcl_camera> cameras = random_cameras(3, width, height, 23);
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    cameras[i].fx = 60.0f + 20.0f * i;  // wide fields of view: normalised radius up to ~0.6 at the corners
    cameras[i].fy = cameras[i].fx * 1.02f;
    cameras[i].k1 = lenses[i].k1;
    cameras[i].k2 = lenses[i].k2;
    cameras[i].p1 = lenses[i].p1;
    cameras[i].p2 = lenses[i].p2;
  }
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  const std::size_t n = static_cast<std::size_t>(width * height);
  for (cl_uint c = 0; c < cameras.size(); ++c) {
    INFO("camera " << c);
    const nerfcl_camera& cam = cameras[c];
    RayBuffers rays = poisoned_rays(ctx, n);
    rays_generate_range(ctx, cameras_dev, c, 0, n, rays);
    const std::vector<float> o = rays.origins.download(), d = rays.directions.download();
    const Distortion lens{cam.k1, cam.k2, cam.p1, cam.p2};
    double worst = 0, moved = 0;
    for (std::size_t p = 0; p < n; ++p) {
      INFO("pixel " << p);
      double cam_dir[3] = {0, 0, 0};  // R^T d
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) cam_dir[a] += double(cam.rotation[3 * b + a]) * d[3 * p + b];
      REQUIRE(std::isfinite(cam_dir[0] + cam_dir[1] + cam_dir[2]));
      REQUIRE(cam_dir[2] < 0);
      const double x = cam_dir[0] / -cam_dir[2], y_down = -cam_dir[1] / -cam_dir[2];
      const std::array<double, 2> xd = distort_normalized(x, y_down, lens);
      const double u = cam.fx * xd[0] + cam.cx, v = cam.fy * xd[1] + cam.cy;
      const double col = static_cast<double>(p % width) + 0.5, row = static_cast<double>(p / width) + 0.5;
      worst = std::max({worst, std::fabs(u - col), std::fabs(v - row)});
      // How far the lens moved this pixel's ray: the undistorted point against the pinhole one.
      moved = std::max(moved, std::fabs(cam.fx * x + cam.cx - col));
      for (int a = 0; a < 3; ++a) REQUIRE(o[3 * p + a] == cam.origin[a]);
    }
    CHECK(worst <= 2.5e-6 * cam.fx);
    CHECK(moved > 0.3);  // the lens matters at this field of view: a pinhole ray would miss by > 0.3 px
    CHECK(guard_damage(o, 3 * n) == 0);
  }
}

TEST_CASE("the lens check refuses a distortion the ray kernel cannot invert", "[render][rays][distortion]") {
  Intrinsics k;
  k.width = 64;
  k.height = 48;
  k.fx = k.fy = 30.0f;  // normalised corner radius ~1.3
  k.cx = 32;
  k.cy = 24;
  k.k1 = -0.3f;
  CHECK_NOTHROW(validate_distortion(Intrinsics{k.fx, k.fy, k.cx, k.cy, k.width, k.height, -0.05f, 0, 0, 0}, "v"));
  // r (1 - 0.3 r^2) folds at r = 1/sqrt(0.9) ~ 1.05, inside the image's corners.
  CHECK_THROWS_WITH(validate_distortion(k, "v"), Catch::Contains("cannot be inverted"));
  k.k1 = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(validate_distortion(k, "v"), Catch::Contains("not finite"));
}

TEST_CASE("rays_generate_subpixels puts one Philox point in each sub-pixel cell, on any batch split",
          "[render][rays][supersample]") {
  // Ray K q + i of pixel q goes through (col + (c_x + j_x) / s, row + (c_y + j_y) / s), cell i = (i mod s, i div s),
  // (j_x, j_y) = uniform01 of Philox (seed, SUBPIXEL, step, first_pixel + q, i): the reference computes it in
  // double. The float kernel rounds (c + j) / s (two operations) and the sum with col (< 38) by <= 3 * 2^-19 px,
  // under 1e-8 of a ray direction: check_ray's bound holds unchanged.
  Context& ctx = test_context();
  const int width = 37, height = 23;
  const std::vector<nerfcl_camera> cameras = random_cameras(4, width, height, 17);
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  const cl_uint seed = 4, step = 2001;
  for (cl_uint side : {2u, 3u, 4u}) {
    INFO("side " << side);
    // Oclgrind: fewer pixels (the mean check's sigma grows to <= 0.015 at 97 x 4 draws: bound 0.07 there).
    const std::size_t pixels = lane_size(777, 97), per_pixel = side * side, n = pixels * per_pixel,
                      split = pixels / 3;
    std::mt19937 gen(side);
    std::uniform_int_distribution<cl_uint> pick(0, 4 * width * height - 1);
    std::vector<cl_uint> ids(pixels);
    for (cl_uint& p : ids) p = pick(gen);
    DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.pixel_ids");
    RayBuffers whole = poisoned_rays(ctx, n);
    rays_generate_subpixels(ctx, cameras_dev, ids_dev, pixels, side, 0, seed, step, whole);
    const std::vector<float> o = whole.origins.download(), d = whole.directions.download();
    const std::vector<cl_uint> keys = whole.keys.download();
    std::vector<double> cell_mean(2, 0.0);
    for (std::size_t q = 0; q < pixels; ++q)
      for (cl_uint i = 0; i < per_pixel; ++i) {
        const std::size_t j = q * per_pixel + i;
        const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_SUBPIXEL, step, cl_uint(q), i, 0);
        const double jx = nerfcl_uniform01(bits.x), jy = nerfcl_uniform01(bits.y);
        const cl_uint image = ids[q] / (width * height), pixel = ids[q] % (width * height);
        const double col = pixel % width + ((i % side) + jx) / side, row = pixel / width + ((i / side) + jy) / side;
        double ro[3], rd[3];
        ref::camera_ray(cameras[image], row - 0.5, col - 0.5, ro, rd);  // camera_ray adds the centre's 0.5
        check_ray(o, d, j, ro, rd);
        REQUIRE(keys[j] == ids[q] * per_pixel + i);
        cell_mean[0] += jx / double(n);
        cell_mean[1] += jy / double(n);
      }
    // Within its cell each point is uniform: the mean offset of n >= 3108 draws is 0.5 within 4.4 sigma
    // (sigma = 0.289 / sqrt(n) <= 0.0052; 388 draws on Oclgrind: sigma 0.0147).
    const double bound = pixels == 777 ? 0.023 : 0.07;
    CHECK(std::fabs(cell_mean[0] - 0.5) < bound);
    CHECK(std::fabs(cell_mean[1] - 0.5) < bound);
    CHECK(guard_damage(o, 3 * n) == 0);
    CHECK(guard_damage(d, 3 * n) == 0);
    CHECK(guard_damage(keys, n) == 0);

    // A rank holding pixels [split, pixels) of the same step (first_pixel = split) draws the same rays, bit for bit.
    const std::vector<cl_uint> tail_ids(ids.begin() + split, ids.end());
    DeviceBuffer<cl_uint> tail_dev(ctx, tail_ids, "test.tail_ids");
    RayBuffers tail = poisoned_rays(ctx, n - split * per_pixel);
    rays_generate_subpixels(ctx, cameras_dev, tail_dev, pixels - split, side, cl_uint(split), seed, step, tail);
    const std::vector<float> td = tail.directions.download();
    REQUIRE(std::equal(td.begin(), td.begin() + 3 * (n - split * per_pixel), d.begin() + 3 * split * per_pixel));

    // Without jitter each ray passes through its cell's centre: bit for bit the ray rendering traces there
    // (rays_generate_range of that one pixel, the same float operations with offsets 0.5).
    RayBuffers centres = poisoned_rays(ctx, n);
    rays_generate_subpixels(ctx, cameras_dev, ids_dev, pixels, side, 0, seed, step, centres, false);
    const std::vector<float> co = centres.origins.download(), cd = centres.directions.download();
    CHECK(centres.keys.download() == keys);
    std::size_t mismatched = 0;
    for (std::size_t q = 0; q < pixels; q += 7) {
      const cl_uint image = ids[q] / (width * height), pixel = ids[q] % (width * height);
      RayBuffers rendered = poisoned_rays(ctx, per_pixel);
      rays_generate_range(ctx, cameras_dev, image, pixel, 1, rendered, side);
      const std::vector<float> ro = rendered.origins.download(), rd = rendered.directions.download();
      for (std::size_t e = 0; e < 3 * per_pixel; ++e)
        mismatched += ro[e] != co[3 * q * per_pixel + e] || rd[e] != cd[3 * q * per_pixel + e];
    }
    CHECK(mismatched == 0);
    CHECK(cd != d);  // and they are not the jittered rays
  }
  // Past the last image: NaN rays; a side outside 1..4 or short buffers are errors that name them.
  const std::vector<cl_uint> past = {4 * width * height};
  DeviceBuffer<cl_uint> past_dev(ctx, past, "test.past_ids");
  RayBuffers nan_rays = poisoned_rays(ctx, 4);
  rays_generate_subpixels(ctx, cameras_dev, past_dev, 1, 2, 0, seed, step, nan_rays);
  const std::vector<float> nan_d = nan_rays.directions.download();
  for (std::size_t e = 0; e < 3 * 4; ++e) CHECK(std::isnan(nan_d[e]));
  CHECK_THROWS_WITH(rays_generate_subpixels(ctx, cameras_dev, past_dev, 1, 5, 0, seed, step, nan_rays),
                    Catch::Contains("rays per pixel side"));
  RayBuffers short_rays(ctx, 3, "test");  // room for 3 rays, not the pixel's 4
  CHECK_THROWS_WITH(rays_generate_subpixels(ctx, cameras_dev, past_dev, 1, 2, 0, seed, step, short_rays),
                    Catch::Contains("test.origins"));
}

TEST_CASE("rays_generate_range with side s traces the centres of each pixel's s x s cells", "[render][rays][supersample]") {
  // Ray K q + i of pixel first + q: (col + (c_x + 0.5) / s, row + (c_y + 0.5) / s); keys K (camera W H + pixel) + i.
  // Side 1 is the pixel centre exactly (bit-identical to the one-ray rays: the same float operations).
  Context& ctx = test_context();
  const int width = 9, height = 7;
  const std::vector<nerfcl_camera> cameras = random_cameras(3, width, height, 19);
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  const cl_uint camera = 2, first = 5;
  const std::size_t pixels = width * height - first + 2;  // the last two pixels lie past the image
  for (cl_uint side : {1u, 2u, 3u}) {
    INFO("side " << side);
    const std::size_t per_pixel = side * side, n = pixels * per_pixel;
    RayBuffers rays = poisoned_rays(ctx, n);
    rays_generate_range(ctx, cameras_dev, camera, first, pixels, rays, side);
    const std::vector<float> o = rays.origins.download(), d = rays.directions.download();
    const std::vector<cl_uint> keys = rays.keys.download();
    for (std::size_t q = 0; q < pixels; ++q)
      for (cl_uint i = 0; i < per_pixel; ++i) {
        const std::size_t j = q * per_pixel + i;
        const cl_uint pixel = cl_uint(first + q);
        REQUIRE(keys[j] == (camera * width * height + pixel) * per_pixel + i);
        if (pixel >= cl_uint(width * height)) {
          for (int a = 0; a < 3; ++a) REQUIRE(std::isnan(d[3 * j + a]));
          continue;
        }
        const double col = pixel % width + ((i % side) + 0.5) / side, row = pixel / width + ((i / side) + 0.5) / side;
        double ro[3], rd[3];
        ref::camera_ray(cameras[camera], row - 0.5, col - 0.5, ro, rd);
        check_ray(o, d, j, ro, rd);
      }
    CHECK(guard_damage(d, 3 * n) == 0);
    CHECK(guard_damage(keys, n) == 0);
    if (side == 1) {  // the centre rays rays_generate makes of the same pixels (another kernel), bit for bit
      const std::size_t inside = width * height - first;
      std::vector<cl_uint> ids(inside);
      for (std::size_t q = 0; q < inside; ++q) ids[q] = cl_uint(camera * width * height + first + q);
      DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.pixel_ids");
      RayBuffers centre = poisoned_rays(ctx, inside);
      rays_generate(ctx, cameras_dev, ids_dev, inside, centre);
      const std::vector<float> cd = centre.directions.download();
      REQUIRE(same_bits(cd.data(), d.data(), 3 * inside));
    }
  }
}
