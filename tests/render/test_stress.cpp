// Numerical stress suite: extreme densities, deltas, weights and layouts must give finite, bounded outputs.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/render/composite.h"
#include "nerfcl/render/importance.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// Runs forward and backward on p and checks every output: finite, weights >= 0, sum <= 1 + 1e-6,
// acc in [0, 1 + 1e-6], colour within the range of sample colours and background (here [0, 1]),
// depth within [0, max t] and >= acc * min t (less rounding).
void check_composite(Context& ctx, const ref::PackedRays& p, const ref::CompositeSettings& s) {
  DevicePacked d = upload_packed(ctx, p);
  CompositeOutputs out;
  out.rgb = poisoned_floats(ctx, 3 * p.rays(), "stress.rgb");
  out.depth = poisoned_floats(ctx, p.rays(), "stress.depth");
  out.acc = poisoned_floats(ctx, p.rays(), "stress.acc");
  out.weights = poisoned_floats(ctx, p.samples, "stress.weights");
  const CompositeParams params = composite_params(s);
  composite_forward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, params, out);
  const std::vector<float> grad_colour = random_floats(3 * p.rays(), -1.0f, 1.0f, 3);
  const std::vector<float> grad_other = random_floats(p.rays(), -1.0f, 1.0f, 4);
  DeviceBuffer<float> g_colour(ctx, grad_colour, "stress.grad_rgb"), g_other(ctx, grad_other, "stress.grad_other");
  DeviceBuffer<float> grad_raw = poisoned_floats(ctx, p.samples, "stress.grad_raw");
  DeviceBuffer<float> grad_rgb = poisoned_floats(ctx, 3 * p.samples, "stress.grad_sample_rgb");
  composite_backward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, params, g_colour, &g_other,
                     &g_other, grad_raw, grad_rgb);
  const std::vector<float> rgb = out.rgb.download(), depth = out.depth.download(), acc = out.acc.download();
  const std::vector<float> w = out.weights.download(), gr = grad_raw.download(), gc = grad_rgb.download();
  for (std::size_t r = 0; r < p.rays(); ++r) {
    INFO("ray " << r << " count " << p.count[r]);
    double sum = 0, t_min = 1e30, t_max = 0;
    for (std::size_t i = 0; i < p.count[r]; ++i) {
      const std::size_t k = p.offset[r] + i;
      INFO("sample " << i << " raw " << p.raw_sigma[k] << " delta " << p.delta[k]);
      REQUIRE(std::isfinite(w[k]));
      REQUIRE(w[k] >= 0.0f);
      REQUIRE(std::isfinite(gr[k]));
      for (int c = 0; c < 3; ++c) REQUIRE(std::isfinite(gc[3 * k + c]));
      sum += w[k];
      t_min = std::min(t_min, p.t[k]);
      t_max = std::max(t_max, p.t[k]);
    }
    // The weights telescope to 1 - T_end; each fp32 w = exp * -expm1 errs by <= 6.5 ulp (13 u, u = 2^-24), so their
    // double sum errs by <= 7.7e-7 even if every error is biased alike, plus the optical sum's random-sign rounding.
    REQUIRE(sum <= 1.0 + 1e-6);
    REQUIRE(std::isfinite(acc[r]));
    REQUIRE(acc[r] >= 0.0f);
    // acc is the kernel's fp32 sum of those weights: its adds round while it grows (later terms are tiny), ~sqrt(n) u.
    REQUIRE(acc[r] <= 1.0f + 1e-6f);
    // colour = sum w c + (1 - acc) bg with c, bg in [0, 1]: inside [0, 1] up to acc's excess over 1 and rounding.
    for (int c = 0; c < 3; ++c) {
      REQUIRE(std::isfinite(rgb[3 * r + c]));
      REQUIRE(rgb[3 * r + c] >= -1e-6f);
      REQUIRE(rgb[3 * r + c] <= 1.0f + 1e-6f);
    }
    REQUIRE(std::isfinite(depth[r]));
    REQUIRE(depth[r] >= 0.0f);
    if (p.count[r] > 0) {
      // depth = sum w t <= (sum w) t_max: the weights' excess (above) plus the depth sum's rounding.
      REQUIRE(depth[r] <= t_max * (1 + 1e-6));
      // depth >= acc t_min: two separate fp32 sums of n <= 1024 terms; 1e-5 = 170 u covers their random-sign
      // rounding (~2 sqrt(n / 3) u; all aligned would be 2 n u = 1.2e-4); 1e-6 absolute for acc near 0.
      REQUIRE(depth[r] >= acc[r] * t_min * (1 - 1e-5) - 1e-6);
    } else {
      REQUIRE(depth[r] == 0.0f);  // no samples: the kernel writes its initial 0.0f sums, exact
      REQUIRE(acc[r] == 0.0f);
    }
  }
}

