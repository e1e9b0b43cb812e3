// OccupancyGrid (kernels/render/occupancy.cl) against a double-precision host reference of one update
// (probe selection, jittered points, decayed max, threshold, warm-up), save/load and exports; and
// samples_compact_visible (early termination, kernels/render/march.cl) against a double transmittance.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <set>

#include "nerfcl/data/image_io.h"
#include "nerfcl/render/aabb.h"
#include "nerfcl/render/occupancy_grid.h"
#include "nerfcl/render/ray_march.h"
#include "nerfcl/shared/philox.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// A smooth test field: raw(p) = amplitude exp(-|p - c|^2 / s2) - 3 and its gradient norm.
struct Bump {
  double centre[3] = {0.2, -0.1, 0.3};
  double s2 = 0.15;
  double amplitude = 40;
  double raw(const double p[3]) const {
    double r2 = 0;
    for (int a = 0; a < 3; ++a) r2 += (p[a] - centre[a]) * (p[a] - centre[a]);
    return amplitude * std::exp(-r2 / s2) - 3.0;
  }
  double gradient_norm(const double p[3]) const {
    double r2 = 0;
    for (int a = 0; a < 3; ++a) r2 += (p[a] - centre[a]) * (p[a] - centre[a]);
    return amplitude * std::exp(-r2 / s2) * 2.0 * std::sqrt(r2) / s2;
  }
};

double softplus(double x) { return std::max(x, 0.0) + std::log1p(std::exp(-std::fabs(x))); }
double activate(double x, DensityActivation a) {
  if (a == DensityActivation::Exp) return std::exp(std::min(x, double(kExpDensityMax)));
  return a == DensityActivation::Softplus ? softplus(x) : std::max(x, 0.0);
}

// A DensityFn that evaluates the bump on the host (in double, rounded to float) and records its calls.
struct RecordingField {
  RecordingField(const Bump* b, std::size_t c) : bump(b), chunk(c) {}
  const Bump* bump;
  std::size_t chunk;
  std::vector<float> points;  // every point received, in call order
  std::size_t calls = 0;
  bool oversized = false;

  DensityFn fn() {
    return [this](const DeviceBuffer<float>& p, std::size_t n, DeviceBuffer<float>& raw_sigma) {
      ++calls;
      oversized = oversized || n > chunk || n == 0;
      std::vector<float> host(3 * n);
      p.download(host.data(), 3 * n);
      std::vector<float> raw(n);
      for (std::size_t j = 0; j < n; ++j) {
        const double q[3] = {host[3 * j], host[3 * j + 1], host[3 * j + 2]};
        raw[j] = static_cast<float>(bump->raw(q));
      }
      raw_sigma.upload(raw.data(), n);
      points.insert(points.end(), host.begin(), host.end());
    };
  }
};

// The expected state after one update of a grid in state (density, occupied), in double.
struct ExpectedUpdate {
  std::vector<std::uint32_t> probed;  // cells, increasing
  std::vector<double> points;         // [probed*3]
  std::vector<double> density, tolerance;
  std::vector<int> occupied;  // 0, 1, or -1 when the density is within tolerance of the threshold
};

