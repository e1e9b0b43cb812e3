// composite_backward against central finite differences of the double-precision forward reference.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/render/composite.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

struct Upstream {
  std::vector<double> colour, depth, acc;  // [R*3], [R], [R]
};

Upstream random_upstream(std::size_t rays, bool with_depth_acc, std::uint32_t seed) {
  Upstream u;
  const std::vector<float> c = random_floats(3 * rays, -1.0f, 1.0f, seed);
  const std::vector<float> d = random_floats(rays, -0.3f, 0.3f, seed + 1);
  const std::vector<float> a = random_floats(rays, -1.0f, 1.0f, seed + 2);
  u.colour.assign(c.begin(), c.end());
  u.depth.assign(rays, 0.0);
  u.acc.assign(rays, 0.0);
  if (with_depth_acc) {
    u.depth.assign(d.begin(), d.end());
    u.acc.assign(a.begin(), a.end());
  }
  return u;
}

struct BackwardRun {
  std::vector<float> grad_raw, grad_rgb;
};

BackwardRun run_backward(Context& ctx, const ref::PackedRays& p, const ref::CompositeSettings& s, const Upstream& u,
                         bool with_depth_acc) {
  DevicePacked d = upload_packed(ctx, p);
  DeviceBuffer<float> g_colour(ctx, to_floats(u.colour), "test.grad_rgb");
  DeviceBuffer<float> g_depth(ctx, to_floats(u.depth), "test.grad_depth");
  DeviceBuffer<float> g_acc(ctx, to_floats(u.acc), "test.grad_acc");
  DeviceBuffer<float> grad_raw = poisoned_floats(ctx, p.samples, "test.grad_raw_sigma");
  DeviceBuffer<float> grad_rgb = poisoned_floats(ctx, 3 * p.samples, "test.grad_sample_rgb");
  composite_backward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, composite_params(s), g_colour,
                     with_depth_acc ? &g_depth : nullptr, with_depth_acc ? &g_acc : nullptr, grad_raw, grad_rgb);
  BackwardRun run{grad_raw.download(), grad_rgb.download()};
  CHECK(guard_damage(run.grad_raw, p.samples) == 0);
  CHECK(guard_damage(run.grad_rgb, 3 * p.samples) == 0);
  return run;
}

// Central difference (h = 1e-5) of ray r's loss <gc, C> + gd D + ga A with respect to raw_sigma[k].
double raw_sigma_difference(const ref::PackedRays& p, const ref::CompositeSettings& s, std::size_t r, std::size_t k,
                            const Upstream& u) {
  const double h = 1e-5;
  ref::PackedRays q = p;
  q.raw_sigma[k] = p.raw_sigma[k] + h;
  const double up = ref::composite_ray_loss(q, s, r, &u.colour[3 * r], u.depth[r], u.acc[r]);
  q.raw_sigma[k] = p.raw_sigma[k] - h;
  const double down = ref::composite_ray_loss(q, s, r, &u.colour[3 * r], u.depth[r], u.acc[r]);
  return (up - down) / (2 * h);
}

}  // namespace

