// rays_clip_box and ray_march (kernels/render/march.cl) against double-precision host references: box
// clipping, candidates in occupied cells only (constant step and cone), the dense stratified path on a
// full grid, truncation. samples_compact_visible is tested in test_occupancy.cpp.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include "nerfcl/render/aabb.h"
#include "nerfcl/render/composite.h"
#include "nerfcl/render/ray_march.h"
#include "nerfcl/shared/philox.h"
#include "render/packed_samples_util.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct HostRays {
  std::vector<float> o, d;
  std::vector<cl_uint> keys;
  std::size_t size() const { return keys.size(); }
  void add(const double origin[3], const double direction[3], cl_uint key) {
    for (int a = 0; a < 3; ++a) {
      o.push_back(static_cast<float>(origin[a]));
      d.push_back(static_cast<float>(direction[a]));
    }
    keys.push_back(key);
  }
};

RayBuffers upload_rays(Context& ctx, const HostRays& h) {
  RayBuffers rays;
  rays.origins = DeviceBuffer<float>(ctx, h.o, "test.origins");
  rays.directions = DeviceBuffer<float>(ctx, h.d, "test.directions");
  rays.keys = DeviceBuffer<cl_uint>(ctx, h.keys, "test.keys");
  return rays;
}

void random_unit(std::mt19937& gen, double v[3]) {
  std::normal_distribution<double> normal;
  double n = 0;
  do {
    n = 0;
    for (int a = 0; a < 3; ++a) {
      v[a] = normal(gen);
      n += v[a] * v[a];
    }
  } while (n < 1e-6);
  for (int a = 0; a < 3; ++a) v[a] /= std::sqrt(n);
}

// Rays of every kind the marcher meets: from outside through the box, starting inside, axis-parallel
// (one or two zero direction components, inside and outside the slab), missing, plus (when special) a
// zero direction inside the box, two rays in face planes and a NaN origin at the end. |d| in [0.5, 1.5] (unnormalised).
HostRays mixed_rays(std::size_t n, const Aabb& box, std::uint32_t seed, bool special) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0), scale(0.5, 1.5);
  HostRays rays;
  double diag = 0;
  for (int a = 0; a < 3; ++a) diag += double(box.hi[a] - box.lo[a]) * (box.hi[a] - box.lo[a]);
  diag = std::sqrt(diag);
  const auto inside = [&](double p[3], double margin) {
    for (int a = 0; a < 3; ++a) p[a] = box.lo[a] - margin + (box.hi[a] - box.lo[a] + 2 * margin) * unit(gen);
  };
  for (std::size_t i = 0; i < n; ++i) {
    double o[3], dir[3], target[3];
    const double s = scale(gen);
    switch (i % 8) {
      case 3:  // starts inside the box
        inside(o, -0.01);
        random_unit(gen, dir);
        break;
      case 4:
      case 7: {  // axis-parallel: zero components, origin inside (7) or anywhere near (4) the slab
        inside(o, i % 8 == 4 ? 0.5 : -0.01);
        const int axis = static_cast<int>(gen() % 3);
        random_unit(gen, dir);
        dir[(axis + 1) % 3] = 0;
        if (i % 16 < 8) dir[(axis + 2) % 3] = 0;
        if (dir[axis] == 0 && dir[(axis + 1) % 3] == 0 && dir[(axis + 2) % 3] == 0) dir[axis] = 1;
        double norm = 0;
        for (int a = 0; a < 3; ++a) norm += dir[a] * dir[a];
        for (int a = 0; a < 3; ++a) dir[a] /= std::sqrt(norm);
        break;
      }
      case 5: {  // outside and pointing away: misses
        random_unit(gen, dir);
        double centre[3];
        for (int a = 0; a < 3; ++a) centre[a] = 0.5 * (box.lo[a] + box.hi[a]);
        for (int a = 0; a < 3; ++a) o[a] = centre[a] + dir[a] * diag;
        break;
      }
      case 6:  // outside, any direction
        random_unit(gen, dir);
        inside(target, 0);
        for (int a = 0; a < 3; ++a) o[a] = target[a] + 1.5 * diag * (a == 0 ? 1 : 0.3);
        random_unit(gen, dir);
        break;
      default:  // from outside through a random point of the box
        inside(target, 0);
        random_unit(gen, dir);
        for (int a = 0; a < 3; ++a) o[a] = target[a] - dir[a] * diag * (1 + unit(gen));
        break;
    }
    for (int a = 0; a < 3; ++a) dir[a] *= s;
    rays.add(o, dir, static_cast<cl_uint>(7919u * i + seed));
  }
  if (special) {
    double o[3], zero[3] = {0, 0, 0};
    inside(o, -0.1);
    rays.add(o, zero, 17);
    // Lying in a face plane of the box (o_x = lo_x or hi_x, d_x = 0): inside the slab, so the box is hit;
    // an unguarded (lo - o) / 0 = NaN would lose the ray.
    for (int side = 0; side < 2; ++side) {
      const double on_face[3] = {side ? box.hi[0] : box.lo[0], 0.5 * (box.lo[1] + box.hi[1]),
                                 0.5 * (box.lo[2] + box.hi[2])};
      const double along[3] = {0, 0.6, side ? 0.8 : -0.8};
      rays.add(on_face, along, 19 + side);
    }
    const double nan_origin[3] = {kNaN, 0, 0}, dir[3] = {0, 0, -1};
    rays.add(nan_origin, dir, 18);
  }
  return rays;
}