ExpectedUpdate reference_update(const OccupancyConfig& cfg, const Aabb& box, std::uint32_t step,
                                const std::vector<float>& density, const std::vector<cl_uchar>& occupied,
                                const Bump& bump, bool all_cells) {
  const int r = cfg.resolution;
  const std::size_t n = std::size_t(r) * r * r;
  const bool warm = step < cfg.warmup_steps;
  double diag = 0;
  for (int a = 0; a < 3; ++a) diag += double(box.hi[a] - box.lo[a]) * (box.hi[a] - box.lo[a]);
  const double step_size = cfg.step_size > 0 ? cfg.step_size : std::sqrt(diag) / 1024;
  // occupied iff 1 - exp(-sigma step) > threshold
  ExpectedUpdate e;
  e.density.assign(density.begin(), density.begin() + n);
  e.tolerance.assign(n, 0.0);
  for (std::uint32_t c = 0; c < n; ++c) {
    const nerfcl_u32x4 bits = nerfcl_random4(cfg.seed, NERFCL_STREAM_OCCUPANCY, step, c, 0, 0);
    const bool pick = all_cells || warm || occupied[c] || nerfcl_uniform01(bits.x) < cfg.probe_fraction;
    if (!pick) continue;
    e.probed.push_back(c);
    const std::uint32_t index[3] = {c % r, (c / r) % r, c / (std::uint32_t(r) * r)};
    const float u[3] = {nerfcl_uniform01(bits.y), nerfcl_uniform01(bits.z), nerfcl_uniform01(bits.w)};
    double p[3];
    for (int a = 0; a < 3; ++a) {
      p[a] = box.lo[a] + (index[a] + double(u[a])) * (double(box.hi[a]) - box.lo[a]) / r;
      e.points.push_back(p[a]);
    }
    const double raw = bump.raw(p);
    const double sigma = activate(raw, cfg.activation);
    const double kept = cfg.decay * double(density[c]);
    e.density[c] = std::max(kept, sigma);
    // The field sees the kernel's fp32 probe point, off p by <= 6.5e-7 per axis (point check below), 8.7e-7 in the
    // blender box at R = 16: raw moves by <= sqrt(3) 8.7e-7 |grad| = 1.5e-6 |grad|. 2e-7 density + 1e-7: raw's float
    // rounding, decay * old, and softplus (exp 3 + log1p 2 ulp) where |grad| is small (centre: sigma ~ x; tail ~ 0.05).
    // A raw error dx moves sigma by slope dx: relu and softplus have slope <= 1; exp has slope sigma (0 past its
    // bound, where sigma is exact), so its raw errors count relative to sigma, float rounding of raw (6e-8 |raw|)
    // included.
    const bool exp_below_bound = cfg.activation == DensityActivation::Exp && raw < kExpDensityMax;
    const double raw_error = 1.5e-6 * bump.gradient_norm(p) + (exp_below_bound ? 6e-8 * std::fabs(raw) : 0.0);
    const double slope = exp_below_bound ? sigma : (cfg.activation == DensityActivation::Exp ? 0.0 : 1.0);
    e.tolerance[c] = slope * raw_error + 2e-7 * e.density[c] + 1e-7;
  }
  e.occupied.assign(n, 1);
  if (!warm) {
    for (std::size_t c = 0; c < n; ++c) {
      const double opacity = -std::expm1(-e.density[c] * step_size);
      const double slope = step_size * std::exp(-e.density[c] * step_size);  // d opacity / d sigma
      // The density tolerance mapped to opacity, plus 1e-6 of it for sigma_threshold's rounding to float (6e-8).
      const double margin = slope * e.tolerance[c] + 1e-6 * opacity;
      e.occupied[c] = std::fabs(opacity - cfg.opacity_threshold) <= margin ? -1 : opacity > cfg.opacity_threshold;
    }
  }
  return e;
}

// Coarse level of an occupancy vector: any occupied cell in each block of kOccupancyCoarseFactor^3.
std::vector<cl_uchar> reference_coarse(const std::vector<cl_uchar>& occupied, int r) {
  const int f = kOccupancyCoarseFactor, cr = (r + f - 1) / f;
  std::vector<cl_uchar> coarse(std::size_t(cr) * cr * cr, 0);
  for (int z = 0; z < r; ++z)
    for (int y = 0; y < r; ++y)
      for (int x = 0; x < r; ++x)
        if (occupied[x + std::size_t(r) * (y + std::size_t(r) * z)])
          coarse[x / f + std::size_t(cr) * (y / f + std::size_t(cr) * (z / f))] = 1;
  return coarse;
}

}  // namespace

