// The contracted march (kernels/render/march.cl with kernels/common/contraction.cl) against a double
// reference written from mip-NeRF 360's map: on a full grid every candidate of the recurrence
// t_{k+1} = t_k + dt_min max(1, r(t_k)^2) from near to far, each point contract((o + t d - centre) unit);
// on sparse grids exactly the full march's candidates whose contracted point is occupied (straight jumps
// inside the inner cube, one-by-one steps beyond). Also the contracted grid's per-cell weight and the
// frame rule of render/contraction.h.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <optional>
#include <random>

#include "nerfcl/render/contraction.h"
#include "nerfcl/render/grid_visibility.h"
#include "nerfcl/render/ray_march.h"
#include "nerfcl/shared/philox.h"
#include "render/packed_samples_util.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

constexpr double kU = 1.0 / (1 << 24);  // unit roundoff of fp32

struct Rays {
  std::vector<float> o, d;
  std::vector<cl_uint> keys;
  std::size_t size() const { return keys.size(); }
};

// Origins inside the inner cube (where a capture's cameras are) and, for every fourth ray, far out in the
// shell flying inwards through it; random directions with |d| in [0.5, 1.5]; plus an axis-parallel ray and
// a NaN origin at the end.
Rays random_rays(std::size_t n, const ContractionFrame& frame, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> unit(-1.0, 1.0), scale(0.5, 1.5);
  Rays rays;
  const double half = 1.0 / frame.unit;
  for (std::size_t i = 0; i < n; ++i) {
    double o[3], d[3], norm = 0;
    for (double& v : d) {
      v = normal(gen);
      norm += v * v;
    }
    for (int a = 0; a < 3; ++a) d[a] /= std::sqrt(norm);
    if (i % 4 == 3) {  // every fourth ray starts 3 to 8 half widths out and flies through the inner cube
      const double distance = 3 + 5 * (0.5 + 0.5 * unit(gen));
      for (int a = 0; a < 3; ++a) o[a] = frame.centre[a] + half * (0.5 * unit(gen) - distance * d[a]);
    } else {
      for (int a = 0; a < 3; ++a) o[a] = frame.centre[a] + 0.95 * half * unit(gen);
    }
    const double s = scale(gen);
    for (int a = 0; a < 3; ++a) {
      rays.o.push_back(static_cast<float>(o[a]));
      rays.d.push_back(static_cast<float>(d[a] * s));
    }
    rays.keys.push_back(static_cast<cl_uint>(104729u * i + seed));
  }
  const float tail[2][6] = {{0.1f, 0.2f, 0.3f, 0.0f, 0.0f, -1.0f}, {NAN, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f}};
  for (int k = 0; k < 2; ++k) {
    rays.o.insert(rays.o.end(), tail[k], tail[k] + 3);
    rays.d.insert(rays.d.end(), tail[k] + 3, tail[k] + 6);
    rays.keys.push_back(static_cast<cl_uint>(7 + k));
  }
  return rays;
}

// The reference map: y = (o + t d - centre) unit, r = |y|_inf, contract(y) = (2 - 1/r) y / r beyond r = 1.
struct RefPoint {
  double y[3], c[3], r, spread;  // spread = max_a (|o_a - centre_a| + |t d_a|) unit, for the error bounds
};
RefPoint ref_point(const ContractionFrame& f, const float* o, const float* d, double t) {
  RefPoint p{};
  p.r = p.spread = 0;
  for (int a = 0; a < 3; ++a) {
    p.y[a] = (double(o[a]) - f.centre[a] + t * d[a]) * f.unit;
    p.r = std::max(p.r, std::fabs(p.y[a]));
    p.spread = std::max(p.spread, (std::fabs(double(o[a]) - f.centre[a]) + std::fabs(t * d[a])) * f.unit);
  }
  const double factor = p.r <= 1 ? 1 : (2 - 1 / p.r) / p.r;
  for (int a = 0; a < 3; ++a) p.c[a] = factor * p.y[a];
  return p;
}
// The contracted march's step at depth t.
double ref_dt(const ContractionFrame& f, const float* o, const float* d, double t, double dt_min) {
  const double r = ref_point(f, o, d, t).r;
  return dt_min * std::max(1.0, r * r);
}