ref::PackedRays dense_rays(std::size_t rays, std::size_t n, double raw, double delta, std::uint32_t seed) {
  ref::RandomPackedSpec spec;
  spec.rays = rays;
  spec.min_count = spec.max_count = n;
  spec.gaps = false;
  ref::PackedRays p = ref::random_packed(spec, seed);
  p.raw_sigma.assign(p.samples, raw);
  p.delta.assign(p.samples, delta);
  return p;
}

}  // namespace

TEST_CASE("compositing survives extreme densities and deltas", "[render][stress]") {
  Context& ctx = test_context();
  for (DensityActivation activation : {DensityActivation::Relu, DensityActivation::Softplus, DensityActivation::Exp}) {
    for (double noise : {0.0, 1.0}) {
      ref::CompositeSettings s;
      s.activation = activation;
      s.noise_std = noise;
      s.background[1] = 0.0;
      INFO("activation " << int(activation) << " noise " << noise);
      SECTION("zero, huge and negative densities") {
        for (double raw : {0.0, 1e6, 1e30, -1e30, -5.0, 3e38}) {
          INFO("raw " << raw);
          check_composite(ctx, dense_rays(8, 64, raw, 0.05, 1), s);
          ref::PackedRays p = dense_rays(8, 64, raw, 0.05, 2);
          for (std::size_t r = 0; r < p.rays(); ++r) p.delta[p.offset[r] + 63] = 1e10;  // the seed's last delta
          check_composite(ctx, p, s);
        }
      }
      SECTION("deltas from 1e-12 to 1e10 (log-uniform), random densities") {
        ref::RandomPackedSpec spec;
        spec.rays = 50;
        spec.max_count = 80;
        spec.raw_lo = -1e3;
        spec.raw_hi = 1e6;
        spec.delta_lo = 1e-12;
        spec.delta_hi = 1e10;
        check_composite(ctx, ref::random_packed(spec, 5), s);
        for (double delta : {0.0, 1e-12, 1e10, 1e30}) {
          INFO("delta " << delta);
          check_composite(ctx, dense_rays(4, 32, 2.0, delta, 6), s);
          check_composite(ctx, dense_rays(4, 32, 1e30, delta, 6), s);
        }
      }
      SECTION("rays that miss: no samples, or zero density everywhere; 1 and 1024 samples per ray") {
        check_composite(ctx, dense_rays(5, 0, 1.0, 0.1, 7), s);
        check_composite(ctx, dense_rays(5, 1, 1.0, 1e10, 7), s);
        check_composite(ctx, dense_rays(3, 1024, -1.0, 0.004, 8), s);
        ref::RandomPackedSpec spec;
        spec.rays = 6;
        spec.min_count = spec.max_count = 1024;
        spec.raw_lo = -2;
        spec.raw_hi = 50;
        spec.delta_lo = 1e-4;
        spec.delta_hi = 0.01;
        check_composite(ctx, ref::random_packed(spec, 9), s);
        spec.raw_lo = 0;  // many small weights: the sum-of-weights bound with 1024 terms
        spec.raw_hi = 0.2;
        spec.delta_lo = spec.delta_hi = 0.02;
        check_composite(ctx, ref::random_packed(spec, 10), s);
      }
    }
  }
}

namespace {

// Runs samples_importance (both modes) and checks NaN-free, sorted, within [t_0, t_{nc-1}], coarse kept.
void check_importance(Context& ctx, const std::vector<float>& t, const std::vector<float>& w, std::size_t rays,
                      std::size_t nc, std::size_t nf) {
  std::vector<cl_uint> keys(rays);
  for (std::size_t r = 0; r < rays; ++r) keys[r] = static_cast<cl_uint>(r + 1);
  RayBuffers rr;
  rr.keys = DeviceBuffer<cl_uint>(ctx, keys, "stress.keys");
  DeviceBuffer<float> t_dev(ctx, t, "stress.t"), w_dev(ctx, w, "stress.w");
  for (bool deterministic : {true, false}) {
    DeviceBuffer<float> merged = poisoned_floats(ctx, rays * (nc + nf), "stress.merged");
    samples_importance(ctx, rr, rays, t_dev, w_dev, nc, nf, deterministic, RandomKey{1, 2}, merged);
    const std::vector<float> m = merged.download();
    for (std::size_t r = 0; r < rays; ++r) {
      const float lo = t[r * nc], hi = t[r * nc + nc - 1];
      // Exact bounds and order: a fine depth lies between two neighbouring bin midpoints (f in [0, 1]), which lie in
      // [t_0, t_{nc-1}]; coarse depths are copied.
      for (std::size_t o = 0; o < nc + nf; ++o) {
        INFO("ray " << r << " output " << o << " deterministic " << deterministic);
        const float v = m[r * (nc + nf) + o];
        REQUIRE(std::isfinite(v));
        REQUIRE(v >= lo);
        REQUIRE(v <= hi);
        if (o > 0) REQUIRE(v >= m[r * (nc + nf) + o - 1]);
      }
    }
    CHECK(guard_damage(m, rays * (nc + nf)) == 0);
  }
}

}  // namespace

