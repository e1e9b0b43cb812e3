// bench_mlp: GEMM rates of the vanilla NeRF MLP's forward and backward at 4096·64 rows, and the
// whole network's samples/s for forward and forward+backward, on the selected device.
// Usage: bench_mlp [--rows N] [--device SEL] [--seconds S] [--reps R] [--json FILE] [--width W]
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench_timing.h"
#include "nerfcl/cl/gemm.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/nn/mlp.h"

using namespace nerfcl;

using nerfcl::bench::arg;
using nerfcl::bench::measure;
using nerfcl::bench::Timing;

int main(int argc, char** argv) {
  try {
    for (int i = 1; i < argc; ++i)
      if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
        std::cout << "bench_mlp [--rows N (4096*64)] [--device SEL] [--seconds S (2)] [--reps R (2)] [--json FILE] "
                     "[--width W (256)]\n"
                     "  each measurement: one warm-up run, then at least R timed runs and at least S seconds\n";
        return 0;
      }
    const std::size_t rows = std::stoull(arg(argc, argv, "--rows", std::to_string(4096 * 64)));
    const double seconds = std::stod(arg(argc, argv, "--seconds", "2"));
    const int reps = std::max(1, std::stoi(arg(argc, argv, "--reps", "2")));
    const std::string json_path = arg(argc, argv, "--json", "");
    MlpConfig config;
    config.width = std::stoi(arg(argc, argv, "--width", "256"));
    auto ctx_ptr = Context::open(arg(argc, argv, "--device", ""));
    Context& ctx = *ctx_ptr;
    apply_gemm_tuning(ctx);  // the device's record or nerfcl's shipped choice, as every command runs
    const DeviceInfo& info = ctx.info();
    std::cout << "device: " << info.device_name << " (" << info.platform_name << ", driver " << info.driver_version
              << ", " << info.compute_units << " CUs)\nrows: " << rows << ", network: " << config.to_json().dump()
              << "\n";

    NerfMlp net(ctx, config, rows, 1);
    const double fwd_flops = net.flops_per_sample_forward(), bwd_flops = net.flops_per_sample_backward();
    std::cout << "FLOPs per sample (2 x multiply-adds of the GEMMs): forward " << fwd_flops << ", backward "
              << bwd_flops << " (dW and dX, no input gradients), parameters " << net.parameter_count() << "\n";

    // 1. Each distinct GEMM shape alone, on dense operands (lda/ldb = their column counts).
    std::map<GemmShape, Timing> shape_time;
    nlohmann::json shapes_json = nlohmann::json::array();
    std::cout << "\nper-shape GEMM (min / median seconds, GFLOP/s at the min):\n";
    for (const GemmShape& s : net.gemm_shapes(rows)) {
      const std::size_t a_rows = s.trans_a ? s.k : s.m, a_cols = s.trans_a ? s.m : s.k;
      const std::size_t b_rows = s.trans_b ? s.n : s.k, b_cols = s.trans_b ? s.k : s.n;
      DeviceBuffer<float> a(ctx, a_rows * a_cols, "bench.a"), b(ctx, b_rows * b_cols, "bench.b"),
          c(ctx, s.m * s.n, "bench.c");
      a.fill(0.01f);
      b.fill(0.02f);
      const Timing t = measure(
          ctx,
          [&] {
            gemm(ctx, s.trans_a ? Transpose::Yes : Transpose::No, s.trans_b ? Transpose::Yes : Transpose::No, s.m, s.n,
                 s.k, 1.0f, a, 0, a_cols, b, 0, b_cols, 0.0f, c, 0, s.n);
          },
          seconds / 4, reps);
      shape_time[s] = t;
      const double rate = s.flops() / t.min / 1e9;
      std::cout << "  " << s.to_string() << ": " << t.min << " / " << t.median << " s, " << rate << " GFLOP/s\n";
      shapes_json.push_back({{"shape", s.to_string()}, {"min_s", t.min}, {"median_s", t.median}, {"gflops", rate}});
    }
    auto phase_rate = [&](const std::vector<GemmShape>& calls, double& seconds_out) {
      double flops = 0;
      seconds_out = 0;
      for (const GemmShape& s : calls) {
        flops += s.flops();
        seconds_out += shape_time.at(s).min;
      }
      return flops / seconds_out / 1e9;
    };
    double fwd_gemm_s = 0, bwd_gemm_s = 0;
    const double fwd_gemm_rate = phase_rate(net.forward_gemm_calls(rows), fwd_gemm_s);
    const double bwd_gemm_rate = phase_rate(net.backward_gemm_calls(rows), bwd_gemm_s);
    std::cout << "forward GEMMs: " << fwd_gemm_rate << " GFLOP/s (" << fwd_gemm_s
              << " s)\nbackward GEMMs: " << bwd_gemm_rate << " GFLOP/s (" << bwd_gemm_s << " s)\n";

    // 2. The whole network, kernels included.
    DeviceBuffer<float> pos(ctx, rows * config.position_dim, "bench.pos"),
        dir(ctx, rows * config.direction_dim, "bench.dir");
    pos.fill(0.5f);
    dir.fill(0.25f);
    DeviceBuffer<float> sigma(ctx, rows, "bench.sigma"), rgb(ctx, 3 * rows, "bench.rgb");
    DeviceBuffer<float> gsigma(ctx, rows, "bench.gsigma"), grgb(ctx, 3 * rows, "bench.grgb");
    gsigma.fill(1e-3f);
    grgb.fill(1e-3f);
    const Timing fwd = measure(
        ctx, [&] { net.forward(pos, dir, rows, sigma, rgb); }, seconds, reps);
    const Timing inf = measure(
        ctx, [&] { net.forward_inference(pos, dir, rows, sigma, rgb); }, seconds, reps);
    const Timing both = measure(
        ctx,
        [&] {
          net.forward(pos, dir, rows, sigma, rgb);
          net.backward(gsigma, grgb, rows);
        },
        seconds, reps);
    const double fwd_sps = rows / fwd.min, inf_sps = rows / inf.min, both_sps = rows / both.min;
    std::cout << "\nnetwork forward: " << fwd.min << " / " << fwd.median << " s = " << fwd_sps << " samples/s ("
              << fwd_sps * fwd_flops / 1e9 << " GFLOP/s)\n"
              << "network forward_inference: " << inf.min << " s = " << inf_sps << " samples/s\n"
              << "network forward+backward: " << both.min << " / " << both.median << " s = " << both_sps
              << " samples/s (" << both_sps * (fwd_flops + bwd_flops) / 1e9 << " GFLOP/s)\n"
              << "activation memory: " << net.activation_bytes() / 1048576.0 << " MiB, GEMM workspace "
              << gemm_workspace_bytes(ctx) / 1048576.0 << " MiB\n";

    if (!json_path.empty()) {
      nlohmann::json out = {
          {"device", info.device_name},
          {"platform", info.platform_name},
          {"driver", info.driver_version},
          {"rows", rows},
          {"network", config.to_json()},
          {"flops_per_sample", {{"forward", fwd_flops}, {"backward", bwd_flops}}},
          {"gemm_shapes", shapes_json},
          {"forward_gemm_gflops", fwd_gemm_rate},
          {"backward_gemm_gflops", bwd_gemm_rate},
          {"forward", {{"min_s", fwd.min}, {"median_s", fwd.median}, {"samples_per_s", fwd_sps}}},
          {"forward_inference", {{"min_s", inf.min}, {"median_s", inf.median}, {"samples_per_s", inf_sps}}},
          {"forward_backward", {{"min_s", both.min}, {"median_s", both.median}, {"samples_per_s", both_sps}}}};
      std::ofstream(json_path) << out.dump(2) << "\n";
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "bench_mlp: " << e.what() << "\n";
    return 1;
  }
}