// Slab clipping in double with the same rules (d_a = 0 bounds nothing inside the slab, empties outside).
struct RefClip {
  double t_near = 0, t_far = 0, tolerance = 0;
  bool hit = false, ambiguous = false, nan = false;
};
RefClip reference_clip(const float* o, const float* d, const Aabb& box, double near, double far) {
  RefClip c;
  for (int a = 0; a < 3; ++a) c.nan = c.nan || !std::isfinite(o[a]) || !std::isfinite(d[a]);
  if (c.nan) return c;
  double enter = near, leave = far, worst = 0;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0f) {
      if (o[a] < box.lo[a] || o[a] > box.hi[a]) leave = -std::numeric_limits<double>::infinity();
      continue;
    }
    const double t0 = (double(box.lo[a]) - o[a]) / d[a], t1 = (double(box.hi[a]) - o[a]) / d[a];
    enter = std::max(enter, std::min(t0, t1));
    leave = std::min(leave, std::max(t0, t1));
    // fp32 (lo - o) / d: the subtraction errs by <= u (|o| + |lo|) (u = 2^-24), <= u worst after the division, which
    // adds 2.5 ulp <= 3e-7 |t|; fmin/fmax are exact. 2.4e-7 (worst + |t|) covers both since worst >= |t| on the axis
    // that sets t; 1e-7 absolute for t near 0.
    worst = std::max(worst,
                     (std::fabs(double(o[a])) + std::max(std::fabs(double(box.lo[a])), std::fabs(double(box.hi[a])))) /
                         std::fabs(double(d[a])));
  }
  c.tolerance = 2.4e-7 * (worst + std::max(std::fabs(enter), std::fabs(leave) < 1e30 ? std::fabs(leave) : 0.0)) + 1e-7;
  c.hit = enter < leave;
  c.ambiguous = std::fabs(enter - leave) <= 4 * c.tolerance;  // both ends may be off by tol: flips need < 2 tol
  c.t_near = c.hit ? enter : far;
  c.t_far = c.hit ? leave : far;
  return c;
}

struct RefGrid {
  int res = 0;
  double lo[3], hi[3];
  std::vector<cl_uchar> occupied;
  RefGrid(const Aabb& box, int resolution, std::vector<cl_uchar> occ) : res(resolution), occupied(std::move(occ)) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = box.lo[a];
      hi[a] = box.hi[a];
    }
  }
};

// Whether p lies in an occupied cell: 1, 0, or -1 when the answer changes within 1e-4 cells of p (the kernel's
// fp32 cell coordinate (o + t d - lo) R / (hi - lo) is <= ~6e-5 cells off: its fp32 t, o + t d cancelling from
// |o| <= ~10, a 2.5-ulp R / (hi - lo)). Outside the box beyond the marcher's 1e-3-cell slack counts as empty.
int reference_occupied(const RefGrid& g, const double p[3]) {
  constexpr double kSlack = 1e-3, kTol = 1e-4;
  int options[3][2], n_options[3];
  for (int a = 0; a < 3; ++a) {
    const double u = (p[a] - g.lo[a]) * g.res / (g.hi[a] - g.lo[a]);
    n_options[a] = 0;
    for (double v : {u - kTol, u + kTol}) {
      const int cell = (v < -kSlack || v >= g.res + kSlack) ? -1 : std::clamp(int(std::floor(v)), 0, g.res - 1);
      if (n_options[a] == 0 || options[a][0] != cell) options[a][n_options[a]++] = cell;
    }
  }
  int seen = -2;
  for (int i = 0; i < n_options[0]; ++i)
    for (int j = 0; j < n_options[1]; ++j)
      for (int k = 0; k < n_options[2]; ++k) {
        const int cx = options[0][i], cy = options[1][j], cz = options[2][k];
        const int value = (cx < 0 || cy < 0 || cz < 0)
                              ? 0
                              : g.occupied[cx + std::size_t(g.res) * (cy + std::size_t(g.res) * cz)] != 0;
        if (seen == -2) seen = value;
        if (seen != value) return -1;
      }
  return seen;
}

// Candidates of one ray with a constant step: t_k = t_near + (k + u) dt while t_k < t_far, each with its
// status: 1 must be emitted, 0 must not, -1 either (within rounding of a cell face or of t_far).
struct Candidate {
  double t;
  int status;
};
std::vector<Candidate> reference_candidates(const float* o, const float* d, double t_near, double t_far, double dt,
                                            double u, const RefGrid& g) {
  std::vector<Candidate> out;
  for (std::size_t k = 0;; ++k) {
    const double t = t_near + (k + u) * dt;
    // The kernel's fp32 t_near + (k + u) dt rounds three times: <= ~3u |t| = 1.8e-7 |t| (t >= 0), 5x under tol.
    const double tol = 1e-6 * (1 + std::fabs(t));
    if (t >= t_far + tol) break;
    double p[3];
    for (int a = 0; a < 3; ++a) p[a] = double(o[a]) + t * d[a];
    int status = reference_occupied(g, p);
    if (t > t_far - tol && status == 1) status = -1;
    out.push_back({t, status});
  }
  return out;
}

