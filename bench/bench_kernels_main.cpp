// Throughput of the render and loss kernels at the seed's sizes (4096 rays x 64 and x 192 samples):
// warm-up, repetitions calibrated to ~0.5 s per op, min and median time, items/s and GB/s of the bytes
// each kernel must move.
#include "bench_kernels_main.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <cxxopts.hpp>
#include <functional>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../src/app/bench_metadata.h"
#include "nerfcl/nn/encode_frequency.h"
#include "nerfcl/nn/loss.h"
#include "nerfcl/render/composite.h"
#include "nerfcl/render/importance.h"
#include "nerfcl/render/ndc.h"
#include "nerfcl/train/checkpoint.h"

namespace nerfcl::bench {

namespace {

// One benchmarked call: what it processes and the bytes it must read and write at the least.
struct Op {
  std::string name;
  std::size_t rays = 0, samples = 0;  // samples = 0 for per-ray ops
  double bytes = 0;
  std::function<void()> run;
};

struct OpTiming {
  double min_s = 0, median_s = 0;
  std::size_t reps = 0;
};

OpTiming measure(Context& ctx, const Op& op, double target_s) {
  using clock = std::chrono::steady_clock;
  for (int i = 0; i < 3; ++i) op.run();  // builds the programs, warms caches and clocks
  ctx.finish();
  auto once = [&] {
    const auto start = clock::now();
    op.run();
    ctx.finish();
    return std::chrono::duration<double>(clock::now() - start).count();
  };
  const double first = once();
  const std::size_t reps =
      std::clamp<std::size_t>(static_cast<std::size_t>(target_s / std::max(first, 1e-7)), 5, 100000);
  std::vector<double> times(reps);
  for (double& t : times) t = once();
  std::sort(times.begin(), times.end());
  return OpTiming{times.front(), times[reps / 2], reps};
}

std::vector<float> uniform(std::size_t n, float lo, float hi, unsigned seed) {
  std::vector<float> v(n);
  unsigned state = seed * 2654435761u + 1;
  for (float& x : v) {
    state = state * 1664525u + 1013904223u;
    x = lo + (hi - lo) * float(state >> 8) / 16777216.0f;
  }
  return v;
}

// All buffers of one size configuration, allocated once (nothing is allocated while timing).
struct Workload {
  std::size_t rays, n;
  DeviceBuffer<nerfcl_camera> cameras, lens_cameras;  // the same cameras pinhole and with the fox's lens
  DeviceBuffer<cl_uint> pixel_ids;
  RayBuffers ray_buffers, ndc_rays;
  SampleLayout layout;
  DeviceBuffer<float> t, points, view_dirs, delta, raw_sigma, rgb, encoded_pos, encoded_dir;
  CompositeOutputs out;
  DeviceBuffer<float> grad_rgb, grad_depth, grad_raw, grad_sample_rgb;
  DeviceBuffer<float> images, target, grad_pred, losses;
  LossWorkspace loss_workspace;
  DeviceBuffer<float> coarse_t, coarse_w, merged;

