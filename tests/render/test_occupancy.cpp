// OccupancyGrid (kernels/render/occupancy.cl) against a double-precision host reference of one update
// (probe selection, jittered points, decayed max, threshold, warm-up), plus save/load and exports.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "nerfcl/data/image_io.h"
#include "nerfcl/render/aabb.h"
#include "nerfcl/render/occupancy_grid.h"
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
  return a == DensityActivation::Softplus ? softplus(x) : std::max(x, 0.0);
}

// A DensityFn that evaluates the bump on the host (in double, rounded to float) and records its calls.
struct RecordingField {
  Context* ctx;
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
    const double sigma = activate(bump.raw(p), cfg.activation);
    const double kept = cfg.decay * double(density[c]);
    e.density[c] = std::max(kept, sigma);
    // fp32: the probe point (|p| <= 2, a few ulps) moves raw by |grad| 5e-7; the stored float by 1e-7 rel.
    e.tolerance[c] = 5e-7 * bump.gradient_norm(p) + 2e-7 * e.density[c] + 1e-7;
  }
  e.occupied.assign(n, 1);
  if (!warm) {
    for (std::size_t c = 0; c < n; ++c) {
      const double opacity = -std::expm1(-e.density[c] * step_size);
      const double slope = step_size * std::exp(-e.density[c] * step_size);  // d opacity / d sigma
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
  for (DensityActivation activation : {DensityActivation::Relu, DensityActivation::Softplus}) {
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
      RecordingField field{&ctx, &bump, cfg.chunk};
      const bool updated = grid.update(step, field.fn());
      if (step % cfg.update_interval != 0) {
        CHECK_FALSE(updated);
        CHECK(field.calls == 0);
        CHECK(grid.density().download() == density_before);
        continue;
      }
      REQUIRE(updated);
      const ExpectedUpdate want = reference_update(cfg, box, step, density_before, occupied_before, bump, false);
      REQUIRE(grid.last_probed() == want.probed.size());
      CHECK_FALSE(field.oversized);
      CHECK(field.calls == (want.probed.size() + cfg.chunk - 1) / cfg.chunk);
      REQUIRE(field.points.size() == want.points.size());
      for (std::size_t i = 0; i < want.points.size(); ++i) REQUIRE(std::fabs(field.points[i] - want.points[i]) <= 4e-7);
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
      CHECK(ambiguous <= n / 100);
      CHECK(grid.coarse_occupancy().download() == reference_coarse(occupied, cfg.resolution));
      if (step >= cfg.warmup_steps) {
        // Past warm-up the grid is neither all full nor all empty, and not everything was probed.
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
  RecordingField field{&ctx, &bump, cfg.chunk};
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
  CHECK(copy.density().download() == grid.density().download());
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
  for (float v : image.data) white += v > 0.99f;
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