// Layout invariants: rays packed in order, contiguous, covering exactly [0, samples); nothing written
// after the samples or after the rays.
void check_layout(const HostPacked& h, std::size_t rays, std::size_t samples) {
  cl_uint next = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    REQUIRE(h.offset[r] == next);
    next += h.count[r];
    for (cl_uint i = 0; i < h.count[r]; ++i) REQUIRE(h.ray[h.offset[r] + i] == r);
  }
  REQUIRE(next == samples);
  CHECK(guard_damage(h.offset, rays) == 0);
  CHECK(guard_damage(h.count, rays) == 0);
  CHECK(guard_damage(h.t, samples) == 0);
  CHECK(guard_damage(h.delta, samples) == 0);
  CHECK(guard_damage(h.points, 3 * samples) == 0);
  CHECK(guard_damage(h.dirs, 3 * samples) == 0);
  CHECK(guard_damage(h.ray, samples) == 0);
}

double norm3(const float* d) { return std::sqrt(double(d[0]) * d[0] + double(d[1]) * d[1] + double(d[2]) * d[2]); }

// Per-sample point o + t d and unit direction, from the sample's own t.
void check_point_and_direction(const HostPacked& h, const HostRays& rays, std::size_t r, std::size_t s) {
  const float* o = &rays.o[3 * r];
  const float* d = &rays.d[3 * r];
  const double n = norm3(d);
  for (int a = 0; a < 3; ++a) {
    const double p = double(o[a]) + double(h.t[s]) * d[a];
    // o + t d: product and sum round by <= u |t d| + u |o + t d| (one rounding if contracted): <= 2u (|o| + |t d|),
    // 2.4e-7 = 4u. d / |d|: squares and adds (3u), sqrt 3 ulp, the 2.5-ulp 1 / |d|, the product: <= 13.5 u = 8e-7.
    REQUIRE(std::fabs(h.points[3 * s + a] - p) <= 2.4e-7 * (std::fabs(o[a]) + std::fabs(h.t[s] * d[a])) + 1e-7);
    REQUIRE(std::fabs(h.dirs[3 * s + a] - (n > 0 ? d[a] / n : 0.0)) <= 1e-6);
  }
}

float march_u(const MarchParams& params, cl_uint key) {
  return params.jitter
             ? nerfcl_uniform01(nerfcl_random4(params.key.seed, NERFCL_STREAM_STRATIFIED, params.key.step, key, 0, 1).x)
             : 0.5f;
}

// Marches rays on grid with a constant step and checks every output against reference_candidates.
// Returns the number of samples.
std::size_t check_constant_march(Context& ctx, const HostRays& host, const Aabb& box, OccupancyGrid& grid,
                                 const MarchParams& params, float near, float far) {
  const std::size_t rays = host.size();
  RayBuffers rays_dev = upload_rays(ctx, host);
  DeviceBuffer<float> t_near(ctx, rays, "test.t_near"), t_far(ctx, rays, "test.t_far");
  rays_clip_box(ctx, rays_dev, rays, box, near, far, t_near, t_far);
  const std::vector<float> tn = t_near.download(), tf = t_far.download();
  const RefGrid ref(box, grid.resolution(), grid.occupancy().download());
  std::vector<std::vector<Candidate>> candidates(rays);
  std::size_t capacity = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    if (std::isfinite(tn[r]) && std::isfinite(tf[r]))
      candidates[r] = reference_candidates(&host.o[3 * r], &host.d[3 * r], tn[r], tf[r], params.dt_min,
                                           march_u(params, host.keys[r]), ref);
    capacity += candidates[r].size() + 1;
  }
  PackedSamples out = poisoned_packed(ctx, rays, capacity);
  ray_march(ctx, rays_dev, rays, t_near, t_far, grid, params, out);
  REQUIRE(out.samples == out.requested);
  const HostPacked h(out);
  check_layout(h, rays, out.samples);
  std::size_t may = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r << " t_near " << tn[r] << " t_far " << tf[r]);
    if (!std::isfinite(tn[r]) || !std::isfinite(tf[r])) {  // NaN ray: one NaN sample
      REQUIRE(h.count[r] == 1);
      CHECK(std::isnan(h.t[h.offset[r]]));
      CHECK(std::isnan(h.delta[h.offset[r]]));
      continue;
    }
    const double u = march_u(params, host.keys[r]);
    const double delta = params.dt_min * norm3(&host.d[3 * r]);
    const std::vector<Candidate>& c = candidates[r];
    std::size_t must = 0, must_found = 0;
    for (const Candidate& x : c) {
      must += x.status == 1;
      may += x.status == -1;
    }
    long previous = -1;
    for (cl_uint i = 0; i < h.count[r]; ++i) {
      const std::size_t s = h.offset[r] + i;
      INFO("sample " << i << " t " << h.t[s]);
      const long k = std::lround((h.t[s] - double(tn[r])) / params.dt_min - u);
      REQUIRE(k > previous);
      REQUIRE(k < long(c.size()));
      previous = k;
      REQUIRE(std::fabs(h.t[s] - c[k].t) <= 1e-6 * (1 + std::fabs(c[k].t)));
      REQUIRE(c[k].status != 0);  // never a sample in an empty cell
      must_found += c[k].status == 1;
      // dt_min |d|: |d| in fp32 (squares, adds, 3-ulp sqrt: <= 7.5 u) times dt_min (u): 8.5 u = 5e-7.
      REQUIRE(std::fabs(h.delta[s] - delta) <= 1e-6 * delta);
      check_point_and_direction(h, host, r, s);
    }
    REQUIRE(must_found == must);  // every candidate in an occupied cell is emitted
  }
  CHECK(may <= out.samples / 50 + 5);  // ambiguity stays rare, so the test keeps its teeth
  return out.samples;
}