  Workload(Context& ctx, std::size_t r, std::size_t samples_per_ray)
      : rays(r),
        n(samples_per_ray),
        ray_buffers(ctx, r),
        ndc_rays(ctx, r),
        layout(ctx, r),
        out(ctx, r, r * samples_per_ray),
        loss_workspace(ctx) {
    const std::size_t s = r * n, images_n = 20, width = 400, height = 400;
    std::vector<nerfcl_camera> cams(images_n);
    for (std::size_t i = 0; i < images_n; ++i) {
      nerfcl_camera& c = cams[i];
      std::memset(&c, 0, sizeof c);
      c.rotation[0] = c.rotation[4] = c.rotation[8] = 1.0f;
      c.origin[2] = 4.0f + 0.01f * i;
      c.fx = c.fy = 555.0f;
      c.cx = width / 2.0f;
      c.cy = height / 2.0f;
      c.width = static_cast<int>(width);
      c.height = static_cast<int>(height);
    }
    cameras = DeviceBuffer<nerfcl_camera>(ctx, cams, "bench.cameras");
    for (nerfcl_camera& c : cams) {  // instant-ngp's fox: OPENCV k1 k2 p1 p2
      c.k1 = 0.0578421f;
      c.k2 = -0.0805099f;
      c.p1 = -0.000980296f;
      c.p2 = 0.00015575f;
    }
    lens_cameras = DeviceBuffer<nerfcl_camera>(ctx, cams, "bench.lens_cameras");
    std::vector<cl_uint> ids(r);
    for (std::size_t i = 0; i < r; ++i) ids[i] = static_cast<cl_uint>((i * 2654435761u) % (images_n * width * height));
    pixel_ids = DeviceBuffer<cl_uint>(ctx, ids, "bench.pixel_ids");
    t = DeviceBuffer<float>(ctx, s, "bench.t");
    points = DeviceBuffer<float>(ctx, 3 * s, "bench.points");
    view_dirs = DeviceBuffer<float>(ctx, 3 * s, "bench.view_dirs");
    delta = DeviceBuffer<float>(ctx, s, "bench.delta");
    raw_sigma = DeviceBuffer<float>(ctx, uniform(s, -1.0f, 5.0f, 1), "bench.raw_sigma");
    rgb = DeviceBuffer<float>(ctx, uniform(3 * s, 0.0f, 1.0f, 2), "bench.rgb");
    encoded_pos = DeviceBuffer<float>(ctx, 63 * s, "bench.encoded_pos");
    encoded_dir = DeviceBuffer<float>(ctx, 27 * s, "bench.encoded_dir");
    grad_rgb = DeviceBuffer<float>(ctx, uniform(3 * r, -1e-4f, 1e-4f, 3), "bench.grad_rgb");
    grad_depth = DeviceBuffer<float>(ctx, uniform(r, -1e-4f, 1e-4f, 4), "bench.grad_depth");
    grad_raw = DeviceBuffer<float>(ctx, s, "bench.grad_raw");
    grad_sample_rgb = DeviceBuffer<float>(ctx, 3 * s, "bench.grad_sample_rgb");
    images = DeviceBuffer<float>(ctx, uniform(images_n * width * height * 3, 0.0f, 1.0f, 5), "bench.images");
    target = DeviceBuffer<float>(ctx, 3 * r, "bench.target");
    grad_pred = DeviceBuffer<float>(ctx, 3 * r, "bench.grad_pred");
    losses = DeviceBuffer<float>(ctx, 1, "bench.losses");
    coarse_t = DeviceBuffer<float>(ctx, r * 64, "bench.coarse_t");
    coarse_w = DeviceBuffer<float>(ctx, uniform(r * 64, 0.0f, 1.0f, 6), "bench.coarse_w");
    merged = DeviceBuffer<float>(ctx, r * 192, "bench.merged");
    // Valid inputs for the later stages.
    rays_generate(ctx, cameras, pixel_ids, r, ray_buffers);
    layout_dense(ctx, r, n, layout);
    samples_stratified(ctx, ray_buffers, r, n, 2.0f, 6.0f, true, RandomKey{1, 1}, t);
    samples_points(ctx, ray_buffers, layout, r, t, points, view_dirs, delta);
    samples_stratified(ctx, ray_buffers, r, 64, 2.0f, 6.0f, true, RandomKey{1, 1}, coarse_t);
    ctx.finish();
  }
};

}  // namespace

int bench_kernels_main(int argc, char** argv) {
  const std::string program = argc > 0 ? argv[0] : "bench_kernels";
  std::string device, json_path;
  double target_s = 0.5;
  std::size_t rays = 4096;
  try {
    cxxopts::Options options(program, "Time, items/s and GB/s of the rendering kernels at 64 and 192 samples per ray");
    options.add_options()("device", "OpenCL device: index or name substring",
                          cxxopts::value<std::string>()->default_value(""))(
        "json", "also write the results (with device, driver, CLBlast, PoCL, git, date)",
        cxxopts::value<std::string>()->default_value(""))("seconds", "timing per kernel (repetitions calibrated to it)",
                                                          cxxopts::value<double>()->default_value("0.5"))(
        "rays", "rays per launch", cxxopts::value<std::size_t>()->default_value("4096"))("h,help", "show this help");
    const cxxopts::ParseResult parsed = options.parse(argc, argv);
    if (parsed.count("help")) {
      std::cout << options.help() << "\n";
      return 0;
    }
    if (!parsed.unmatched().empty())
      throw std::runtime_error("unexpected argument '" + parsed.unmatched().front() + "'");
    device = parsed["device"].as<std::string>();
    json_path = parsed["json"].as<std::string>();
    target_s = parsed["seconds"].as<double>();
    rays = parsed["rays"].as<std::size_t>();
    if (!(target_s > 0.0) || rays == 0) throw std::runtime_error("--seconds and --rays must be positive");
  } catch (const std::exception& e) {
    std::cerr << program << ": " << e.what() << " (see --help)\n";
    return 2;
  }
  try {
    std::unique_ptr<Context> ctx_owner = Context::open(device);
    Context& ctx = *ctx_owner;
    const DeviceInfo& info = ctx.info();
    const app::BenchMetadata meta = app::bench_metadata(info);
    std::printf("device: %s (%s, driver %s)\n", info.device_name.c_str(), info.platform_name.c_str(),
                info.driver_version.c_str());
    std::printf("%-28s %6s %7s %10s %10s %9s %12s %8s\n", "kernel", "rays", "samples", "min_us", "median_us", "reps",
                "items/s", "GB/s");
    nlohmann::json results = nlohmann::json::array();
    for (std::size_t n : {std::size_t(64), std::size_t(192)}) {
      Workload w(ctx, rays, n);
      const std::size_t r = rays, s = rays * n;
      const double R = double(r), S = double(s);
      CompositeParams params, noisy;
      noisy.noise_std = 1.0f;
      noisy.key = RandomKey{1, 2};
      std::vector<Op> ops = {
          {"rays_generate", r, 0, R * (4 + 24 + 4),
           [&] { rays_generate(ctx, w.cameras, w.pixel_ids, r, w.ray_buffers); }},
          {"rays_generate_opencv_lens", r, 0, R * (4 + 24 + 4),
           [&] { rays_generate(ctx, w.lens_cameras, w.pixel_ids, r, w.ray_buffers); }},
          {"rays_to_ndc", r, 0, R * 2 * (24 + 4),
           [&] {
             rays_to_ndc(ctx, w.ray_buffers, r, NdcSpace{{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 8}, 1, 2, 2}, w.ndc_rays);
           }},
          {"layout_dense", r, 0, R * 8, [&] { layout_dense(ctx, r, n, w.layout); }},
          {"samples_stratified_jitter", r, s, R * 4 + S * 4,
           [&] {
             samples_stratified(ctx, w.ray_buffers, r, n, 2.0f, 6.0f, true, RandomKey{1, 3}, w.t);
           }},
          {"samples_points", r, s, R * 32 + S * 32,
           [&] { samples_points(ctx, w.ray_buffers, w.layout, r, w.t, w.points, w.view_dirs, w.delta); }},
          {"encode_frequency_L10", r, s, S * (12 + 63 * 4),
           [&] { encode_frequency(ctx, FrequencyEncoding{}, w.points, s, w.encoded_pos, 63, 0); }},
          {"encode_frequency_L4", r, s, S * (12 + 27 * 4),
           [&] {
             encode_frequency(ctx, FrequencyEncoding{4, true, false}, w.view_dirs, s, w.encoded_dir, 27, 0);
           }},
          {"composite_forward", r, s, R * 32 + S * 28,
           [&] {
             composite_forward(ctx, w.layout, w.ray_buffers, r, w.raw_sigma, w.rgb, w.delta, w.t, params, w.out);
           }},
          {"composite_forward_noise", r, s, R * 32 + S * 28,
           [&] { composite_forward(ctx, w.layout, w.ray_buffers, r, w.raw_sigma, w.rgb, w.delta, w.t, noisy, w.out); }},
          {"composite_backward", r, s, R * 32 + S * 40,
           [&] {
             composite_backward(ctx, w.layout, w.ray_buffers, r, w.raw_sigma, w.rgb, w.delta, w.t, params, w.grad_rgb,
                                &w.grad_depth, nullptr, w.grad_raw, w.grad_sample_rgb);
           }},
          {"composite_backward_noise", r, s, R * 32 + S * 40,
           [&] {
             composite_backward(ctx, w.layout, w.ray_buffers, r, w.raw_sigma, w.rgb, w.delta, w.t, noisy, w.grad_rgb,
                                &w.grad_depth, nullptr, w.grad_raw, w.grad_sample_rgb);
           }},
          {"gather_pixels", r, 0, R * (4 + 12 + 12), [&] { gather_pixels(ctx, w.images, w.pixel_ids, r, w.target); }},
          {"mse_loss", r, 0, R * (24 + 12),
           [&] { mse_loss(ctx, w.out.rgb, w.target, r, 1.0f, w.grad_pred, w.losses, 0, w.loss_workspace); }},
      };
      if (n == 192) {  // coarse 64 -> merged 64 + 128, the seed's hierarchical sampling
        ops.push_back({"samples_importance_64+128", r, r * 192, R * (4 + 64 * 8 + 192 * 4), [&] {
                         samples_importance(ctx, w.ray_buffers, r, w.coarse_t, w.coarse_w, 64, 128, false,
                                            RandomKey{1, 4}, w.merged);
                       }});
      }
      for (const Op& op : ops) {
        const OpTiming timing = measure(ctx, op, target_s);
        const double items = op.samples ? double(op.samples) : double(op.rays);
        const double items_per_s = items / timing.min_s, gbps = op.bytes / timing.min_s * 1e-9;
        std::printf("%-28s %6zu %7zu %10.1f %10.1f %9zu %12.4g %8.2f\n", op.name.c_str(), op.rays, op.samples,
                    timing.min_s * 1e6, timing.median_s * 1e6, timing.reps, items_per_s, gbps);
        results.push_back({{"kernel", op.name},
                           {"rays", op.rays},
                           {"samples", op.samples},
                           {"bytes", op.bytes},
                           {"min_s", timing.min_s},
                           {"median_s", timing.median_s},
                           {"reps", timing.reps},
                           {op.samples ? "samples_per_s" : "rays_per_s", items_per_s},
                           {"gb_per_s", gbps}});
      }
    }
    if (!json_path.empty()) {
      nlohmann::json doc = meta.to_json();
      doc["platform"] = info.platform_name;
      doc["opencl_c"] = info.opencl_c_version;
      doc["target_seconds"] = target_s;
      doc["timing"] = "host wall clock per call including clFinish";
      doc["results"] = results;
      write_file_atomic(json_path, doc.dump(2) + "\n");
      std::printf("wrote %s\n", json_path.c_str());
    }
  } catch (const std::exception& e) {
    std::cerr << program << ": " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace nerfcl::bench