TEST_CASE("composite_backward matches central finite differences per sample", "[render][composite][grad]") {
  Context& ctx = test_context();
  struct Case {
    DensityActivation activation;
    double noise;
    bool depth_acc;
    double termination;
    std::size_t rays;
  };
  constexpr DensityActivation R = DensityActivation::Relu, S = DensityActivation::Softplus, E = DensityActivation::Exp;
  const Case cases[] = {{R, 0, true, 0, 23},  {S, 0, true, 0, 23},      {R, 1, true, 0, 23}, {S, 1, true, 0, 23},
                        {R, 0, false, 0, 23}, {S, 0.5, true, 1e-2, 23}, {R, 1, true, 0, 1},  {E, 0, true, 0, 23},
                        {E, 1, true, 0, 23},  {E, 0.5, true, 1e-2, 23}};
  std::uint32_t seed = 100;
  for (const Case& c : cases) {
    INFO("activation " << int(c.activation) << " noise " << c.noise << " depth+acc " << c.depth_acc << " termination "
                       << c.termination << " rays " << c.rays);
    ref::RandomPackedSpec spec;
    spec.rays = c.rays;
    spec.max_count = c.rays == 1 ? 64 : 24;
    spec.min_count = c.rays == 1 ? 64 : 0;
    spec.raw_lo = c.activation == R ? -2 : -6;
    spec.raw_hi = c.activation == E ? 4 : 6;
    spec.last_delta = (seed % 2) ? 1e10 : 0;
    ref::PackedRays p = ref::random_packed(spec, seed);
    ref::CompositeSettings s;
    s.activation = c.activation;
    s.noise_std = c.noise;
    s.seed = 3;
    s.step = seed;
    s.background[0] = 1.0;
    s.background[1] = 0.5;
    s.background[2] = 0.25;
    s.termination = c.termination;
    const Upstream u = random_upstream(p.rays(), c.depth_acc, seed++);
    const BackwardRun got = run_backward(ctx, p, s, u, c.depth_acc);
    // Reference magnitudes |dtau/draw| (T_{i+1}|g_i| + sum_{j>i} w_j|g_j|) bound the fp32 rounding.
    ref::CompositeResult mags = ref::composite(p, s);
    std::size_t checked = 0;
    for (std::size_t r = 0; r < p.rays(); ++r) {
      const double* gc = &u.colour[3 * r];
      ref::composite_ray(p, s, r, mags, gc, u.depth[r], u.acc[r]);
      for (std::size_t i = 0; i < p.count[r]; ++i) {
        const std::size_t k = p.offset[r] + i;
        INFO("ray " << r << " sample " << i << " raw " << p.raw_sigma[k] << " delta " << p.delta[k]);
        const double x = p.raw_sigma[k] + s.noise_std * ref::density_noise_unit(s.seed, s.step, p.keys[r], cl_uint(i));
        if (c.activation == R && std::fabs(x) < 1e-3) continue;  // ReLU kink
        const double fd = raw_sigma_difference(p, s, r, k, u);
        ref::PackedRays q = p;
        // Kernel: fp32 sums of <= 64 terms (S_i, optical depth: n u = 3.8e-6, u = 2^-24) and exp, expm1, softplus'
        // (<= 3 ulp each): <= ~5e-6 of grad_scale (measured worst 3% of 1e-6); 3e-5 adds room for the noise, fp32
        // in the kernel, double here. 1e-6 |fd| + 1e-9: the double central difference (h^2 terms ~1e-10, 1e-16 / h).
        REQUIRE(std::fabs(got.grad_raw[k] - fd) <= 3e-5 * mags.grad_scale[k] + 1e-6 * std::fabs(fd) + 1e-9);
        for (int ch = 0; ch < 3; ++ch) {
          q = p;
          const double hc = 1e-3;  // the loss is linear in the colours
          q.rgb[3 * k + ch] = p.rgb[3 * k + ch] + hc;
          const double cu = ref::composite_ray_loss(q, s, r, gc, u.depth[r], u.acc[r]);
          q.rgb[3 * k + ch] = p.rgb[3 * k + ch] - hc;
          const double cd = ref::composite_ray_loss(q, s, r, gc, u.depth[r], u.acc[r]);
          const double fdc = (cu - cd) / (2 * hc);
          // dL/dc_i = w_i gc: w_i has the forward's error (1e-5 relative, test_composite.cpp); 1e-7 absolute covers
          // the fp32 noise moving x by ~1e-7, which moves w by delta dx <= 2e-8.
          REQUIRE(std::fabs(got.grad_rgb[3 * k + ch] - fdc) <= 1e-5 * std::fabs(fdc) + 1e-7);
        }
        ++checked;
      }
    }
    CHECK(checked > (c.rays == 1 ? 30u : 100u));  // sanity floor: ~12 samples x 23 rays (or 64) are expected
  }
}