// Occupancy of contracted point c: 1, 0, or -1 when it changes within 1e-3 cells of c (the kernel's
// point is within ~2e-6 contracted units of the reference, point_tolerance, = 2e-5 cells at 8 cells a unit).
int ref_occupied(const std::vector<cl_uchar>& occupied, int res, const double c[3]) {
  int lo_cell[3], hi_cell[3];
  for (int a = 0; a < 3; ++a) {
    const double u = (c[a] + kContractedHalfWidth) * res / (2 * kContractedHalfWidth);
    lo_cell[a] = std::clamp(int(std::floor(u - 1e-3)), 0, res - 1);
    hi_cell[a] = std::clamp(int(std::floor(u + 1e-3)), 0, res - 1);
  }
  int seen = -2;
  for (int z = lo_cell[2]; z <= hi_cell[2]; ++z)
    for (int y = lo_cell[1]; y <= hi_cell[1]; ++y)
      for (int x = lo_cell[0]; x <= hi_cell[0]; ++x) {
        const int v = occupied[x + std::size_t(res) * (y + std::size_t(res) * z)] != 0;
        if (seen == -2) seen = v;
        if (seen != v) return -1;
      }
  return seen;
}

// Bound on |kernel point - reference point| (contracted units). The kernel's fp32 y = (o - centre) unit +
// t (d unit) rounds the subtraction, two products and the sum: <= 4u spread + u |y| per axis (one less
// when contracted to an FMA). The factor f = (2r - 1) / r^2 has |f| <= min(1, 2/r) and
// |df/dr| = 2 (r - 1) / r^3 <= 2 / r^2, so an error e in y moves f y by <= (min(1, 2/r) + 2/r) e, and f's own three
// roundings add 3u |f y| <= 6u.
double point_tolerance(const RefPoint& p) {
  const double e = 4 * kU * p.spread + kU * p.r;
  return (std::min(1.0, 2 / std::max(p.r, 1.0)) + 2 / std::max(p.r, 1.0)) * e + 8 * kU + 1e-7;
}

// Relative error bound of the kernel's contracted step at a point (see the march test).
double step_error(const RefPoint& p) { return 2 * (4 * kU * p.spread + kU * p.r) / std::max(p.r, 1.0) + 2 * kU; }

const Aabb kContractedBox{{-2, -2, -2}, {2, 2, 2}};

}  // namespace