// Occupancy that leaves whole coarse blocks empty: in each non-empty block, cells are occupied with
// probability p.
std::vector<std::uint8_t> blocky_occupancy(int res, double p, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  const int f = kOccupancyCoarseFactor, cr = (res + f - 1) / f;
  std::vector<int> block_on(std::size_t(cr) * cr * cr);
  for (int& b : block_on) b = unit(gen) < 0.6;
  std::vector<std::uint8_t> occ(std::size_t(res) * res * res);
  for (int z = 0; z < res; ++z)
    for (int y = 0; y < res; ++y)
      for (int x = 0; x < res; ++x)
        occ[x + std::size_t(res) * (y + std::size_t(res) * z)] =
            block_on[x / f + std::size_t(cr) * (y / f + std::size_t(cr) * (z / f))] && unit(gen) < p;
  return occ;
}

}  // namespace

TEST_CASE("rays_clip_box matches a double slab reference: misses, inside starts, axis-parallel rays",
          "[occupancy][march]") {
  Context& ctx = test_context();
  Aabb box;
  box.lo = {-1.5f, -1.0f, -1.2f};
  box.hi = {1.5f, 1.25f, 1.0f};
  const float near = 0.05f, far = 9.0f;
  for (std::size_t n : {std::size_t(1), std::size_t(77), std::size_t(1500)}) {
    const HostRays host = mixed_rays(n, box, static_cast<std::uint32_t>(n), n > 1);
    const std::size_t rays = host.size();
    RayBuffers rays_dev = upload_rays(ctx, host);
    DeviceBuffer<float> t_near = poisoned_floats(ctx, rays, "test.t_near");
    DeviceBuffer<float> t_far = poisoned_floats(ctx, rays, "test.t_far");
    rays_clip_box(ctx, rays_dev, rays, box, near, far, t_near, t_far);
    const std::vector<float> tn = t_near.download(), tf = t_far.download();
    std::size_t hits = 0, misses = 0, ambiguous = 0;
    for (std::size_t r = 0; r < rays; ++r) {
      INFO("rays " << n << " ray " << r);
      const RefClip c = reference_clip(&host.o[3 * r], &host.d[3 * r], box, near, far);
      if (c.nan) {
        REQUIRE(std::isnan(tn[r]));
        REQUIRE(std::isnan(tf[r]));
        continue;
      }
      REQUIRE(std::isfinite(tn[r]));
      REQUIRE(std::isfinite(tf[r]));
      REQUIRE(tn[r] <= tf[r]);
      if (c.ambiguous) {
        ++ambiguous;
        continue;
      }
      hits += c.hit;
      misses += !c.hit;
      REQUIRE((tn[r] < tf[r]) == c.hit);
      REQUIRE(std::fabs(tn[r] - c.t_near) <= c.tolerance);
      REQUIRE(std::fabs(tf[r] - c.t_far) <= c.tolerance);
      if (!c.hit) REQUIRE(tn[r] == far);  // a miss stores the far argument itself: exact
    }
    CHECK(guard_damage(tn, rays) == 0);
    CHECK(guard_damage(tf, rays) == 0);
    if (n > 100) {  // scenario bounds: 5 of the 8 ray kinds aim into the box (~60% hit), kind 5 (1/8) always misses
      CHECK(hits > rays / 2);
      CHECK(misses > rays / 10);
      CHECK(ambiguous < rays / 100 + 1);
    }
  }
  RayBuffers rays_dev = upload_rays(ctx, mixed_rays(4, box, 1, false));
  DeviceBuffer<float> t_near(ctx, 4, "test.t_near"), t_far(ctx, 3, "test.short_far");
  CHECK_THROWS_WITH(rays_clip_box(ctx, rays_dev, 4, box, near, far, t_near, t_far), Catch::Contains("test.short_far"));
  CHECK_THROWS_WITH(rays_clip_box(ctx, rays_dev, 3, box, far, near, t_near, t_far), Catch::Contains("near <= far"));
}

TEST_CASE("ray_march emits exactly the candidates in occupied cells (random grids, double reference)",
          "[occupancy][march]") {
  Context& ctx = test_context();
  Aabb box;
  box.lo = {-1.5f, -1.0f, -1.2f};
  box.hi = {1.5f, 1.25f, 1.0f};
  for (int res : {24, 20}) {  // 20: the last coarse block is partial
    for (bool jitter : {false, true}) {
      INFO("resolution " << res << " jitter " << jitter);
      OccupancyGrid grid(ctx, box, res);
      grid.set_occupancy(blocky_occupancy(res, 0.3, static_cast<std::uint32_t>(res + jitter)));
      MarchParams params;
      params.dt_min = aabb_diagonal(box) / 300;
      params.jitter = jitter;
      params.key = RandomKey{11, 3};
      const HostRays host = mixed_rays(jitter ? 701 : 300, box, static_cast<std::uint32_t>(res * 7 + jitter), true);
      const std::size_t samples = check_constant_march(ctx, host, box, grid, params, 0.05f, 9.0f);
      CHECK(samples > host.size() * 5);
    }
  }
}

