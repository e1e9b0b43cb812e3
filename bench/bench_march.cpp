// Benchmark of empty-space skipping: rays/s of box clipping + ray marching (count, scan, write) and of
// visibility compaction, with samples emitted per ray, for a few occupancy fractions of a 128^3 grid.
// Usage: bench_march [rays=65536] [resolution=128] [seconds per case=1.0]; prints a table and CSV lines.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "nerfcl/render/aabb.h"
#include "nerfcl/render/ray_march.h"

using namespace nerfcl;

namespace {

using Clock = std::chrono::steady_clock;

// Rays from cameras on a sphere of radius 4 around the Blender box, aimed at random points of [-1, 1]^3
// (like pixels of the 800x800 synthetic views), |d| in [1, 1.2] as unnormalised pixel directions.
RayBuffers orbit_rays(Context& ctx, std::size_t n) {
  std::mt19937 gen(1);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> unit(-1, 1), scale(1.0, 1.2);
  std::vector<float> o(3 * n), d(3 * n);
  std::vector<cl_uint> keys(n);
  for (std::size_t i = 0; i < n; ++i) {
    double c[3], t[3], len = 0, dl = 0;
    for (double& v : c) {
      v = normal(gen);
      len += v * v;
    }
    for (int a = 0; a < 3; ++a) c[a] *= 4 / std::sqrt(len);
    for (int a = 0; a < 3; ++a) {
      t[a] = unit(gen) - c[a];
      dl += t[a] * t[a];
    }
    const double s = scale(gen) / std::sqrt(dl);
    for (int a = 0; a < 3; ++a) {
      o[3 * i + a] = static_cast<float>(c[a]);
      d[3 * i + a] = static_cast<float>(t[a] * s);
    }
    keys[i] = static_cast<cl_uint>(i);
  }
  RayBuffers rays;
  rays.origins = DeviceBuffer<float>(ctx, o, "bench.origins");
  rays.directions = DeviceBuffer<float>(ctx, d, "bench.directions");
  rays.keys = DeviceBuffer<cl_uint>(ctx, keys, "bench.keys");
  return rays;
}

// A ball of cells at the centre holding about `fraction` of the grid (1 = everything occupied).
std::vector<std::uint8_t> ball(int res, double fraction) {
  std::vector<std::uint8_t> occ(std::size_t(res) * res * res, 0);
  const double radius = std::cbrt(fraction * 3.0 / (4.0 * M_PI)) * res;
  for (int z = 0; z < res; ++z)
    for (int y = 0; y < res; ++y)
      for (int x = 0; x < res; ++x) {
        const double dx = x + 0.5 - res / 2.0, dy = y + 0.5 - res / 2.0, dz = z + 0.5 - res / 2.0;
        occ[x + std::size_t(res) * (y + std::size_t(res) * z)] =
            fraction >= 1 || dx * dx + dy * dy + dz * dz < radius * radius;
      }
  return occ;
}

// Runs fn repeatedly for about `seconds` (after one warm-up call) and returns sorted times in seconds.
template <typename Fn>
std::vector<double> time_runs(Context& ctx, double seconds, Fn fn) {
  fn();
  ctx.finish();
  std::vector<double> times;
  const auto start = Clock::now();
  while (times.size() < 3 ||
         (std::chrono::duration<double>(Clock::now() - start).count() < seconds && times.size() < 1000)) {
    const auto t0 = Clock::now();
    fn();
    ctx.finish();
    times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  std::sort(times.begin(), times.end());
  return times;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::size_t n = argc > 1 ? std::stoul(argv[1]) : 65536;
    const int res = argc > 2 ? std::stoi(argv[2]) : 128;
    const double seconds = argc > 3 ? std::stod(argv[3]) : 1.0;
    std::unique_ptr<Context> ctx = Context::open("");
    std::cout << "device: " << ctx->info().device_name << " (" << ctx->info().platform_name << ", "
              << ctx->info().driver_version << ")\n";
    const Aabb box = blender_box();
    OccupancyGrid grid(*ctx, box, res);
    RayBuffers rays = orbit_rays(*ctx, n);
    DeviceBuffer<float> t_near(*ctx, n, "bench.t_near"), t_far(*ctx, n, "bench.t_far");
    MarchParams params;
    params.dt_min = march_default_step(box);
    params.jitter = true;
    // Capacity for the densest case: ~1024 steps along a full diagonal.
    PackedSamples marched(*ctx, n, n * 1100, "bench.marched"), kept(*ctx, n, n * 1100, "bench.kept");
    std::vector<float> raw(n * 1100, 20.0f);  // constant density: rays terminate after ~9.2 / (20 dt) samples
    DeviceBuffer<float> raw_sigma(*ctx, raw, "bench.raw_sigma");
    VisibilityParams visibility;
    std::printf("%9s %12s %12s %14s %12s %14s %12s\n", "occupied", "march ms", "Mrays/s", "samples/ray", "compact ms",
                "kept/ray", "Mrays/s");
    std::vector<std::string> csv;
    for (double fraction : {1.0, 0.25, 0.05, 0.01, 0.0}) {
      grid.set_occupancy(ball(res, fraction));
      const double actual = grid.occupied_fraction();
      const std::vector<double> march = time_runs(*ctx, seconds, [&] {
        rays_clip_box(*ctx, rays, n, box, 2.0f, 6.0f, t_near, t_far);
        ray_march(*ctx, rays, n, t_near, t_far, grid, params, marched);
      });
      const std::vector<double> compact =
          time_runs(*ctx, seconds, [&] { samples_compact_visible(*ctx, marched, n, raw_sigma, visibility, kept); });
      const double march_ms = march[march.size() / 2] * 1e3, compact_ms = compact[compact.size() / 2] * 1e3;
      std::printf("%9.4f %12.3f %12.3f %14.2f %12.3f %14.2f %12.3f\n", actual, march_ms, n / march_ms * 1e-3,
                  double(marched.samples) / n, compact_ms, double(kept.samples) / n, n / compact_ms * 1e-3);
      csv.push_back("csv," + ctx->info().device_name + "," + std::to_string(res) + "," + std::to_string(n) + "," +
                    std::to_string(actual) + "," + std::to_string(march[0] * 1e3) + "," + std::to_string(march_ms) +
                    "," + std::to_string(double(marched.samples) / n) + "," + std::to_string(compact_ms) + "," +
                    std::to_string(double(kept.samples) / n));
      if (marched.truncated()) std::printf("  (truncated: %zu samples requested)\n", marched.requested);
    }
    std::cout << "csv,device,resolution,rays,occupied,march_min_ms,march_median_ms,samples_per_ray,compact_median_ms,"
                 "kept_per_ray\n";
    for (const std::string& line : csv) std::cout << line << "\n";
    return 0;
  } catch (const std::exception& error) {
    std::cerr << "bench_march: " << error.what() << "\n";
    return 1;
  }
}