TEST_CASE("contracted ray_march against a double reference of mip-NeRF 360's map", "[occupancy][march][contract]") {
  Context& ctx = test_context();
  ContractionFrame frame;
  frame.centre = {0.3f, -0.2f, 0.5f};
  frame.unit = 0.4f;                 // inner cube: centre +- 2.5
  const int res = GENERATE(32, 24);  // 32: the inner cube's faces on cell and block faces; 24: they cut blocks
  INFO("resolution " << res);
  OccupancyGrid grid(ctx, kContractedBox, res);
  grid.fill_occupancy(true);
  const Rays host = random_rays(200, frame, 4242);
  const std::size_t rays = host.size();
  RayBuffers dev;
  dev.origins = DeviceBuffer<float>(ctx, host.o, "test.origins");
  dev.directions = DeviceBuffer<float>(ctx, host.d, "test.directions");
  dev.keys = DeviceBuffer<cl_uint>(ctx, host.keys, "test.keys");
  const float near = 0.05f, far = kContractedFar / frame.unit;
  DeviceBuffer<float> t_near(ctx, std::vector<float>(rays, near), "test.t_near");
  DeviceBuffer<float> t_far(ctx, std::vector<float>(rays, far), "test.t_far");
  MarchParams params;
  params.dt_min = 4 * std::sqrt(3.0f) / 64 / frame.unit;  // the contracted diagonal / 64, in world units
  params.jitter = true;
  params.key = RandomKey{3, 9};
  params.contraction = frame;
  const std::size_t capacity = rays * 400;
  PackedSamples full = poisoned_packed(ctx, rays, capacity);
  ray_march(ctx, dev, rays, t_near, t_far, grid, params, full);
  REQUIRE(full.samples == full.requested);
  const HostPacked f(full);
  CHECK(guard_damage(f.t, full.samples) == 0);
  CHECK(guard_damage(f.points, 3 * full.samples) == 0);
  std::size_t outer = 0, reached = 0, marched = 0, next = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    REQUIRE(f.offset[r] == next);
    next += f.count[r];
    const float* o = &host.o[3 * r];
    const float* d = &host.d[3 * r];
    if (!std::isfinite(o[0])) {  // the NaN ray: one NaN sample, so the loss shows it
      REQUIRE(f.count[r] == 1);
      CHECK(std::isnan(f.t[f.offset[r]]));
      CHECK(std::isnan(f.points[3 * f.offset[r]]));
      continue;
    }
    const double u = nerfcl_uniform01(nerfcl_random4(3, NERFCL_STREAM_STRATIFIED, 9, host.keys[r], 0, 1).x);
    const double norm = std::sqrt(double(d[0]) * d[0] + double(d[1]) * d[1] + double(d[2]) * d[2]);
    // The double recurrence alone, for the count: it drifts from the kernel's fp32 one by < 1e-5 of a step.
    std::size_t ref_count = 0;
    for (double t = near + u * ref_dt(frame, o, d, near, params.dt_min); t < far && ref_count < 100000;
         t += ref_dt(frame, o, d, t, params.dt_min))
      ++ref_count;
    REQUIRE(std::fabs(double(f.count[r]) - double(ref_count)) <= 1);
    const auto p_at = [&](double t) { return ref_point(frame, o, d, t); };
    for (cl_uint i = 0; i < f.count[r]; ++i) {
      const std::size_t s = f.offset[r] + i;
      INFO("sample " << i << " t " << f.t[s]);
      REQUIRE(f.ray[s] == r);
      const double t = f.t[s];
      const double before = i == 0 ? near : f.t[s - 1];
      const double step = ref_dt(frame, o, d, before, params.dt_min);
      const double expected = i == 0 ? near + u * step : before + step;
      // dt = dt_min max(1, r^2): r from the fp32 y, off by <= 4u spread + u r (point_tolerance), so r^2 by a
      // relative 2 (4u spread + u r) / r (where r <= 1 only if r crosses 1, by less), the product one u more;
      // the sum t + dt rounds by u |t|.
      REQUIRE(std::fabs(t - expected) <= step_error(ref_point(frame, o, d, before)) * step + kU * std::fabs(t) + 1e-7);
      REQUIRE(t < far);
      const double dt_here = ref_dt(frame, o, d, t, params.dt_min);
      // delta = dt |d|: dt's bound, |d| in fp32 (7.5u), the product (u).
      REQUIRE(std::fabs(f.delta[s] - dt_here * norm) <= (step_error(p_at(t)) + 8.5 * kU) * dt_here * norm);
      const RefPoint p = p_at(t);
      for (int a = 0; a < 3; ++a) {
        REQUIRE(std::fabs(f.points[3 * s + a] - p.c[a]) <= point_tolerance(p));
        REQUIRE(std::fabs(f.points[3 * s + a]) < 2.0f);               // all of space lands inside the contracted cube
        REQUIRE(std::fabs(f.dirs[3 * s + a] - d[a] / norm) <= 1e-6);  // world view directions
      }
      outer += p.r > 1;
    }
    if (f.count[r] > 0) {  // the march ran to far
      const double last = f.t[f.offset[r] + f.count[r] - 1];
      REQUIRE(last + ref_dt(frame, o, d, last, params.dt_min) >= far * (1 - 1e-5));
      ++marched;
      reached += ref_point(frame, o, d, last).r > 5;  // contracted radius > 1.8
    }
  }
  REQUIRE(next == full.samples);
  CHECK(outer > full.samples / 4);    // the scenario reaches the shell ...
  CHECK(reached > 9 * marched / 10);  // ... and the far end of it
  CHECK(full.samples < rays * 150);   // steps growing as r^2: ~37 across the inner cube, ~37 for the shell

  // Sparse grids: exactly the full march's candidates whose contracted point is occupied. Both marches step
  // t + dt(t) through every candidate with the same fp32 operations, so their t's agree bit for bit.
  for (const double p_occupied : {0.3, 0.02}) {
    std::mt19937 gen(99);
    std::vector<std::uint8_t> occupancy(std::size_t(res) * res * res);
    for (auto& v : occupancy) v = std::uniform_real_distribution<double>(0, 1)(gen) < p_occupied;
    // Empty blocks inside and outside the inner cube, so both kinds of skipping are exercised.
    for (int z = 0; z < res; ++z)
      for (int y = 0; y < res; ++y)
        for (int x = 0; x < res; ++x)
          if ((x / 8 + y / 8 + z / 8) % 2 == 0) occupancy[x + std::size_t(res) * (y + std::size_t(res) * z)] = 0;
    grid.set_occupancy(occupancy);
    const std::vector<cl_uchar> occupied = grid.occupancy().download();
    PackedSamples sparse = poisoned_packed(ctx, rays, capacity);
    ray_march(ctx, dev, rays, t_near, t_far, grid, params, sparse);
    const HostPacked h(sparse);
    std::size_t emitted = 0, ambiguous = 0;
    for (std::size_t r = 0; r + 1 < rays; ++r) {
      INFO("ray " << r << " occupancy " << p_occupied);
      cl_uint j = 0;
      for (cl_uint i = 0; i < f.count[r]; ++i) {
        const std::size_t s = f.offset[r] + i;
        const RefPoint p = ref_point(frame, &host.o[3 * r], &host.d[3 * r], f.t[s]);
        const int status = ref_occupied(occupied, res, p.c);
        const bool taken = j < h.count[r] && h.t[h.offset[r] + j] == f.t[s];
        if (status == 1) REQUIRE(taken);
        if (status == 0) REQUIRE_FALSE(taken);
        ambiguous += status == -1;
        if (taken) {
          REQUIRE(h.delta[h.offset[r] + j] == f.delta[s]);
          REQUIRE(same_bits(&h.points[3 * (h.offset[r] + j)], &f.points[3 * s], 3));
          ++j;
        }
      }
      REQUIRE(j == h.count[r]);
      emitted += j;
    }
    CHECK(emitted > 0);
    CHECK(ambiguous <= full.samples / 100 + 5);  // rare, so the test keeps its teeth
  }
}