TEST_CASE("importance sampling survives degenerate weights and bins", "[render][stress]") {
  Context& ctx = test_context();
  const std::size_t rays = 6;
  for (std::size_t nc : {std::size_t(3), std::size_t(64), std::size_t(1024)}) {
    for (std::size_t nf : {std::size_t(1), std::size_t(128)}) {
      INFO("nc " << nc << " nf " << nf);
      std::vector<float> t(rays * nc), w(rays * nc, 0.0f);
      for (std::size_t r = 0; r < rays; ++r)
        for (std::size_t j = 0; j < nc; ++j) t[r * nc + j] = 2.0f + 4.0f * float(j) / float(nc - 1);
      check_importance(ctx, t, w, rays, nc, nf);  // all-zero weights: uniform over the inner bins
      for (std::size_t r = 0; r < rays; ++r) w[r * nc + 1 + r % (nc - 2)] = 1.0f;  // one-hot
      check_importance(ctx, t, w, rays, nc, nf);
      for (float& x : w) x = x > 0 ? 1e30f : 0.0f;  // one huge peak: padding is below its rounding
      check_importance(ctx, t, w, rays, nc, nf);
      // Zero-width bins: repeated depths (groups of 4 equal values), and near = far (all equal).
      for (std::size_t r = 0; r < rays; ++r)
        for (std::size_t j = 0; j < nc; ++j) t[r * nc + j] = r == 0 ? 3.0f : 2.0f + 0.25f * float(j / 4);
      const std::vector<float> random_w = random_floats(rays * nc, 0.0f, 1.0f, 17);
      check_importance(ctx, t, random_w, rays, nc, nf);
      check_importance(ctx, t, w, rays, nc, nf);
    }
  }
}

TEST_CASE("stratified sampling and points at near = far, 1 and 1024 samples", "[render][stress]") {
  Context& ctx = test_context();
  for (std::size_t n : {std::size_t(1), std::size_t(1024)}) {
    for (float far : {2.0f, 6.0f}) {
      const std::size_t rays = 5;
      RayBuffers rr(ctx, rays, "stress.rays");
      rr.origins.fill(0.5f);
      rr.directions.fill(0.0f);  // a degenerate ray: zero direction
      rr.directions.fill(1.0f, 3);
      rr.keys.fill(3u);
      DeviceBuffer<float> t = poisoned_floats(ctx, rays * n, "stress.t");
      samples_stratified(ctx, rr, rays, n, 2.0f, far, true, RandomKey{1, 1}, t);
      SampleLayout layout(ctx, rays);
      layout_dense(ctx, rays, n, layout);
      DeviceBuffer<float> points = poisoned_floats(ctx, 3 * rays * n, "stress.points");
      DeviceBuffer<float> dirs = poisoned_floats(ctx, 3 * rays * n, "stress.dirs");
      DeviceBuffer<float> delta = poisoned_floats(ctx, rays * n, "stress.delta");
      samples_points(ctx, rr, layout, rays, t, points, dirs, delta);
      const std::vector<float> th = t.download(), p = points.download(), v = dirs.download(), dl = delta.download();
      INFO("n " << n << " far " << far);
      // Exact: depths are clamped to [near, far] by comparison; far = near gives equal depths, so deltas
      // (t[s + 1] - t[s]) |d| = 0; |d| = 0 gives sqrt(+0) = +0 and deltas 0.
      for (std::size_t s = 0; s < rays * n; ++s) {
        REQUIRE(th[s] >= 2.0f);
        REQUIRE(th[s] <= far);
        REQUIRE(std::isfinite(dl[s]));
        REQUIRE(dl[s] >= 0.0f);
        if (far == 2.0f && (s % n) + 1 < n) REQUIRE(dl[s] == 0.0f);
        if (s < n) REQUIRE(dl[s] == 0.0f);  // ray 0 has |d| = 0
        for (int a = 0; a < 3; ++a) {
          REQUIRE(std::isfinite(p[3 * s + a]));
          REQUIRE(std::isfinite(v[3 * s + a]));
        }
      }
      CHECK(guard_damage(th, rays * n) == 0);
      CHECK(guard_damage(dl, rays * n) == 0);
    }
  }
}