TEST_CASE("occupancy grid updates match a host reference: warm-up, decayed max, threshold, random subset",
          "[occupancy][grid]") {
  Context& ctx = test_context();
  Aabb box;
  box.lo = {-1.0f, -0.75f, -1.25f};
  box.hi = {1.0f, 1.25f, 0.5f};  // not a cube: cells differ per axis
  for (DensityActivation activation : {DensityActivation::Relu, DensityActivation::Softplus, DensityActivation::Exp}) {
    OccupancyConfig cfg;
    cfg.resolution = 12;  // not a multiple of the coarse factor: a partial coarse block per axis
    cfg.warmup_steps = 40;
    cfg.update_interval = 16;
    cfg.probe_fraction = 0.3f;
    cfg.chunk = 333;  // several calls per update and a short last chunk
    cfg.seed = 4242;
    cfg.activation = activation;
    cfg.opacity_threshold = 0.01f;
    cfg.step_size = 0.05f;  // sigma threshold ~0.2: the bump's tail crosses it inside the box
    OccupancyGrid grid(ctx, box, cfg);
    const std::size_t n = grid.cells();
    CHECK(grid.occupied_fraction() == 1.0);  // starts in the warm-up state
    Bump bump;
    // Steps: warm-up updates, an off-schedule call, the first post-warm-up update (all cells occupied,
    // so all probed) and later random subsets; the amplitude drops so the decay shows.
    const std::uint32_t steps[] = {0, 16, 7, 32, 48, 64, 80, 96, 112};
    for (std::uint32_t step : steps) {
      INFO("activation " << int(activation) << " step " << step);
      bump.amplitude = 40.0 * std::exp(-double(step) / 60.0);
      const std::vector<float> density_before = grid.density().download();
      const std::vector<cl_uchar> occupied_before = grid.occupancy().download();
      RecordingField field(&bump, cfg.chunk);
      const bool updated = grid.update(step, field.fn());
      if (step % cfg.update_interval != 0) {
        CHECK_FALSE(updated);
        CHECK(field.calls == 0);
        CHECK(grid.density().download() == density_before);  // no kernel ran: untouched, exact
        continue;
      }
      REQUIRE(updated);
      const ExpectedUpdate want = reference_update(cfg, box, step, density_before, occupied_before, bump, false);
      REQUIRE(grid.last_probed() == want.probed.size());
      CHECK_FALSE(field.oversized);
      CHECK(field.calls == (want.probed.size() + cfg.chunk - 1) / cfg.chunk);
      REQUIRE(field.points.size() == want.points.size());
      // Kernel point lo + (i + U) ((hi - lo) / R): the 2.5-ulp division (3.7e-8, times i + U < 12: 4.5e-7), the
      // rounding of i + U, the product and the add (~2e-7 together): <= 6.5e-7 per axis.
      for (std::size_t i = 0; i < want.points.size(); ++i) REQUIRE(std::fabs(field.points[i] - want.points[i]) <= 8e-7);
      const std::vector<float> density = grid.density().download();
      const std::vector<cl_uchar> occupied = grid.occupancy().download();
      std::size_t checked_bits = 0, ambiguous = 0;
      for (std::size_t c = 0; c < n; ++c) {
        INFO("cell " << c);
        REQUIRE(std::isfinite(density[c]));
        REQUIRE(std::fabs(density[c] - want.density[c]) <= want.tolerance[c]);
        if (want.occupied[c] < 0) {
          ++ambiguous;
          continue;
        }
        REQUIRE(int(occupied[c]) == want.occupied[c]);
        ++checked_bits;
      }
      // Cells within tolerance of the threshold (a thin shell: expected ~0 of them) are skipped; at most 1%.
      CHECK(ambiguous <= n / 100);
      CHECK(grid.coarse_occupancy().download() == reference_coarse(occupied, cfg.resolution));  // byte logic: exact
      if (step >= cfg.warmup_steps) {
        // Past warm-up the grid is neither all full nor all empty, and not everything was probed (scenario bounds,
        // not rounding: the bump's occupied core is a few % of the box).
        const double fraction = grid.occupied_fraction();
        CHECK(fraction > 0.01);
        CHECK(fraction < 0.9);
        if (step > 48) CHECK(want.probed.size() < n);
      }
    }
  }
}