TEST_CASE("ray_march never skips an occupied cell of a sphere grid built by update_cells", "[occupancy][march]") {
  Context& ctx = test_context();
  const Aabb box = blender_box();
  OccupancyConfig cfg;
  cfg.resolution = 32;
  cfg.warmup_steps = 0;
  OccupancyGrid grid(ctx, box, cfg);
  const double centre[3] = {0.1, -0.2, 0.05}, radius = 0.7;
  const DensityFn sphere = [&](const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw) {
    std::vector<float> p(3 * n), sigma(n);
    points.download(p.data(), 3 * n);
    for (std::size_t j = 0; j < n; ++j) {
      double r2 = 0;
      for (int a = 0; a < 3; ++a) r2 += (p[3 * j + a] - centre[a]) * (p[3 * j + a] - centre[a]);
      sigma[j] = r2 < radius * radius ? 100.0f : -1.0f;
    }
    raw.upload(sigma.data(), n);
  };
  for (std::uint32_t step : {300u, 316u, 332u}) grid.update_cells(step, sphere, true);
  // Cells entirely inside the sphere are occupied, cells entirely outside are empty.
  const std::vector<cl_uchar> occ = grid.occupancy().download();
  const double size = 3.0 / 32;
  std::size_t inside = 0;
  for (int z = 0; z < 32; ++z)
    for (int y = 0; y < 32; ++y)
      for (int x = 0; x < 32; ++x) {
        const int index[3] = {x, y, z};
        double near2 = 0, far2 = 0;
        for (int a = 0; a < 3; ++a) {
          const double lo = -1.5 + index[a] * size, hi = lo + size;
          const double nearest = std::clamp(centre[a], lo, hi);
          const double farthest = std::fabs(centre[a] - lo) > std::fabs(centre[a] - hi) ? lo : hi;
          near2 += (nearest - centre[a]) * (nearest - centre[a]);
          far2 += (farthest - centre[a]) * (farthest - centre[a]);
        }
        const cl_uchar v = occ[x + 32 * (y + 32 * z)];
        // Exact unless a cell corner lies within ~1e-6 of the sphere (fp32 probes): sigma is 100 (> the threshold 2)
        // at every probe of a cell inside, relu(-1) = 0 at every probe of a cell outside.
        if (far2 < radius * radius) REQUIRE(v == 1);
        if (near2 > radius * radius) REQUIRE(v == 0);
        inside += far2 < radius * radius;
      }
  CHECK(inside > 500);  // ~1200 cells lie wholly inside the sphere (by volume)

  MarchParams params;
  params.dt_min = march_default_step(box);
  params.jitter = true;
  params.key = RandomKey{5, 9};
  const HostRays host = mixed_rays(400, box, 99, true);
  check_constant_march(ctx, host, box, grid, params, 0.0f, 8.0f);
}

TEST_CASE("ray_march with a cone angle emits a subsequence of its full-grid march, each step dt(t)",
          "[occupancy][march]") {
  Context& ctx = test_context();
  const Aabb box = blender_box();
  const int res = 24;
  OccupancyGrid grid(ctx, box, res);
  const HostRays host = mixed_rays(300, box, 1234, true);
  const std::size_t rays = host.size();
  RayBuffers rays_dev = upload_rays(ctx, host);
  DeviceBuffer<float> t_near(ctx, rays, "test.t_near"), t_far(ctx, rays, "test.t_far");
  rays_clip_box(ctx, rays_dev, rays, box, 0.05f, 9.0f, t_near, t_far);
  const std::vector<float> tn = t_near.download(), tf = t_far.download();
  MarchParams params;
  params.dt_min = march_default_step(box);
  params.dt_max = 0.05f;
  params.cone_angle = 1.0f / 64;  // large enough that all three regimes of the clamp occur
  params.jitter = true;
  params.key = RandomKey{1, 2};
  const std::size_t capacity = rays * 2000;
  PackedSamples full = poisoned_packed(ctx, rays, capacity);
  ray_march(ctx, rays_dev, rays, t_near, t_far, grid, params, full);
  const HostPacked f(full);
  check_layout(f, rays, full.samples);
  const auto dt_of = [&](double t) {
    return std::clamp(t * params.cone_angle, double(params.dt_min), double(params.dt_max));
  };
  std::size_t at_min = 0, at_max = 0, between = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    if (!std::isfinite(tn[r])) continue;
    const double n = norm3(&host.d[3 * r]);
    const double u = march_u(params, host.keys[r]);
    const cl_uint count = f.count[r];
    if (tn[r] >= tf[r]) REQUIRE(count == 0);
    for (cl_uint i = 0; i < count; ++i) {
      const std::size_t s = f.offset[r] + i;
      const double t = f.t[s];
      const double expected = i == 0 ? tn[r] + u * dt_of(tn[r]) : f.t[s - 1] + dt_of(f.t[s - 1]);
      // One fp32 step t + clamp(t cone, ...): the product rounds by <= u dt, the sum by <= u |t|, the clamp is exact
      // (the first step t_near + u dt alike): <= 2u |t| = 1.2e-7 |t|, 2.5x under 3e-7.
      REQUIRE(std::fabs(t - expected) <= 3e-7 * (1 + std::fabs(t)));
      REQUIRE(t < tf[r]);  // the kernel's own loop test on this very float: exact
      // dt |d|: the product t cone (u), |d| (7.5 u), their product (u): <= 9.5 u = 5.7e-7.
      REQUIRE(std::fabs(f.delta[s] - dt_of(t) * n) <= 1e-6 * dt_of(t) * n);
      check_point_and_direction(f, host, r, s);
      const double dt = dt_of(t);
      at_min += dt == params.dt_min;
      at_max += dt == params.dt_max;
      between += dt > params.dt_min && dt < params.dt_max;
    }
    if (count > 0) {
      const double last = f.t[f.offset[r] + count - 1];
      // The march ran to t_far: the kernel's fp32 next t reached it; the double sum differs by <= 1.2e-7 |t|.
      REQUIRE(last + dt_of(last) >= tf[r] - 1e-6 * (1 + tf[r]));
    }
  }
  CHECK(at_min > 0);
  CHECK(at_max > 0);
  CHECK(between > 0);

  // A sparse grid: the emitted samples are exactly the full-grid samples whose points are occupied.
  grid.set_occupancy(blocky_occupancy(res, 0.3, 77));
  const RefGrid ref(box, res, grid.occupancy().download());
  PackedSamples sparse = poisoned_packed(ctx, rays, capacity);
  ray_march(ctx, rays_dev, rays, t_near, t_far, grid, params, sparse);
  const HostPacked h(sparse);
  check_layout(h, rays, sparse.samples);
  std::size_t emitted = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    if (!std::isfinite(tn[r])) continue;
    cl_uint j = 0;
    for (cl_uint i = 0; i < f.count[r]; ++i) {
      const std::size_t s = f.offset[r] + i;
      double p[3];
      for (int a = 0; a < 3; ++a) p[a] = double(host.o[3 * r + a]) + double(f.t[s]) * host.d[3 * r + a];
      const int status = reference_occupied(ref, p);
      // Bitwise: both marches run the same kernel and step t + clamp(t cone, ...) through every candidate, occupied
      // or skipped, with the same IEEE operations (the clamp leaves nothing to contract): same t and delta bits.
      const bool taken = j < h.count[r] && h.t[h.offset[r] + j] == f.t[s];
      if (status == 1) REQUIRE(taken);
      if (status == 0) REQUIRE_FALSE(taken);
      if (taken) {
        REQUIRE(h.delta[h.offset[r] + j] == f.delta[s]);
        ++j;
      }
    }
    REQUIRE(j == h.count[r]);  // nothing emitted outside the full-grid sequence
    emitted += j;
  }
  CHECK(emitted > 0);
  CHECK(emitted < full.samples / 2);  // scenario bound: ~18% of the cells are occupied (0.6 of blocks x 0.3)
}