TEST_CASE("composite_backward directional derivative at the seed's sizes", "[render][composite][grad]") {
  Context& ctx = test_context();
  const std::size_t rays = lane_size(4096, 16);  // the simulator: the same checks on fewer rays
  for (std::size_t n : {std::size_t(64), std::size_t(192)}) {
    for (DensityActivation activation :
         {DensityActivation::Relu, DensityActivation::Softplus, DensityActivation::Exp}) {
      const bool smooth = activation != DensityActivation::Relu;  // no kink to avoid, no noise
      INFO("samples " << n << " activation " << int(activation));
      // Dense rays like the seed's: stratified depths in [2, 6], deltas from the spacing, last 1e10.
      ref::PackedRays p;
      p.samples = rays * n;
      p.offset.resize(rays);
      p.count.assign(rays, static_cast<cl_uint>(n));
      p.keys.resize(rays);
      const std::vector<float> jitter = random_floats(p.samples, 0.0f, 1.0f, 5);
      const std::vector<float> raw = random_floats(p.samples, -1.0f, 5.0f, 6);
      const std::vector<float> colour = random_floats(3 * p.samples, 0.0f, 1.0f, 7);
      p.raw_sigma.assign(raw.begin(), raw.end());
      p.rgb.assign(colour.begin(), colour.end());
      p.t.resize(p.samples);
      p.delta.resize(p.samples);
      for (std::size_t r = 0; r < rays; ++r) {
        p.offset[r] = static_cast<cl_uint>(r * n);
        p.keys[r] = static_cast<cl_uint>(r * 31 + 7);
        for (std::size_t k = 0; k < n; ++k) p.t[r * n + k] = 2.0f + 4.0f * float((k + jitter[r * n + k]) / n);
        for (std::size_t k = 0; k < n; ++k)
          p.delta[r * n + k] = k + 1 < n ? float(p.t[r * n + k + 1] - p.t[r * n + k]) : 1e10f;
      }
      ref::CompositeSettings s;
      s.activation = activation;
      s.noise_std = smooth ? 0.0 : 1.0;
      s.seed = 11;
      s.step = 2;
      // Upstream like an MSE gradient 2 (pred - target) / (3R), plus depth and acc terms.
      Upstream u = random_upstream(rays, true, 9);
      for (double& g : u.colour) g *= 2.0 / (3.0 * rays);
      for (double& g : u.depth) g *= 1.0 / rays;
      for (double& g : u.acc) g *= 1.0 / rays;
      const BackwardRun got = run_backward(ctx, p, s, u, true);
      std::vector<float> v_raw = random_floats(p.samples, -1.0f, 1.0f, 12);
      // ReLU: samples whose noisy input x = raw + noise lies within 1e-4 of the kink do not move. The
      // device's fp32 noise differs from the reference's double noise by ~1e-7, so such a sample may sit
      // on the other side of the kink there, which changes its term by O(1) and no tolerance covers.
      if (!smooth)
        for (std::size_t r = 0; r < rays; ++r)
          for (std::size_t k = 0; k < n; ++k) {
            const double x =
                p.raw_sigma[r * n + k] + s.noise_std * ref::density_noise_unit(s.seed, s.step, p.keys[r], cl_uint(k));
            if (std::fabs(x) < 1e-4) v_raw[r * n + k] = 0;
          }
      const std::vector<float> v_rgb = random_floats(3 * p.samples, -1.0f, 1.0f, 13);
      double device = 0, magnitude = 0, fd = 0;
      const double h = 1e-6;
      ref::CompositeResult mags = ref::composite(p, s);
      ref::PackedRays plus = p, minus = p;
      for (std::size_t k = 0; k < p.samples; ++k) {
        plus.raw_sigma[k] += h * v_raw[k];
        minus.raw_sigma[k] -= h * v_raw[k];
        for (int c = 0; c < 3; ++c) {
          plus.rgb[3 * k + c] += h * v_rgb[3 * k + c];
          minus.rgb[3 * k + c] -= h * v_rgb[3 * k + c];
        }
      }
      for (std::size_t r = 0; r < rays; ++r) {
        const double* gc = &u.colour[3 * r];
        fd += (ref::composite_ray_loss(plus, s, r, gc, u.depth[r], u.acc[r]) -
               ref::composite_ray_loss(minus, s, r, gc, u.depth[r], u.acc[r])) /
              (2 * h);
        ref::composite_ray(p, s, r, mags, gc, u.depth[r], u.acc[r]);
      }
      for (std::size_t k = 0; k < p.samples; ++k) {
        REQUIRE(std::isfinite(got.grad_raw[k]));
        device += double(got.grad_raw[k]) * v_raw[k];
        magnitude += mags.grad_scale[k] * std::fabs(v_raw[k]);
        for (int c = 0; c < 3; ++c) {
          device += double(got.grad_rgb[3 * k + c]) * v_rgb[3 * k + c];
          magnitude += std::fabs(got.grad_rgb[3 * k + c] * v_rgb[3 * k + c]);
        }
      }
      INFO("device " << device << " finite differences " << fd << " magnitude " << magnitude);
      // Statistical bounds: each term's error (<= (n u + ~10 ulp) of it, 1.2e-5 at n = 192) has a random sign, so
      // |device - fd| stays ~1e-6 of |fd| (PoCL: 1e-6 with ReLU + fp32 noise, 2e-8 without) and ~1e-6 / sqrt(terms)
      // of the sum of |terms| (PoCL: < 3e-10; ~1.6e-8 at the simulator's 16 rays x 64 x 4 terms).
      CHECK(std::fabs(device - fd) <= 1e-7 * magnitude);
      CHECK(std::fabs(device - fd) <= 2e-5 * std::fabs(fd));
    }
  }
}