TEST_CASE("occupancy grid: update_cells probes everything, set/fill, save/load and exports", "[occupancy][grid]") {
  Context& ctx = test_context();
  const Aabb box = blender_box();
  OccupancyConfig cfg;
  cfg.resolution = 16;
  cfg.warmup_steps = 0;
  cfg.chunk = 1000;
  OccupancyGrid grid(ctx, box, cfg);
  Bump bump;
  RecordingField field(&bump, cfg.chunk);
  const std::vector<float> before = grid.density().download();
  grid.update_cells(5, field.fn(), true);
  CHECK(grid.last_probed() == grid.cells());
  const ExpectedUpdate want = reference_update(cfg, box, 5, before, grid.occupancy().download(), bump, true);
  const std::vector<float> density = grid.density().download();
  for (std::size_t c = 0; c < grid.cells(); ++c) REQUIRE(std::fabs(density[c] - want.density[c]) <= want.tolerance[c]);
  const double fraction = grid.occupied_fraction();
  CHECK(fraction > 0.0);
  CHECK(fraction < 0.5);

  // set_occupancy / fill_occupancy and the coarse level.
  std::vector<std::uint8_t> pattern(grid.cells(), 0);
  std::mt19937 gen(3);
  for (auto& v : pattern) v = gen() % 5 == 0 ? 7 : 0;  // any nonzero counts as occupied
  grid.set_occupancy(pattern);
  std::vector<cl_uchar> expected(pattern.size());
  for (std::size_t i = 0; i < pattern.size(); ++i) expected[i] = pattern[i] ? 1 : 0;
  CHECK(grid.occupancy().download() == expected);
  CHECK(grid.coarse_occupancy().download() == reference_coarse(expected, cfg.resolution));
  CHECK_THROWS_WITH(grid.set_occupancy(std::vector<std::uint8_t>(3, 1)), Catch::Contains("cells"));

  // Serialisation round trip into a fresh grid, and mismatches.
  const std::vector<std::uint8_t> bytes = grid.serialize();
  OccupancyGrid copy(ctx, box, cfg);
  copy.deserialize(bytes);
  CHECK(copy.density().download() == grid.density().download());  // bytes round-tripped: exact
  CHECK(copy.occupancy().download() == expected);
  CHECK(copy.coarse_occupancy().download() == grid.coarse_occupancy().download());
  OccupancyGrid other_resolution(ctx, box, 8);
  CHECK_THROWS_WITH(other_resolution.deserialize(bytes), Catch::Contains("resolution"));
  Aabb shifted = box;
  shifted.hi[0] = 2.0f;
  OccupancyGrid other_box(ctx, shifted, cfg);
  CHECK_THROWS_WITH(other_box.deserialize(bytes), Catch::Contains("box"));
  std::vector<std::uint8_t> truncated(bytes.begin(), bytes.end() - 1);
  CHECK_THROWS_WITH(copy.deserialize(truncated), Catch::Contains("bytes"));
  CHECK_THROWS_WITH(copy.deserialize(std::vector<std::uint8_t>(10, 0)), Catch::Contains("magic"));

  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("nerfcl_occupancy_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  grid.save((dir / "grid.bin").string());
  copy.fill_occupancy(false);
  CHECK(copy.occupied_fraction() == 0.0);
  copy.load((dir / "grid.bin").string());
  CHECK(copy.occupancy().download() == expected);

  grid.export_slices_png((dir / "slices.png").string());
  const ImageHeader header = read_image_header((dir / "slices.png").string());
  CHECK(header.width == 4 * 16);  // 16 slices in 4 x 4 tiles
  CHECK(header.height == 4 * 16);
  const Image image = read_image((dir / "slices.png").string());
  std::size_t white = 0;
  for (float v : image.data) white += v > 0.99f;  // occupied cells are 1.0 (255), empty ones at most 0.5 grey
  const std::size_t occupied_count = std::count(expected.begin(), expected.end(), 1);
  CHECK(white == occupied_count);

  grid.export_ply((dir / "cells.ply").string());
  std::ifstream ply(dir / "cells.ply");
  std::string line;
  std::size_t vertices = 0, rows = 0;
  bool body = false;
  while (std::getline(ply, line)) {
    if (body) {
      ++rows;
    } else if (line.rfind("element vertex ", 0) == 0) {
      vertices = std::stoul(line.substr(15));
    } else if (line == "end_header") {
      body = true;
    }
  }
  CHECK(vertices == occupied_count);
  CHECK(rows == occupied_count);
  std::filesystem::remove_all(dir);

  OccupancyConfig bad = cfg;
  bad.resolution = 0;
  CHECK_THROWS_WITH(OccupancyGrid(ctx, box, bad), Catch::Contains("resolution"));
  bad = cfg;
  bad.decay = 1.5f;
  CHECK_THROWS_WITH(OccupancyGrid(ctx, box, bad), Catch::Contains("decay"));
  Aabb flat = box;
  flat.hi[2] = flat.lo[2];
  CHECK_THROWS_WITH(OccupancyGrid(ctx, flat, cfg), Catch::Contains("lo < hi"));
}

namespace {

// Random packed samples as the marcher leaves them: rays of 0..400 samples with gaps between rays,
// increasing t, deltas log-uniform in [0.002, 0.05], random points and directions, sample_ray = r; ray 1
// holds one NaN sample (a broken ray).
PackedSamples random_marched(Context& ctx, std::size_t rays, std::uint32_t seed, std::size_t* samples) {
  std::mt19937 gen(seed);
  std::uniform_int_distribution<cl_uint> count_dist(0, 400), gap_dist(0, 2);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<cl_uint> offset(rays), count(rays);
  std::size_t total = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    total += gap_dist(gen);
    offset[r] = static_cast<cl_uint>(total);
    count[r] = r == 1 ? 1 : count_dist(gen);
    total += count[r];
  }
  std::vector<float> t(total, 1.0f), delta(total, 0.5f), points(3 * total), dirs(3 * total);
  std::vector<cl_uint> ray(total, 0);
  for (std::size_t r = 0; r < rays; ++r) {
    double depth = 0.5;
    for (cl_uint i = 0; i < count[r]; ++i) {
      const std::size_t s = offset[r] + i;
      delta[s] = static_cast<float>(std::exp(std::log(0.002) + std::log(25.0) * unit(gen)));
      t[s] = static_cast<float>(depth += delta[s]);
      ray[s] = static_cast<cl_uint>(r);
    }
  }
  delta[offset[1]] = std::numeric_limits<float>::quiet_NaN();
  t[offset[1]] = std::numeric_limits<float>::quiet_NaN();
  std::uniform_real_distribution<float> coord(-2.0f, 2.0f);
  for (float& v : points) v = coord(gen);
  for (float& v : dirs) v = coord(gen);
  PackedSamples p(ctx, rays, total, "test.marched");
  p.layout.ray_offset.upload(offset);
  p.layout.ray_count.upload(count);
  p.t.upload(t);
  p.delta.upload(delta);
  p.points.upload(points);
  p.view_dirs.upload(dirs);
  p.sample_ray.upload(ray);
  p.samples = p.requested = total;
  *samples = total;
  return p;
}

}  // namespace

