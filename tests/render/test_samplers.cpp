// layout_dense, samples_stratified and samples_points against double-precision references.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/render/samplers.h"
#include "nerfcl/shared/philox.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

RayBuffers random_rays(Context& ctx, std::size_t n, std::uint32_t seed) {
  const std::vector<float> o = random_floats(3 * n, -2.0f, 2.0f, seed);
  const std::vector<float> d = random_floats(3 * n, -1.5f, 1.5f, seed + 1);
  std::vector<cl_uint> keys(n);
  for (std::size_t i = 0; i < n; ++i) keys[i] = static_cast<cl_uint>(1000003u * i + seed);
  RayBuffers rays;
  rays.origins = DeviceBuffer<float>(ctx, o, "test.origins");
  rays.directions = DeviceBuffer<float>(ctx, d, "test.directions");
  rays.keys = DeviceBuffer<cl_uint>(ctx, keys, "test.keys");
  return rays;
}

// Reference depth of sample k: bin k of n over [near, far] at position u inside the bin.
double reference_depth(double near, double far, std::size_t k, std::size_t n, double u) {
  return near + (k + u) * (far - near) / n;
}

}  // namespace

TEST_CASE("layout_dense gives offset r*n and count n", "[render][samplers]") {
  Context& ctx = test_context();
  for (std::size_t rays : {std::size_t(1), std::size_t(300)}) {
    SampleLayout layout;
    layout.ray_offset = poisoned_uints(ctx, rays, "test.offset");
    layout.ray_count = poisoned_uints(ctx, rays, "test.count");
    layout_dense(ctx, rays, 192, layout);
    const std::vector<cl_uint> off = layout.ray_offset.download(), cnt = layout.ray_count.download();
    for (std::size_t r = 0; r < rays; ++r) {
      REQUIRE(off[r] == 192 * r);
      REQUIRE(cnt[r] == 192);
    }
    CHECK(guard_damage(off, rays) == 0);
    CHECK(guard_damage(cnt, rays) == 0);
  }
  SampleLayout small(ctx, 3, "test.small");
  CHECK_THROWS_WITH(layout_dense(ctx, 4, 8, small), Catch::Contains("test.small.ray_offset"));
}

TEST_CASE("samples_stratified puts one depth per bin: midpoints, or jittered by the ray's Philox key",
          "[render][samplers]") {
  Context& ctx = test_context();
  const float near = 2.0f, far = 6.0f;
  const RandomKey key{77, 12};
  for (std::size_t rays : {std::size_t(1), std::size_t(65), std::size_t(513)}) {
    for (std::size_t n : {std::size_t(1), std::size_t(64), std::size_t(193)}) {
      for (bool jitter : {false, true}) {
        INFO("rays " << rays << " n " << n << " jitter " << jitter);
        RayBuffers r = random_rays(ctx, rays, 3);
        const std::vector<cl_uint> keys = r.keys.download();
        DeviceBuffer<float> t = poisoned_floats(ctx, rays * n, "test.t");
        samples_stratified(ctx, r, rays, n, near, far, jitter, key, t);
        const std::vector<float> got = t.download();
        for (std::size_t ray = 0; ray < rays; ++ray) {
          for (std::size_t k = 0; k < n; ++k) {
            const double u = jitter ? nerfcl_uniform01(nerfcl_random4(key.seed, NERFCL_STREAM_STRATIFIED, key.step,
                                                                      keys[ray], static_cast<cl_uint>(k), 0)
                                                           .x)
                                    : 0.5;
            const double want = reference_depth(near, far, k, n, u);
            const float value = got[ray * n + k];
            // fp32 near + (far - near) ((k + u) / n), t <= 6: k + u rounds by <= 7.6e-6 (k < 193; 1.6e-7 in t), the
            // 2.5-ulp division by 6e-7 in t, the add by 0.5 ulp of 6 (2.4e-7); far - near = 4 and x 4 are exact: 1e-6.
            REQUIRE(std::fabs(value - want) <= 2e-6);
            REQUIRE(value >= near + (far - near) * double(k) / n - 2e-6);
            REQUIRE(value <= near + (far - near) * double(k + 1) / n + 2e-6);
            REQUIRE(value >= near);  // the kernel clamps to [near, far] by comparison: exact
            REQUIRE(value <= far);
            // Neighbours lie in adjacent bins; swapping needs u_k and u_{k+1} within ulps of their shared edge.
            if (k > 0) REQUIRE(value >= got[ray * n + k - 1]);
          }
        }
        CHECK(guard_damage(got, rays * n) == 0);
      }
    }
  }
  RayBuffers r = random_rays(ctx, 2, 1);
  DeviceBuffer<float> t(ctx, 8, "test.short_t");
  CHECK_THROWS_WITH(samples_stratified(ctx, r, 2, 5, near, far, false, key, t), Catch::Contains("test.short_t"));
  CHECK_THROWS_WITH(samples_stratified(ctx, r, 2, 4, far, near, false, key, t), Catch::Contains("near <= far"));
}