TEST_CASE("a per-ray background composites and differentiates as that ray's own colour", "[render][composite][grad]") {
  // Random-background training gives every ray its own bg: forward against the double reference run
  // with that ray's bg, backward against central differences of that ray's loss (bounds as above).
  Context& ctx = test_context();
  for (const bool softplus : {false, true}) {
    INFO("softplus " << softplus);
    ref::RandomPackedSpec spec;
    spec.rays = 37;
    spec.max_count = 24;
    spec.raw_lo = softplus ? -6 : -2;
    spec.raw_hi = 6;
    const ref::PackedRays p = ref::random_packed(spec, softplus ? 501 : 502);
    const std::vector<float> backgrounds = random_floats(3 * p.rays(), 0.0f, 1.0f, 503);
    ref::CompositeSettings s;
    s.activation = softplus ? DensityActivation::Softplus : DensityActivation::Relu;
    s.background[0] = s.background[1] = s.background[2] = 0.5;  // the shared colour, which must be ignored
    DevicePacked d = upload_packed(ctx, p);
    DeviceBuffer<float> ray_background(ctx, backgrounds, "test.ray_background");
    CompositeParams params = composite_params(s);
    params.ray_background = &ray_background;
    CompositeOutputs out;
    out.rgb = poisoned_floats(ctx, 3 * p.rays(), "test.out_rgb");
    out.depth = poisoned_floats(ctx, p.rays(), "test.out_depth");
    out.acc = poisoned_floats(ctx, p.rays(), "test.out_acc");
    out.weights = poisoned_floats(ctx, p.samples, "test.out_weights");
    composite_forward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, params, out);
    const Upstream u = random_upstream(p.rays(), true, 504);
    DeviceBuffer<float> g_colour(ctx, to_floats(u.colour), "test.grad_rgb");
    DeviceBuffer<float> g_depth(ctx, to_floats(u.depth), "test.grad_depth");
    DeviceBuffer<float> g_acc(ctx, to_floats(u.acc), "test.grad_acc");
    DeviceBuffer<float> grad_raw = poisoned_floats(ctx, p.samples, "test.grad_raw_sigma");
    DeviceBuffer<float> grad_rgb = poisoned_floats(ctx, 3 * p.samples, "test.grad_sample_rgb");
    composite_backward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, params, g_colour, &g_depth,
                       &g_acc, grad_raw, grad_rgb);
    const std::vector<float> rgb = out.rgb.download(), got_raw = grad_raw.download();
    CHECK(guard_damage(rgb, 3 * p.rays()) == 0);
    CHECK(guard_damage(got_raw, p.samples) == 0);
    std::size_t checked = 0;
    for (std::size_t r = 0; r < p.rays(); ++r) {
      INFO("ray " << r << " count " << p.count[r]);
      ref::CompositeSettings own = s;
      for (int c = 0; c < 3; ++c) own.background[c] = backgrounds[3 * r + c];
      ref::CompositeResult want = ref::composite(p, own);
      const double* gc = &u.colour[3 * r];
      ref::composite_ray(p, own, r, want, gc, u.depth[r], u.acc[r]);
      // n <= 24, no noise: the budget of close() in test_composite.cpp (sums n u = 1.4e-6, exp/expm1/softplus
      // ulps): 1e-5 relative + 1e-6.
      for (int c = 0; c < 3; ++c)
        REQUIRE(std::fabs(rgb[3 * r + c] - want.rgb[3 * r + c]) <= 1e-5 * std::fabs(want.rgb[3 * r + c]) + 1e-6);
      for (std::size_t i = 0; i < p.count[r]; ++i) {
        const std::size_t k = p.offset[r] + i;
        if (!softplus && std::fabs(p.raw_sigma[k]) < 1e-3) continue;  // ReLU kink
        const double fd = raw_sigma_difference(p, own, r, k, u);
        // As in the first test case: <= ~(n u + 10 ulp) of grad_scale, n <= 24.
        REQUIRE(std::fabs(got_raw[k] - fd) <= 3e-5 * want.grad_scale[k] + 1e-6 * std::fabs(fd) + 1e-9);
        ++checked;
      }
    }
    CHECK(checked > 100u);  // sanity floor: ~12 samples x 37 rays are expected
  }
}