TEST_CASE("a contracted occupancy grid weighs each cell's density by the march's step there", "[occupancy][contract]") {
  Context& ctx = test_context();
  OccupancyConfig config;
  config.resolution = 16;
  config.contracted = true;
  config.warmup_steps = 0;
  config.occupied_during_warmup = false;
  config.step_size = 0.1f;
  config.opacity_threshold = 0.01f;
  OccupancyGrid grid(ctx, kContractedBox, config);
  const float raw = 0.05f;  // relu(0.05) = 0.05 everywhere
  grid.update_cells(
      100, [raw](const DeviceBuffer<float>&, std::size_t n, DeviceBuffer<float>& out) { out.fill(raw, 0, n); }, true);
  const std::vector<float> density = grid.density().download();
  const std::vector<cl_uchar> occupied = grid.occupancy().download();
  const double threshold = -std::log1p(-0.01) / 0.1;  // 0.1005
  std::size_t weighted = 0;
  for (std::size_t c = 0; c < density.size(); ++c) {
    const std::size_t index[3] = {c % 16, (c / 16) % 16, c / 256};
    double rho = 0;
    for (int a = 0; a < 3; ++a) rho = std::max(rho, std::fabs(-2 + (index[a] + 0.5) * 0.25));
    const double r = rho <= 1 ? 1 : 1 / (2 - rho), weight = std::max(1.0, r * r);
    INFO("cell " << c << " rho " << rho);
    // rho from fp32 lo + (i + 0.5) size (exact here: multiples of 1/8); 2 - rho exact; 1 / (2 - rho) and r^2
    // and sigma w round 4 times: 4u relative.
    REQUIRE(std::fabs(density[c] - raw * weight) <= 3e-7 * raw * weight);
    REQUIRE(occupied[c] == (raw * weight > threshold ? 1 : 0));
    weighted += weight > 1;
  }
  CHECK(weighted > 0);
}