TEST_CASE("samples_stratified with per-ray bounds", "[render][samplers]") {
  Context& ctx = test_context();
  const std::size_t rays = 70, n = 33;
  RayBuffers r = random_rays(ctx, rays, 8);
  std::vector<float> near = random_floats(rays, 0.0f, 3.0f, 21), far = random_floats(rays, 0.0f, 6.0f, 22);
  near[0] = far[0] = 1.25f;  // empty interval
  far[1] = near[1] - 1.0f;   // inverted interval acts as empty
  DeviceBuffer<float> near_dev(ctx, near, "test.near"), far_dev(ctx, far, "test.far");
  DeviceBuffer<float> t = poisoned_floats(ctx, rays * n, "test.t");
  samples_stratified(ctx, r, rays, n, near_dev, far_dev, false, RandomKey{}, t);
  const std::vector<float> got = t.download();
  for (std::size_t ray = 0; ray < rays; ++ray) {
    const double lo = near[ray], hi = std::max(far[ray], near[ray]);
    for (std::size_t k = 0; k < n; ++k) {
      INFO("ray " << ray << " k " << k);
      // As above with far - near <= 6 rounded too (2.4e-7) and a rounded product (2.4e-7): <= 1.6e-6.
      REQUIRE(std::fabs(got[ray * n + k] - reference_depth(lo, hi, k, n, 0.5)) <= 2e-6);
    }
  }
  // Exact: far - near = 0, so t = near + 0 * q = near (with or without FMA).
  CHECK(got[0] == 1.25f);
  CHECK(got[n] == near[1]);
  CHECK(guard_damage(got, rays * n) == 0);
}

TEST_CASE("samples_points gives o + t d, unit view directions and deltas on packed layouts", "[render][samplers]") {
  Context& ctx = test_context();
  for (std::size_t rays : {std::size_t(1), std::size_t(67), std::size_t(400)}) {
    INFO("rays " << rays);
    std::mt19937 gen(static_cast<std::uint32_t>(rays));
    std::uniform_int_distribution<cl_uint> count_dist(0, 40), gap_dist(0, 3);
    std::vector<cl_uint> offset(rays), count(rays);
    cl_uint total = 0;
    for (std::size_t r = 0; r < rays; ++r) {
      total += gap_dist(gen);  // skipped samples between rays must stay untouched
      offset[r] = total;
      count[r] = rays == 1 ? 40 : count_dist(gen);
      total += count[r];
    }
    std::vector<float> t(total, kPoison);
    std::uniform_real_distribution<float> step(0.0f, 0.2f);
    for (std::size_t r = 0; r < rays; ++r) {
      float depth = 2.0f;
      for (cl_uint i = 0; i < count[r]; ++i) t[offset[r] + i] = depth += step(gen);
    }
    RayBuffers rr = random_rays(ctx, rays, 40);
    if (rays > 1) rr.directions.upload(std::vector<float>{0, 0, 0}, 3);  // ray 1: zero direction
    const std::vector<float> o = rr.origins.download(), d = rr.directions.download();
    SampleLayout layout;
    layout.ray_offset = DeviceBuffer<cl_uint>(ctx, offset, "test.offset");
    layout.ray_count = DeviceBuffer<cl_uint>(ctx, count, "test.count");
    DeviceBuffer<float> t_dev(ctx, t, "test.t");
    DeviceBuffer<float> points = poisoned_floats(ctx, 3 * total, "test.points");
    DeviceBuffer<float> dirs = poisoned_floats(ctx, 3 * total, "test.dirs");
    DeviceBuffer<float> delta = poisoned_floats(ctx, total, "test.delta");
    samples_points(ctx, rr, layout, rays, t_dev, points, dirs, delta);
    const std::vector<float> p = points.download(), v = dirs.download(), dl = delta.download();
    std::vector<char> owned(total, 0);
    for (std::size_t r = 0; r < rays; ++r) {
      const double dx = d[3 * r], dy = d[3 * r + 1], dz = d[3 * r + 2];
      const double norm = std::sqrt(dx * dx + dy * dy + dz * dz);
      for (cl_uint i = 0; i < count[r]; ++i) {
        const std::size_t s = offset[r] + i;
        owned[s] = 1;
        INFO("ray " << r << " sample " << i);
        for (int a = 0; a < 3; ++a) {
          const double want = o[3 * r + a] + double(t[s]) * d[3 * r + a];
          // o + t d, |t d| <= 15: two roundings (one if contracted), <= 2u (|o| + |t d|) = 1.2e-7 (|o| + |t d|).
          REQUIRE(std::fabs(p[3 * s + a] - want) <=
                  1e-6 * (std::fabs(o[3 * r + a]) + std::fabs(t[s] * d[3 * r + a])) + 1e-7);
          const double unit = norm > 0 ? d[3 * r + a] / norm : 0.0;
          // d * (1 / |d|): sqrt 3 ulp, the 2.5-ulp division, squares, adds and the product: <= 13.5 u = 8e-7.
          REQUIRE(std::fabs(v[3 * s + a] - unit) <= 1e-6);
        }
        const double want_delta = i + 1 < count[r] ? (double(t[s + 1]) - t[s]) * norm : 1e10 * norm;
        // t[s + 1] - t[s] is exact (Sterbenz: t >= 2, steps <= 0.2), 1e10 is a float; times |d| (<= 7.5 u) and the
        // product's rounding: <= 8.5 u = 5e-7. 1e-7 absolute for zero steps and |d| = 0.
        REQUIRE(std::fabs(dl[s] - want_delta) <= 1e-6 * want_delta + 1e-7);
      }
    }
    for (std::size_t s = 0; s < total; ++s) {
      if (owned[s]) continue;
      REQUIRE(dl[s] == kPoison);  // gap samples are never written: exact
      REQUIRE(p[3 * s] == kPoison);
    }
    CHECK(guard_damage(p, 3 * total) == 0);
    CHECK(guard_damage(v, 3 * total) == 0);
    CHECK(guard_damage(dl, total) == 0);
  }
}