TEST_CASE("samples_compact_visible drops at most the termination threshold of weight per ray", "[occupancy][visible]") {
  Context& ctx = test_context();
  const std::size_t rays = lane_size(300, 40);
  std::size_t samples = 0;
  const PackedSamples marched = random_marched(ctx, rays, 21, &samples);
  const std::vector<cl_uint> offset = marched.layout.ray_offset.download(), count = marched.layout.ray_count.download();
  const std::vector<float> t = marched.t.download(), delta = marched.delta.download();
  const std::vector<float> points = marched.points.download(), dirs = marched.view_dirs.download();
  // Raw densities: each ray gets its own scale (transparent to opaque), per-sample noise, some negatives.
  std::mt19937 gen(4);
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<float> raw(samples, 5.0f);
  for (std::size_t r = 0; r < rays; ++r) {
    const double scale = std::pow(10.0, -2.0 + 5.0 * unit(gen));
    for (cl_uint i = 0; i < count[r]; ++i) raw[offset[r] + i] = static_cast<float>(scale * (1.2 * unit(gen) - 0.2));
  }
  DeviceBuffer<float> raw_dev(ctx, raw, "test.raw");
  RayBuffers keys_only;
  keys_only.keys = DeviceBuffer<cl_uint>(ctx, rays, "test.keys");
  keys_only.keys.fill(0u);

  for (DensityActivation activation : {DensityActivation::Relu, DensityActivation::Softplus, DensityActivation::Exp}) {
    for (float eps : {1e-4f, 1e-2f}) {
      for (float alpha_min : {0.0f, 0.02f}) {
        INFO("activation " << int(activation) << " threshold " << eps << " alpha " << alpha_min);
        VisibilityParams vis;
        vis.activation = activation;
        vis.transmittance_threshold = eps;
        vis.alpha_threshold = alpha_min;
        PackedSamples kept(ctx, rays, samples, "test.kept");
        kept.t = poisoned_floats(ctx, samples, "test.kept_t");
        kept.points = poisoned_floats(ctx, 3 * samples, "test.kept_points");
        kept.layout.ray_count = poisoned_uints(ctx, rays, "test.kept_count");
        samples_compact_visible(ctx, marched, rays, raw_dev, vis, kept);
        const std::vector<cl_uint> k_offset = kept.layout.ray_offset.download();
        const std::vector<cl_uint> k_count = kept.layout.ray_count.download(), k_ray = kept.sample_ray.download();
        const std::vector<float> k_t = kept.t.download(), k_delta = kept.delta.download();
        const std::vector<float> k_points = kept.points.download(), k_dirs = kept.view_dirs.download();
        CHECK(kept.samples == kept.requested);
        CHECK(guard_damage(k_t, kept.samples) == 0);
        CHECK(guard_damage(k_points, 3 * kept.samples) == 0);
        CHECK(guard_damage(k_count, rays) == 0);
        std::size_t dropped_total = 0, terminated = 0, next = 0;
        for (std::size_t r = 0; r < rays; ++r) {
          INFO("ray " << r);
          REQUIRE(k_offset[r] == next);  // packed in ray order, no gaps
          next += k_count[r];
          // Double reference over all marched samples: T_i, alpha_i, w_i = T_i alpha_i.
          double optical = 0, dropped_weight = 0;
          bool any_terminated = false;
          cl_uint j = 0;
          for (cl_uint i = 0; i < count[r]; ++i) {
            const std::size_t s = offset[r] + i;
            const double sigma = activate(raw[s], activation);
            const double tau = sigma * delta[s];
            const double transmittance = std::exp(-optical), alpha = -std::expm1(-tau);
            optical += tau;
            const bool taken = j < k_count[r] && same_bits(&k_t[k_offset[r] + j], &t[s], 1);
            if (std::isnan(tau)) {  // the broken ray keeps its NaN sample, so the NaN reaches the loss
              REQUIRE(taken);
            } else {
              const bool keep = transmittance >= eps && alpha >= alpha_min;
              // Kernel T = exp(-fp32 running sum of <= 400 taus): random-sign rounding ~sqrt(n/3) u O = 6e-6 relative
              // at O = ln(1e4) (2.2e-4 only if all roundings align), exp 3 ulp; |T - eps| <= 1e-4 eps is skipped.
              // alpha: tau and expm1 within ~10 ulp, 2e-8 at 0.02, so 1e-5 is ~500x.
              const bool ambiguous = std::fabs(transmittance - eps) <= 1e-4 * eps ||
                                     (alpha_min > 0 && std::fabs(alpha - alpha_min) <= 1e-5);
              if (!ambiguous) REQUIRE(taken == keep);
            }
            if (taken) {  // copied unchanged
              const std::size_t q = k_offset[r] + j;
              REQUIRE(same_bits(&k_delta[q], &delta[s], 1));
              REQUIRE(same_bits(&k_points[3 * q], &points[3 * s], 3));
              REQUIRE(same_bits(&k_dirs[3 * q], &dirs[3 * s], 3));
              REQUIRE(k_ray[q] == r);
              ++j;
            } else {
              ++dropped_total;
              if (transmittance < eps) {
                dropped_weight += transmittance * alpha;
                any_terminated = true;
              }
            }
          }
          REQUIRE(j == k_count[r]);
          // Early termination drops sum_{i >= first} w_i = T_first (1 - T_end / T_first) < T_first < eps (double
          // reference sums: 1e-5 is slack for ~400 double roundings).
          REQUIRE(dropped_weight <= eps * (1 + 1e-5));
          terminated += any_terminated;
        }
        REQUIRE(next == kept.samples);
        // Scenario bounds: rays with scale >~ 10 reach O = ln(1e4); that is ~40% of the per-ray scales 10^-2..10^3.
        CHECK(dropped_total > 0);
        CHECK(terminated > rays / 10);

        if (alpha_min == 0.0f) {
          // The compositor over the kept samples (same threshold) loses at most eps of each colour.
          std::vector<float> rgb_all(3 * samples), raw_kept(kept.samples), rgb_kept(3 * kept.samples);
          for (std::size_t s = 0; s < samples; ++s)
            for (int a = 0; a < 3; ++a) rgb_all[3 * s + a] = static_cast<float>(0.5 + 0.5 * std::cos(7.0 * t[s] + a));
          for (std::size_t r = 0; r < rays; ++r)
            for (cl_uint i = 0; i < k_count[r]; ++i) {  // without an alpha threshold a ray keeps a prefix
              const std::size_t q = k_offset[r] + i, s = offset[r] + i;
              raw_kept[q] = raw[s];
              for (int a = 0; a < 3; ++a) rgb_kept[3 * q + a] = rgb_all[3 * s + a];
            }
          CompositeParams cp;
          cp.activation = activation;
          DeviceBuffer<float> rgb_all_dev(ctx, rgb_all, "test.rgb_all");
          DeviceBuffer<float> raw_kept_dev(ctx, raw_kept, "test.raw_kept");
          DeviceBuffer<float> rgb_kept_dev(ctx, rgb_kept, "test.rgb_kept");
          CompositeOutputs full_out(ctx, rays, samples, "test.full_out");
          composite_forward(ctx, marched.layout, keys_only, rays, raw_dev, rgb_all_dev, marched.delta, marched.t, cp,
                            full_out);
          cp.termination_threshold = eps;
          CompositeOutputs kept_out(ctx, rays, kept.sample_capacity(), "test.kept_out");
          composite_forward(ctx, kept.layout, keys_only, rays, raw_kept_dev, rgb_kept_dev, kept.delta, kept.t, cp,
                            kept_out);
          const std::vector<float> a = full_out.rgb.download(), b = kept_out.rgb.download();
          // Same kernel over the same kept prefix: identical partial sums, so the difference is the dropped tail
          // (weight < T_first < eps, |c - bg| <= 1) and its adds' rounding (random-sign, ~1e-6): 1e-5 slack.
          for (std::size_t r = 0; r < rays; ++r) {
            if (r == 1) continue;  // the broken ray
            for (int c = 0; c < 3; ++c) REQUIRE(std::fabs(a[3 * r + c] - b[3 * r + c]) <= eps + 1e-5);
          }
          CHECK(std::isnan(a[3]));
          CHECK(std::isnan(b[3]));
        }
      }
    }
  }
  VisibilityParams vis;
  PackedSamples tiny(ctx, rays, 10, "test.tiny");
  CHECK_THROWS_WITH(samples_compact_visible(ctx, marched, rays, raw_dev, vis, tiny), Catch::Contains("output holds"));
  PackedSamples& same = const_cast<PackedSamples&>(marched);
  CHECK_THROWS_WITH(samples_compact_visible(ctx, marched, rays, raw_dev, vis, same), Catch::Contains("different"));
}