TEST_CASE("the contraction frame: the training cameras' widest offset from the centre times the camera scale",
          "[occupancy][contract]") {
  Scene scene;
  const double centres[4][3] = {{1, 0, 0}, {-1, 2, 0}, {0, 0, 3}, {0, -2, -3}};
  for (const auto& c : centres) {
    View view;
    view.camera_to_world = {1, 0, 0, float(c[0]), 0, 1, 0, float(c[1]), 0, 0, 1, float(c[2]), 0, 0, 0, 1};
    scene.train.push_back(view);
  }
  View held_out;  // far away, and not a training view: ignored
  held_out.camera_to_world = {1, 0, 0, 100, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  scene.test.push_back(held_out);
  const ContractionFrame frame = contraction_frame_around(scene, {0, 0, 0}, 1.1f);
  CHECK(frame.centre == std::array<float, 3>{0, 0, 0});
  CHECK(frame.unit == Approx(1.0 / (3.0 * 1.1)).epsilon(1e-6));
  // About another centre: the widest offset is |-3 - 1| = 4 (the fourth camera's z).
  const ContractionFrame shifted = contraction_frame_around(scene, {0.5f, 0, 1}, 0.4f);
  CHECK(shifted.centre == std::array<float, 3>{0.5f, 0, 1});
  CHECK(shifted.unit == Approx(1.0 / (4.0 * 0.4)).epsilon(1e-6));
  // Every camera on the centre: the scene box's half width (here the frustum hull of the four views).
  Scene one;
  one.near_plane = 1, one.far_plane = 2;
  one.train = {scene.train[0], scene.train[0]};
  one.train[0].intrinsics = one.train[1].intrinsics = {100, 100, 50, 50, 100, 100};
  const ContractionFrame fallback = contraction_frame_around(one, {1, 0, 0}, 0.4f);
  CHECK(fallback.unit > 0);
  CHECK(std::isfinite(fallback.unit));
  CHECK_THROWS_WITH(contraction_frame_around(scene, {0, 0, 0}, 0.0f), Catch::Contains("camera scale must be > 0"));
  CHECK_THROWS_WITH(contraction_frame_around(scene, {0, 0, 0}, NAN), Catch::Contains("camera scale must be > 0"));
  const ContractionFrame back = ContractionFrame::from_values(frame.to_values());
  CHECK(back.centre == frame.centre);
  CHECK(back.unit == frame.unit);
  CHECK_THROWS_WITH(ContractionFrame::from_values({0, 0, 0, 0}), Catch::Contains("unit must be > 0"));
  CHECK_THROWS_WITH(ContractionFrame::from_values({0, 0, 1}), Catch::Contains("4 values"));
}

TEST_CASE("cells no training camera sees stay empty (world and contracted grids)", "[occupancy][contract]") {
  // One camera inside the grid, looking down -z from (0, 0, 1): 100 x 100 pixels, f = 50, so with the
  // 5% margin it sees the cone |x|, |y| <= 1.1 depth, depth = 1 - z > near.
  View camera;
  camera.camera_to_world = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 1, 0, 0, 0, 1};
  camera.intrinsics = {50, 50, 50, 50, 100, 100};
  const double near = 0.1;
  const auto in_cone = [&](double x, double y, double z) {
    const double depth = 1 - z;
    return depth > near && std::fabs(x) <= 1.1 * depth && std::fabs(y) <= 1.1 * depth;
  };
  const int res = 8;
  for (const bool contracted : {false, true}) {
    INFO("contracted " << contracted);
    const Aabb box = contracted ? kContractedBox : Aabb{{-2, -2, -2}, {2, 2, 2}};
    std::optional<ContractionFrame> frame;
    if (contracted) frame = ContractionFrame{{0, 0, 0}, 1};
    const std::vector<std::uint8_t> seen = cells_seen({camera}, box, res, float(near), frame);
    REQUIRE(seen.size() == std::size_t(res * res * res));
    std::size_t count = 0;
    for (int k = 0; k < res; ++k)
      for (int j = 0; j < res; ++j)
        for (int i = 0; i < res; ++i) {
          // The rule from its statement: a corner or the centre in the cone, points back in world units.
          bool expected = false;
          for (int c = 0; c < 9 && !expected; ++c) {
            const double f[3] = {c < 8 ? double(c & 1) : 0.5, c < 8 ? double((c >> 1) & 1) : 0.5,
                                 c < 8 ? double(c >> 2) : 0.5};
            const int index[3] = {i, j, k};
            double p[3], rho = 0;
            for (int a = 0; a < 3; ++a) {
              p[a] = -2 + 0.5 * (index[a] + f[a]);
              rho = std::max(rho, std::fabs(p[a]));
            }
            if (contracted && rho > 1) {
              const double r = 1 / (2 - std::min(rho, 2 - 1e-4));
              for (double& v : p) v *= r / rho;
            }
            expected = in_cone(p[0], p[1], p[2]);
          }
          INFO("cell " << i << " " << j << " " << k);
          REQUIRE(seen[i + res * (j + res * k)] == (expected ? 1 : 0));
          count += expected;
        }
    CHECK(count > 0);
    CHECK(count < seen.size() * 3 / 4);  // not the cells behind the camera (z > 1) nor those beside its cone
  }

  // The grid keeps unseen cells empty through updates, however dense the network is there.
  Context& ctx = test_context();
  OccupancyConfig config;
  config.resolution = res;
  config.warmup_steps = 0;
  config.occupied_during_warmup = false;
  OccupancyGrid grid(ctx, kContractedBox, config);
  const std::vector<std::uint8_t> seen = cells_seen({camera}, kContractedBox, res, float(near), ContractionFrame{});
  grid.set_seen(seen);
  std::vector<cl_uchar> occupied = grid.occupancy().download();
  for (std::size_t c = 0; c < seen.size(); ++c) REQUIRE(occupied[c] == seen[c]);  // applied at once
  grid.update_cells(
      8, [](const DeviceBuffer<float>&, std::size_t n, DeviceBuffer<float>& out) { out.fill(1e6f, 0, n); }, true);
  occupied = grid.occupancy().download();
  for (std::size_t c = 0; c < seen.size(); ++c) REQUIRE(occupied[c] == seen[c]);
}