TEST_CASE("samples_view_dirs writes each sample its ray's unit direction and nothing else", "[render][samplers]") {
  Context& ctx = test_context();
  const std::size_t rays = 150;
  std::mt19937 gen(31);
  std::uniform_int_distribution<cl_uint> count_dist(0, 12), gap_dist(0, 2);
  std::vector<cl_uint> offset(rays), count(rays);
  cl_uint total = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    total += gap_dist(gen);  // samples between rays must stay poisoned
    offset[r] = total;
    count[r] = count_dist(gen);
    total += count[r];
  }
  RayBuffers rr = random_rays(ctx, rays, 41);
  rr.directions.upload(std::vector<float>{0, 0, 0}, 3);  // ray 1: zero direction -> zero view direction
  const std::vector<float> d = rr.directions.download();
  SampleLayout layout;
  layout.ray_offset = DeviceBuffer<cl_uint>(ctx, offset, "test.offset");
  layout.ray_count = DeviceBuffer<cl_uint>(ctx, count, "test.count");
  DeviceBuffer<float> dirs = poisoned_floats(ctx, 3 * total, "test.dirs");
  samples_view_dirs(ctx, rr.directions, layout, rays, dirs);
  const std::vector<float> v = dirs.download();
  std::vector<char> owned(total, 0);
  for (std::size_t r = 0; r < rays; ++r) {
    const double norm = std::sqrt(double(d[3 * r]) * d[3 * r] + double(d[3 * r + 1]) * d[3 * r + 1] +
                                  double(d[3 * r + 2]) * d[3 * r + 2]);
    for (cl_uint i = 0; i < count[r]; ++i) {
      const std::size_t s = offset[r] + i;
      owned[s] = 1;
      for (int a = 0; a < 3; ++a) {
        INFO("ray " << r << " sample " << i << " axis " << a);
        // As samples_points: <= 13.5 u of rounding in d / |d|, 8e-7.
        REQUIRE(std::fabs(v[3 * s + a] - (norm > 0 ? d[3 * r + a] / norm : 0.0)) <= 1e-6);
      }
    }
  }
  for (std::size_t s = 0; s < total; ++s)
    if (!owned[s]) REQUIRE(v[3 * s] == kPoison);
  CHECK(guard_damage(v, 3 * total) == 0);
}