TEST_CASE("scene boxes: the dataset's bounds, else the hull of every camera frustum", "[occupancy][box]") {
  // Host: sqrt(27) in double, rounded once to float (6e-8 relative).
  CHECK(aabb_diagonal(blender_box()) == Approx(3.0 * std::sqrt(3.0)).epsilon(1e-6));
  Scene scene;
  for (int v = 0; v < 3; ++v) {
    View view;
    view.name = "view" + std::to_string(v);
    float rotation[9];
    ref::random_rotation(static_cast<std::uint32_t>(v + 1), rotation);
    view.camera_to_world = {
        rotation[0], rotation[1], rotation[2], 0.5f * v, rotation[3], rotation[4], rotation[5], -1.0f,
        rotation[6], rotation[7], rotation[8], 2.0f,     0,           0,           0,           1};
    view.intrinsics = Intrinsics{50.0f + 10 * v, 50.0f + 10 * v, 20.0f, 15.0f, 40, 30};
    (v == 2 ? scene.test : scene.train).push_back(view);
  }
  const float near = 0.5f, far = 3.0f;
  const Aabb box = scene_box(scene, near, far);
  // Every point o + t d of every pixel ray (pixel centres and the image corners), t in [near, far], lies
  // in the box, and the box is tight: each face is touched by one of those points.
  double reach_lo[3] = {1e30, 1e30, 1e30}, reach_hi[3] = {-1e30, -1e30, -1e30};
  for (const std::vector<View>* split : {&scene.train, &scene.test}) {
    for (const View& view : *split) {
      const Intrinsics& k = view.intrinsics;
      for (float row = 0; row <= k.height; row += 0.5f) {
        for (float col = 0; col <= k.width; col += 0.5f) {
          const double dc[3] = {(col - k.cx) / k.fx, -(row - k.cy) / k.fy, -1.0};
          for (double t : {double(near), 1.7, double(far)}) {
            // The box's corners are host fp32 centre + t R d_cam, |p| <= ~6: a few ulps of 4.8e-7; 1e-5 ~ 20 ulp.
            for (int a = 0; a < 3; ++a) {
              const float* m = &view.camera_to_world[4 * a];
              const double p = m[3] + t * (m[0] * dc[0] + m[1] * dc[1] + m[2] * dc[2]);
              REQUIRE(p >= box.lo[a] - 1e-5);
              REQUIRE(p <= box.hi[a] + 1e-5);
              reach_lo[a] = std::min(reach_lo[a], p);
              reach_hi[a] = std::max(reach_hi[a], p);
            }
          }
        }
      }
    }
  }
  for (int a = 0; a < 3; ++a) {
    CHECK(reach_lo[a] == Approx(box.lo[a]).margin(1e-5));
    CHECK(reach_hi[a] == Approx(box.hi[a]).margin(1e-5));
  }
  scene.bounds = blender_box();
  const Aabb stated = scene_box(scene, near, far);
  CHECK(stated.lo == blender_box().lo);  // the dataset's bounds are returned as they are: exact
  CHECK(stated.hi == blender_box().hi);
  CHECK_THROWS_WITH(frustum_box({}, near, far), Catch::Contains("no views"));
}

