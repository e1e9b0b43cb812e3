// bench_hash: samples/s of the hash encoding (forward, backward), the SH encoding, and the whole
// HashField (forward, density, forward+backward, Adam step) at 4096 rays x 64 samples, with bytes
// moved and FLOPs per sample, on the selected device.
// Usage: bench_hash [--rays R (4096)] [--samples S (64)] [--device SEL] [--seconds T (2)] [--json FILE]
//                   [--levels L (16)] [--log2-table T (19)] [--finest N (512)] [--atomics auto|int64|split32|owned]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "bench_timing.h"
#include "nerfcl/cl/gemm.h"
#include "nerfcl/nn/encode_sh.h"
#include "nerfcl/nn/hash_field.h"

using namespace nerfcl;

using nerfcl::bench::arg;
using nerfcl::bench::measure;
using nerfcl::bench::Timing;

int main(int argc, char** argv) {
  try {
    for (int i = 1; i < argc; ++i)
      if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
        std::cout
            << "bench_hash [--rays R (4096)] [--samples S (64)] [--device SEL] [--seconds T (2)] [--json FILE]\n"
               "           [--levels L (16)] [--log2-table T (19)] [--finest N (512)] [--atomics auto|int64|split32|owned]\n";
        return 0;
      }
    const std::size_t rays = std::stoull(arg(argc, argv, "--rays", "4096"));
    const std::size_t per_ray = std::stoull(arg(argc, argv, "--samples", "64"));
    const std::size_t n = rays * per_ray;
    const double seconds = std::stod(arg(argc, argv, "--seconds", "2"));
    const std::string json_path = arg(argc, argv, "--json", "");
    const std::string atomics_name = arg(argc, argv, "--atomics", "auto");
    const HashGridAtomics atomics = atomics_name == "int64"     ? HashGridAtomics::Int64
                                    : atomics_name == "split32" ? HashGridAtomics::Split32
                                    : atomics_name == "owned"   ? HashGridAtomics::Owned
                                                                : HashGridAtomics::Auto;
    HashFieldConfig config;
    config.grid.levels = std::stoi(arg(argc, argv, "--levels", "16"));
    config.grid.log2_table_size = std::stoi(arg(argc, argv, "--log2-table", "19"));
    config.grid.finest_resolution = std::stoi(arg(argc, argv, "--finest", "512"));
    config.validate();
    auto ctx_ptr = Context::open(arg(argc, argv, "--device", ""));
    Context& ctx = *ctx_ptr;
    const DeviceInfo& info = ctx.info();
    const std::array<float, 3> lo = {-1.5f, -1.5f, -1.5f}, hi = {1.5f, 1.5f, 1.5f};
    HashField field(ctx, config, lo, hi, n, 1, atomics);
    HashGrid& grid = field.grid();
    std::cout << "device: " << info.device_name << " (" << info.platform_name << ", driver " << info.driver_version
              << ", " << info.compute_units << " CUs)\nsamples: " << rays << " rays x " << per_ray << " = " << n
              << "\nconfig: " << config.to_json().dump() << "\nparameters: " << field.parameter_count() << " ("
              << field.table_parameter_count() << " in the table), backward atomics: "
              << (grid.uses_owned_sums()
                      ? "none (" + std::to_string(grid.owned_stripes()) + " stripe(s) per level, plain adds)"
                  : grid.uses_int64_atomics() ? std::string("int64 atom_add")
                                              : std::string("split 32-bit atomic_add")) << "\n";

    // Ray-like sample points (coherent along each ray, as in training) and unit view directions.
    std::vector<float> points(3 * n), dirs(3 * n);
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(0.0f, 1.0f), nd(-1.0f, 1.0f);
    for (std::size_t r = 0; r < rays; ++r) {
      float o[3], d[3];
      for (int a = 0; a < 3; ++a) o[a] = lo[a] + (hi[a] - lo[a]) * u(rng), d[a] = nd(rng);
      const float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (std::size_t s = 0; s < per_ray; ++s)
        for (int a = 0; a < 3; ++a) {
          const float t = 3.0f * float(s) / float(per_ray);
          points[3 * (r * per_ray + s) + a] = std::min(std::max(o[a] + t * d[a] / len, lo[a]), hi[a]);
          dirs[3 * (r * per_ray + s) + a] = d[a] / len;
        }
    }
    std::vector<float> unit(3 * n);
    for (std::size_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) unit[3 * i + a] = (points[3 * i + a] - lo[a]) / (hi[a] - lo[a]);
    DeviceBuffer<float> pts(ctx, points, "bench.points"), dir(ctx, dirs, "bench.dirs"),
        unit_pts(ctx, unit, "bench.unit");
    const std::size_t width = config.grid.output_dim();
    DeviceBuffer<float> features(ctx, n * width, "bench.features"),
        grad_features(ctx, n * width, "bench.grad_features");
    grad_features.fill(1e-6f);
    DeviceBuffer<float> sh(ctx, n * 16, "bench.sh");
    DeviceBuffer<float> raw(ctx, n, "bench.raw"), rgb(ctx, 3 * n, "bench.rgb");
    DeviceBuffer<float> graw(ctx, n, "bench.graw"), grgb(ctx, 3 * n, "bench.grgb");
    graw.fill(1e-5f);
    grgb.fill(1e-5f);

    const Timing enc_f = measure(
        ctx, [&] { grid.forward(unit_pts, n, field.parameters(), 0, features, width, 0); }, seconds);
    const Timing enc_b = measure(
        ctx, [&] { grid.backward(unit_pts, n, grad_features, width, 0, field.gradients(), 0); }, seconds);
    const Timing sh_t = measure(
        ctx, [&] { encode_sh(ctx, 4, dir, n, sh, 16, 0); }, seconds);
    const Timing fwd = measure(
        ctx, [&] { field.forward(pts, dir, n, raw, rgb); }, seconds);
    const Timing dens = measure(
        ctx, [&] { field.density(pts, n, raw); }, seconds);
    const Timing both = measure(
        ctx,
        [&] {
          field.forward(pts, dir, n, raw, rgb);
          field.backward(graw, grgb, n);
        },
        seconds);
    std::uint64_t step = 0;
    const Timing adam = measure(
        ctx, [&] { field.optimizer_step(step++); }, seconds);

    const double mlp_f = field.mlp_flops_per_sample_forward(), mlp_b = field.mlp_flops_per_sample_backward();
    // Encoding arithmetic: per level 8 corners × (2 multiplies for the weight + F fma) + axis setup.
    const double enc_flops = config.grid.levels * (8.0 * (2.0 + 2.0 * config.grid.features_per_level) + 12.0);
    const double bf = grid.forward_bytes_per_sample(), bb = grid.backward_bytes_per_sample();
    auto line = [&](const char* what, const Timing& t, double bytes, double flops) {
      const double sps = double(n) / t.min;
      std::cout << "  " << what << ": " << t.min * 1e3 << " / " << t.median * 1e3 << " ms (min / median of " << t.reps
                << "), " << sps / 1e6 << " M samples/s";
      if (bytes > 0) std::cout << ", " << bytes << " B/sample -> " << sps * bytes / 1e9 << " GB/s";
      if (flops > 0) std::cout << ", " << flops << " FLOP/sample -> " << sps * flops / 1e9 << " GFLOP/s";
      std::cout << "\n";
      return nlohmann::json{{"min_s", t.min},       {"median_s", t.median},      {"reps", t.reps},
                            {"samples_per_s", sps}, {"bytes_per_sample", bytes}, {"flops_per_sample", flops}};
    };
    std::cout << "\n";
    nlohmann::json results;
    results["encode_forward"] = line("hash encoding forward", enc_f, bf, enc_flops);
    results["encode_backward"] = line("hash encoding backward", enc_b, bb, enc_flops);
    results["encode_sh"] = line("SH encoding (degree 4)", sh_t, 12.0 + 64.0, 40.0);
    results["field_forward"] = line("field forward", fwd, 0, mlp_f + enc_flops);
    results["field_density"] = line("field density()", dens, 0, 0);
    results["field_forward_backward"] = line("field forward+backward", both, 0, mlp_f + mlp_b + 2 * enc_flops);
    const double adam_bytes = 4.0 * 4.0 * double(field.parameter_count()) + 4.0 * 3.0 * double(field.parameter_count());
    std::cout << "  Adam step over " << field.parameter_count() << " parameters: " << adam.min * 1e3 << " ms ("
              << adam_bytes / adam.min / 1e9 << " GB/s)\n";
    results["adam_step"] = {{"min_s", adam.min}, {"median_s", adam.median}, {"bytes", adam_bytes}};
    const double mlp_share_f = 1.0 - (enc_f.min + sh_t.min) / fwd.min;
    const double mlp_share_b = 1.0 - (enc_f.min + enc_b.min + sh_t.min) / both.min;
    std::cout << "  MLP (GEMMs + activations) share of the field time: forward " << 100 * mlp_share_f
              << " %, forward+backward " << 100 * mlp_share_b << " %\n"
              << "  training step (forward+backward+Adam): " << (both.min + adam.min) * 1e3 << " ms\n";

    if (!json_path.empty()) {
      nlohmann::json out = {{"device", info.device_name},
                            {"platform", info.platform_name},
                            {"driver", info.driver_version},
                            {"rays", rays},
                            {"samples_per_ray", per_ray},
                            {"config", config.to_json()},
                            {"int64_atomics", grid.uses_int64_atomics()},
                            {"results", results},
                            {"mlp_share_forward", mlp_share_f},
                            {"mlp_share_forward_backward", mlp_share_b}};
      std::ofstream(json_path) << out.dump(2) << "\n";
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "bench_hash: " << e.what() << "\n";
    return 1;
  }
}