TEST_CASE("ray_march on a full grid equals the stratified dense path: same t's, same composite", "[occupancy][march]") {
  Context& ctx = test_context();
  const Aabb box = blender_box();
  OccupancyGrid grid(ctx, box, 16);  // starts fully occupied
  const float dt = march_default_step(box);
  std::mt19937 gen(8);
  std::uniform_int_distribution<int> bins(1, 100);
  std::uniform_real_distribution<double> unit(0, 1);
  const std::size_t rays = 129;
  HostRays host;
  std::vector<float> near(rays), far(rays);
  std::vector<int> n_bins(rays);
  int max_bins = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    double o[3], d[3];
    for (int a = 0; a < 3; ++a) o[a] = -0.5 + unit(gen);
    random_unit(gen, d);
    const double s = 0.6 + 0.6 * unit(gen);
    for (int a = 0; a < 3; ++a) d[a] *= s;
    host.add(o, d, static_cast<cl_uint>(r * 31 + 1));
    n_bins[r] = r == 0 ? 1 : bins(gen);
    max_bins = std::max(max_bins, n_bins[r]);
    near[r] = static_cast<float>(0.2 * unit(gen));
    far[r] = near[r] + static_cast<float>(n_bins[r]) * dt;  // stays inside the box: |o| <= 0.87, length <= 0.61
  }
  RayBuffers rays_dev = upload_rays(ctx, host);
  DeviceBuffer<float> near_dev(ctx, near, "test.near"), far_dev(ctx, far, "test.far");
  MarchParams params;
  params.dt_min = dt;
  PackedSamples marched(ctx, rays, rays * max_bins + 10, "test.marched");
  ray_march(ctx, rays_dev, rays, near_dev, far_dev, grid, params, marched);
  const HostPacked m(marched);

  // The dense path: max_bins stratified midpoints per ray with the ray's own n of them, packed by a
  // layout whose counts are n (offsets r * max_bins).
  std::vector<cl_uint> dense_offset(rays), dense_count(rays);
  for (std::size_t r = 0; r < rays; ++r) {
    dense_offset[r] = static_cast<cl_uint>(r * max_bins);
    dense_count[r] = static_cast<cl_uint>(n_bins[r]);
  }
  std::vector<float> dense_t(rays * max_bins, 0.0f);
  for (std::size_t r = 0; r < rays; ++r) {
    DeviceBuffer<float> t_one(ctx, n_bins[r], "test.t_one");
    RayBuffers one;
    one.keys = DeviceBuffer<cl_uint>(ctx, std::vector<cl_uint>{host.keys[r]}, "test.key");
    one.origins = DeviceBuffer<float>(ctx, 3, "test.o");
    one.directions = DeviceBuffer<float>(ctx, 3, "test.d");
    DeviceBuffer<float> n1(ctx, std::vector<float>{near[r]}, "test.n1"), f1(ctx, std::vector<float>{far[r]}, "test.f1");
    samples_stratified(ctx, one, 1, n_bins[r], n1, f1, false, RandomKey{}, t_one);
    t_one.download(&dense_t[r * max_bins], n_bins[r]);
  }
  SampleLayout dense_layout;
  dense_layout.ray_offset = DeviceBuffer<cl_uint>(ctx, dense_offset, "test.dense_offset");
  dense_layout.ray_count = DeviceBuffer<cl_uint>(ctx, dense_count, "test.dense_count");
  const std::size_t dense_samples = rays * max_bins;
  DeviceBuffer<float> dense_t_dev(ctx, dense_t, "test.dense_t");
  DeviceBuffer<float> dense_points(ctx, 3 * dense_samples, "test.dense_points");
  DeviceBuffer<float> dense_dirs(ctx, 3 * dense_samples, "test.dense_dirs");
  DeviceBuffer<float> dense_delta(ctx, dense_samples, "test.dense_delta");
  samples_points(ctx, rays_dev, dense_layout, rays, dense_t_dev, dense_points, dense_dirs, dense_delta);
  const std::vector<float> dp = dense_points.download(), dd = dense_delta.download();

  REQUIRE(marched.samples == std::size_t(std::accumulate(n_bins.begin(), n_bins.end(), 0)));
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    REQUIRE(m.count[r] == cl_uint(n_bins[r]));
    for (int k = 0; k < n_bins[r]; ++k) {
      const std::size_t s = m.offset[r] + k, q = r * max_bins + k;
      // Both are near + (k + 1/2) dt, t <= 0.71: the marcher rounds twice (<= 6e-8), the dense path rounds far and
      // far - near and divides (k + 1/2) / n with 2.5 ulp (<= 2.3e-7): <= 2.9e-7 apart. Points: that times |d| <= 1.2
      // plus each path's o + t d roundings (<= 1.3e-7 each): <= 6e-7.
      REQUIRE(std::fabs(m.t[s] - dense_t[q]) <= 1e-6);
      for (int a = 0; a < 3; ++a) REQUIRE(std::fabs(m.points[3 * s + a] - dp[3 * q + a]) <= 2e-6);
      // The dense delta is a difference of two fp32 depths, each off by <= 2.5 ulp(q) L + 0.5 ulp(L q) + 0.5 ulp(t)
      // = 1.4e-7 (q = (k + 1/2) / n, L = far - near <= 0.51): <= 2.7e-7 = 5.4e-5 of dt, plus L's rounding (<= 9e-6).
      if (k + 1 < n_bins[r]) REQUIRE(std::fabs(m.delta[s] - dd[q]) <= 1e-4 * dd[q]);
    }
  }

  // Composite both with the same field: a density bump and colours from the points; the last sample of
  // each ray is empty on both paths (the dense path gives it the seed's 1e10 delta, the marcher its step).
  const auto field = [&](const std::vector<float>& points, const std::vector<cl_uint>& offset,
                         const std::vector<cl_uint>& count, std::size_t samples, std::vector<float>& raw,
                         std::vector<float>& rgb) {
    raw.assign(samples, -1.0f);
    rgb.assign(3 * samples, 0.5f);
    for (std::size_t r = 0; r < rays; ++r)
      for (cl_uint i = 0; i < count[r]; ++i) {
        const std::size_t s = offset[r] + i;
        double r2 = 0;
        for (int a = 0; a < 3; ++a) r2 += double(points[3 * s + a]) * points[3 * s + a];
        raw[s] = i + 1 == count[r] ? -1.0f : static_cast<float>(300.0 * std::exp(-r2 / 0.1) - 5.0);
        for (int a = 0; a < 3; ++a) rgb[3 * s + a] = static_cast<float>(0.5 + 0.5 * std::sin(3.0 * points[3 * s + a]));
      }
  };
  CompositeParams cp;
  cp.background = {1.0f, 1.0f, 1.0f};
  std::vector<float> raw_m, rgb_m, raw_d, rgb_d;
  field(m.points, m.offset, m.count, marched.samples, raw_m, rgb_m);
  field(dp, dense_offset, dense_count, dense_samples, raw_d, rgb_d);
  DeviceBuffer<float> raw_m_dev(ctx, raw_m, "test.raw_m"), rgb_m_dev(ctx, rgb_m, "test.rgb_m");
  DeviceBuffer<float> raw_d_dev(ctx, raw_d, "test.raw_d"), rgb_d_dev(ctx, rgb_d, "test.rgb_d");
  CompositeOutputs out_m(ctx, rays, marched.sample_capacity(), "test.out_m");
  CompositeOutputs out_d(ctx, rays, dense_samples, "test.out_d");
  composite_forward(ctx, marched.layout, rays_dev, rays, raw_m_dev, rgb_m_dev, marched.delta, marched.t, cp, out_m);
  composite_forward(ctx, dense_layout, rays_dev, rays, raw_d_dev, rgb_d_dev, dense_delta, dense_t_dev, cp, out_d);
  const std::vector<float> cm = out_m.rgb.download(), cd = out_d.rgb.download();
  const std::vector<float> am = out_m.acc.download(), ad = out_d.acc.download();
  const std::vector<float> zm = out_m.depth.download(), zd = out_d.depth.download();
  double opaque = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    // Deltas differ by fp32 rounding of t differences (~1e-5 rms, random sign; 6.3e-5 at most, above): tau = sigma
    // delta moves by as much, so colour, opacity and depth (t <= 0.71) move by ~that rms * the opacity / sqrt(samples),
    // well inside 3e-5 * the opacity; 2e-6 for the composites' own fp32 rounding and colours at points 6e-7 apart.
    for (int a = 0; a < 3; ++a) REQUIRE(std::fabs(cm[3 * r + a] - cd[3 * r + a]) <= 3e-5 * ad[r] + 2e-6);
    REQUIRE(std::fabs(am[r] - ad[r]) <= 3e-5 * ad[r] + 2e-6);
    REQUIRE(std::fabs(zm[r] - zd[r]) <= 3e-5 * ad[r] + 2e-6);
    opaque += ad[r];
  }
  CHECK(opaque > 5);  // the bump is seen by many rays
}