TEST_CASE("exp density: slope exp(x) below its bound, exactly 0 at and past it, NaN through",
          "[render][composite][grad]") {
  // One sample per ray with tiny deltas, so tau = sigma delta stays far from saturation (e^15 * 1e-9 = 3.3e-3):
  // below the bound the gradient is that of the reference (central differences above cover it); at or past
  // x = 15, sigma is the constant e^15 and the kernel's raw-density gradient must be exactly 0 (not the
  // e^x a smooth exp would give); a NaN raw density gives a NaN gradient, never a silent 0.
  Context& ctx = test_context();
  ref::PackedRays p;
  const double raws[] = {14.0, 14.999, double(kExpDensityMax), 15.001, 20.0, 80.0, std::nan("")};
  const std::size_t rays = sizeof(raws) / sizeof(raws[0]);
  p.samples = rays;
  for (std::size_t r = 0; r < rays; ++r) {
    p.offset.push_back(cl_uint(r));
    p.count.push_back(1);
    p.keys.push_back(cl_uint(r));
    p.raw_sigma.push_back(raws[r]);
    p.delta.push_back(1e-9);
    p.t.push_back(1.0);
    for (int c = 0; c < 3; ++c) p.rgb.push_back(0.25 * (c + 1));
  }
  ref::CompositeSettings s;
  s.activation = DensityActivation::Exp;
  s.background[0] = s.background[1] = s.background[2] = 1.0;
  const Upstream u = random_upstream(rays, true, 77);
  const BackwardRun got = run_backward(ctx, p, s, u, true);
  for (std::size_t r = 0; r + 1 < rays; ++r) {
    INFO("raw " << raws[r]);
    if (raws[r] < kExpDensityMax) {
      REQUIRE(got.grad_raw[r] != 0.0f);  // slope exp(x) ~ 1e6: far from 0
      REQUIRE(std::isfinite(got.grad_raw[r]));
    } else {
      REQUIRE(got.grad_raw[r] == 0.0f);
    }
  }
  REQUIRE(std::isnan(got.grad_raw[rays - 1]));
}