TEST_CASE("occupancy threshold at the mean: min(sigma threshold, mean density), no forced warm-up occupancy",
          "[occupancy][grid][mean]") {
  Context& ctx = test_context();
  Aabb box;
  box.lo = {-1.0f, -1.0f, -1.0f};
  box.hi = {1.0f, 1.0f, 1.0f};
  OccupancyConfig cfg;
  cfg.resolution = 20;
  cfg.step_size = 0.05f;  // sigma threshold -ln(0.99) / 0.05 = 0.201
  cfg.warmup_steps = 100;
  cfg.occupied_during_warmup = false;
  cfg.threshold_at_mean = true;
  cfg.chunk = 1000;
  // Density sigma(p) = amplitude * exp(-|p - c|^2 / 0.1): a blob whose tail crosses any threshold.
  for (double amplitude : {50.0, 0.15}) {  // above the sigma threshold near its centre / below it everywhere
    INFO("amplitude " << amplitude);
    OccupancyGrid grid(ctx, box, cfg);
    const DensityFn fn = [&](const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw) {
      const std::vector<float> p = points.download();
      std::vector<float> sigma(n);
      for (std::size_t i = 0; i < n; ++i) {
        const double dx = p[3 * i] - 0.2, dy = p[3 * i + 1] + 0.1, dz = p[3 * i + 2];
        sigma[i] = float(amplitude * std::exp(-(dx * dx + dy * dy + dz * dz) / 0.1));  // ReLU keeps it
      }
      raw.upload(sigma);
    };
    grid.update(0, fn);  // step 0 < warm-up: every cell probed, the threshold applies at once
    const std::vector<float> density = grid.density().download();
    const std::vector<cl_uchar> occupied = grid.occupancy().download();
    double mean = 0;
    for (float d : density) mean += d;
    mean /= double(density.size());
    const double threshold = std::min(double(grid.sigma_threshold()), mean);
    if (amplitude < 1) CHECK(threshold < grid.sigma_threshold());  // the mean takes over for a faint field
    std::size_t count = 0;
    for (std::size_t c = 0; c < density.size(); ++c) {
      REQUIRE(std::isfinite(density[c]));  // a NaN would pass the comparison below as "not occupied"
      // The kernel's fp32 mean: 8000 / 64 = 125 adds per lane, a 6-level tree, a 2.5-ulp division: <= 131 u + 2.5 ulp
      // = 8e-6 relative (positive terms, linear worst case for a 64-wide group); cells that close are skipped.
      if (std::fabs(density[c] - threshold) <= 1e-5 * threshold) continue;
      INFO("cell " << c << " density " << density[c] << " threshold " << threshold);
      REQUIRE(int(occupied[c]) == int(density[c] > threshold));
      count += occupied[c];
    }
    // Neither everything (no forced warm-up occupancy) nor nothing (the mean keeps the densest cells).
    CHECK(count > 0);
    CHECK(count < density.size() / 2);
  }
}