TEST_CASE("ray_march truncates past the sample capacity deterministically; empty and zero-ray batches",
          "[occupancy][march]") {
  Context& ctx = test_context();
  const Aabb box = blender_box();
  OccupancyGrid grid(ctx, box, 16);
  const HostRays host = mixed_rays(200, box, 555, false);
  const std::size_t rays = host.size();
  RayBuffers rays_dev = upload_rays(ctx, host);
  DeviceBuffer<float> t_near(ctx, rays, "test.t_near"), t_far(ctx, rays, "test.t_far");
  rays_clip_box(ctx, rays_dev, rays, box, 0.0f, 6.0f, t_near, t_far);
  MarchParams params;
  params.dt_min = march_default_step(box) * 4;
  PackedSamples full(ctx, rays, rays * 400, "test.full");
  ray_march(ctx, rays_dev, rays, t_near, t_far, grid, params, full);
  REQUIRE_FALSE(full.truncated());
  const HostPacked f(full);
  const std::size_t capacity = full.samples / 2 + 3;
  // Every buffer holds capacity samples except t, which has a poisoned guard region past it.
  PackedSamples cut(ctx, rays, capacity, "test.cut");
  cut.t = poisoned_floats(ctx, capacity, "test.cut_t");
  REQUIRE(cut.sample_capacity() == capacity);
  ray_march(ctx, rays_dev, rays, t_near, t_far, grid, params, cut);
  CHECK(cut.truncated());
  CHECK(cut.requested == full.samples);
  REQUIRE(cut.samples == capacity);
  const HostPacked c(cut);
  CHECK(guard_damage(c.t, capacity) == 0);
  // Rays keep min(count, capacity - offset) of their samples, identical to the untruncated ones.
  std::size_t total = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    const std::size_t offset = std::min<std::size_t>(f.offset[r], capacity);
    REQUIRE(c.offset[r] == offset);
    REQUIRE(c.count[r] == std::min<std::size_t>(f.count[r], capacity - offset));
    // Bitwise: the same kernel on the same inputs (the capacity only limits the writes).
    for (cl_uint i = 0; i < c.count[r]; ++i) REQUIRE(c.t[offset + i] == f.t[offset + i]);
    total += c.count[r];
  }
  CHECK(total == capacity);

  // A sample limit in a roomy buffer cuts exactly where that capacity did, and writes nothing past it (every
  // buffer poisoned beyond the limit stays poisoned); a limit above the capacity is the capacity.
  MarchParams limited_params = params;
  limited_params.sample_limit = capacity;
  PackedSamples limited = poisoned_packed(ctx, rays, rays * 400);
  REQUIRE(march_sample_limit(limited_params, limited) == capacity);
  ray_march(ctx, rays_dev, rays, t_near, t_far, grid, limited_params, limited);
  CHECK(limited.truncated());
  CHECK(limited.requested == full.samples);
  REQUIRE(limited.samples == capacity);
  const HostPacked l(limited);
  check_layout(l, rays, capacity);
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    REQUIRE(l.offset[r] == c.offset[r]);
    REQUIRE(l.count[r] == c.count[r]);
    for (cl_uint i = 0; i < l.count[r]; ++i) REQUIRE(l.t[l.offset[r] + i] == c.t[c.offset[r] + i]);
  }
  limited_params.sample_limit = limited.sample_capacity() + 1;
  CHECK(march_sample_limit(limited_params, limited) == limited.sample_capacity());

  // Empty intervals and no rays at all.
  std::vector<float> same(rays, 1.0f);
  DeviceBuffer<float> same_dev(ctx, same, "test.same");
  PackedSamples empty = poisoned_packed(ctx, rays, 10);
  ray_march(ctx, rays_dev, rays, same_dev, same_dev, grid, params, empty);
  CHECK(empty.samples == 0);
  const HostPacked e(empty);
  for (std::size_t r = 0; r < rays; ++r) REQUIRE(e.count[r] == 0);
  PackedSamples none(ctx, 0, 0, "test.none");
  ray_march(ctx, rays_dev, 0, t_near, t_far, grid, params, none);
  CHECK(none.samples == 0);

  MarchParams bad = params;
  bad.dt_min = 0;
  CHECK_THROWS_WITH(ray_march(ctx, rays_dev, rays, t_near, t_far, grid, bad, full), Catch::Contains("dt_min"));
  PackedSamples small(ctx, rays - 1, 100, "test.small");
  CHECK_THROWS_WITH(ray_march(ctx, rays_dev, rays, t_near, t_far, grid, params, small), Catch::Contains("rays"));
}
