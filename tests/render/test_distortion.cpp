// distortion_loss against a double reference written from mip-NeRF 360's pairwise formula (an O(n^2)
// double sum, not the kernel's prefix sums: ref::distortion_loss), its weight gradient against central differences of
// that reference, and the whole chain raw density -> weights -> loss through composite_backward.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>

#include "nerfcl/render/composite.h"
#include "nerfcl/render/distortion.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// ref::distortion_loss of ray r of p with weights w [S] and the ray's direction dir.
double reference_loss(const ref::PackedRays& p, std::size_t r, const std::vector<double>& w, const double dir[3],
                      DistortionSpace space, double near, double far) {
  const double norm = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
  const std::size_t first = p.offset[r];
  return ref::distortion_loss(p.t.data() + first, p.delta.data() + first, w.data() + first, p.count[r], norm,
                              space == DistortionSpace::Inverse, near, far);
}

// The march's intervals: disjoint and in depth order (sample i ends at or before sample i + 1 starts), so
// the midpoints are sorted. Each delta becomes a fraction in [0.3, 1] of the gap to the next depth (0.05 for
// the last sample), in world length |d| (t_{i+1} - t_i) f.
void march_like_deltas(ref::PackedRays& p, const std::vector<float>& directions, std::uint32_t seed) {
  const std::vector<float> f = random_floats(p.samples, 0.3f, 1.0f, seed);
  for (std::size_t r = 0; r < p.rays(); ++r) {
    const double norm = std::sqrt(double(directions[3 * r]) * directions[3 * r] +
                                  double(directions[3 * r + 1]) * directions[3 * r + 1] +
                                  double(directions[3 * r + 2]) * directions[3 * r + 2]);
    for (std::size_t i = 0; i < p.count[r]; ++i) {
      const std::size_t k = p.offset[r] + i;
      const double gap = i + 1 < p.count[r] ? p.t[k + 1] - p.t[k] : 0.05;
      p.delta[k] = static_cast<float>(norm * gap * f[k]);  // float-exact, as uploaded
    }
  }
}

struct DistortionRun {
  std::vector<float> loss, grad;
};

DistortionRun run_distortion(Context& ctx, const ref::PackedRays& p, const std::vector<double>& weights,
                             const std::vector<float>& directions, const DistortionParams& params) {
  DevicePacked d = upload_packed(ctx, p);
  d.rays.directions = DeviceBuffer<float>(ctx, directions, "test.directions");
  DeviceBuffer<float> w(ctx, to_floats(weights), "test.weights");
  DeviceBuffer<float> loss = poisoned_floats(ctx, p.rays(), "test.distortion_loss");
  DeviceBuffer<float> grad = poisoned_floats(ctx, p.samples, "test.grad_weights");
  distortion_loss(ctx, d.layout, d.rays, p.rays(), d.t, d.delta, w, params, grad, &loss);
  DistortionRun run{loss.download(), grad.download()};
  CHECK(guard_damage(run.loss, p.rays()) == 0);
  CHECK(guard_damage(run.grad, p.samples) == 0);
  // Training asks for the gradient alone: the same gradient bit for bit, and the poisoned stand-in untouched.
  DeviceBuffer<float> alone = poisoned_floats(ctx, p.samples, "test.grad_weights_alone");
  distortion_loss(ctx, d.layout, d.rays, p.rays(), d.t, d.delta, w, params, alone);
  const std::vector<float> alone_host = alone.download();
  CHECK(same_bits(alone_host.data(), run.grad.data(), alone_host.size()));
  return run;
}

// Random weights of a ray that sum to at most 1 (a ray's weights are T_i alpha_i), zero on gap samples.
std::vector<double> random_weights(const ref::PackedRays& p, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  std::vector<double> w(p.samples, 0.0);
  for (std::size_t r = 0; r < p.rays(); ++r) {
    double left = 1;
    for (std::size_t i = 0; i < p.count[r]; ++i) {
      const double take = left * static_cast<double>(unit(gen)) * 0.5f;
      w[p.offset[r] + i] = static_cast<float>(take);  // float-exact, as uploaded
      left -= w[p.offset[r] + i];
    }
  }
  return w;
}

struct SpaceCase {
  DistortionSpace space;
  double near, far;
};
const SpaceCase kSpaces[] = {{DistortionSpace::Linear, 2.0, 4.5}, {DistortionSpace::Inverse, 0.3, 6.0e4}};

}  // namespace

TEST_CASE("distortion_loss matches the pairwise double sum and its weight gradient", "[render][distortion]") {
  Context& ctx = test_context();
  std::uint32_t seed = 700;
  for (const SpaceCase& c : kSpaces) {
    for (double scale : {1.0, 0.01 / 37}) {
      INFO("space " << int(c.space) << " scale " << scale);
      ref::RandomPackedSpec spec;
      spec.rays = 37;
      spec.max_count = 24;
      ref::PackedRays p = ref::random_packed(spec, seed);  // depths from 2 in steps <= 0.1, some rays empty
      const std::vector<double> w = random_weights(p, seed + 1);
      // Unnormalised directions (|d| in [0.5, 2]): the interval's end is t + delta / |d|.
      const std::vector<float> dirs = random_floats(3 * p.rays(), 0.3f, 1.15f, seed + 2);
      march_like_deltas(p, dirs, seed + 3);
      DistortionParams params{c.space, float(c.near), float(c.far), float(scale)};
      const DistortionRun got = run_distortion(ctx, p, w, dirs, params);
      std::size_t checked = 0;
      for (std::size_t r = 0; r < p.rays(); ++r) {
        const double dir[3] = {dirs[3 * r], dirs[3 * r + 1], dirs[3 * r + 2]};
        const double want = scale * reference_loss(p, r, w, dir, c.space, c.near, c.far);
        // fp32: s to a few ulp (inverse space: 1/near - 1/t relative to 1/near, ~3e-7 absolute in s), sums of
        // <= 24 terms each bounded by w_i w_j (|s| <= 1): the loss within 24 * 2^-24 * (sum w)^2 * 3 ~ 5e-6 of
        // scale (sum w <= 1); 2e-5 * scale + 1e-6 relative leaves room (measured worst 8e-8 of scale).
        REQUIRE(std::fabs(got.loss[r] - want) <= 2e-5 * scale + 1e-6 * std::fabs(want));
        for (std::size_t i = 0; i < p.count[r]; ++i) {
          const std::size_t k = p.offset[r] + i;
          std::vector<double> up = w, down = w;
          const double h = 1e-6;  // L is piecewise quadratic in w: the central difference is exact but for rounding
          up[k] += h;
          down[k] -= h;
          const double fd = scale *
                            (reference_loss(p, r, up, dir, c.space, c.near, c.far) -
                             reference_loss(p, r, down, dir, c.space, c.near, c.far)) /
                            (2 * h);
          INFO("ray " << r << " sample " << i << " w " << w[k]);
          // |dL/dw_i| <= 2 sum_j w_j + 2/3 w_i <= 3: the same 24-term fp32 bound, 3 * 24 * 2^-24 ~ 4e-6 of scale;
          // 2e-5 of scale again (measured worst 5e-7), and 1e-9 for the double difference (1e-16 / h).
          REQUIRE(std::fabs(got.grad[k] - fd) <= 2e-5 * scale + 1e-9);
          ++checked;
        }
      }
      CHECK(checked > 200u);  // ~12 samples x 37 rays
      // Gap samples between rays belong to no ray: the kernel leaves them poisoned.
      std::vector<bool> owned(p.samples, false);
      for (std::size_t r = 0; r < p.rays(); ++r)
        for (std::size_t i = 0; i < p.count[r]; ++i) owned[p.offset[r] + i] = true;
      std::size_t gaps = 0;
      for (std::size_t k = 0; k < p.samples; ++k)
        if (!owned[k]) {
          CHECK(got.grad[k] == kPoison);
          ++gaps;
        }
      CHECK(gaps > 0);
      ++seed;
    }
  }
}

TEST_CASE("distortion gradients reach the densities through composite_backward", "[render][distortion][grad]") {
  Context& ctx = test_context();
  std::uint32_t seed = 800;
  for (const SpaceCase& c : kSpaces) {
    for (DensityActivation activation : {DensityActivation::Exp, DensityActivation::Softplus}) {
      INFO("space " << int(c.space) << " activation " << int(activation));
      ref::RandomPackedSpec spec;
      spec.rays = 23;
      spec.max_count = 24;
      spec.raw_lo = -6;
      spec.raw_hi = 3;
      ref::PackedRays p = ref::random_packed(spec, seed);
      ref::CompositeSettings s;
      s.activation = activation;
      const std::vector<float> dirs = random_floats(3 * p.rays(), 0.3f, 1.15f, seed + 1);
      march_like_deltas(p, dirs, seed + 2);
      const float scale = 0.5f;
      DistortionParams params{c.space, float(c.near), float(c.far), scale};

      // Device: forward weights, the loss's dL/dw, then composite_backward with no colour upstream.
      DevicePacked d = upload_packed(ctx, p);
      d.rays.directions = DeviceBuffer<float>(ctx, dirs, "test.directions");
      CompositeOutputs out(ctx, p.rays(), p.samples, "test.composite");
      const CompositeParams cp = composite_params(s);
      composite_forward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, cp, out);
      DeviceBuffer<float> grad_w = poisoned_floats(ctx, p.samples, "test.grad_weights");
      distortion_loss(ctx, d.layout, d.rays, p.rays(), d.t, d.delta, out.weights, params, grad_w);  // as training
      DeviceBuffer<float> g_colour(ctx, std::vector<float>(3 * p.rays(), 0.0f), "test.grad_rgb");
      DeviceBuffer<float> grad_raw = poisoned_floats(ctx, p.samples, "test.grad_raw_sigma");
      DeviceBuffer<float> grad_rgb = poisoned_floats(ctx, 3 * p.samples, "test.grad_sample_rgb");
      composite_backward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, cp, g_colour, nullptr,
                         nullptr, grad_raw, grad_rgb, &grad_w);
      const std::vector<float> got = grad_raw.download();
      CHECK(guard_damage(got, p.samples) == 0);

      // Reference: L(w(raw)) in double; central differences in raw.
      auto ray_loss = [&](const ref::PackedRays& q, std::size_t r) {
        const std::vector<double> w = ref::composite(q, s).weights;
        const double dir[3] = {dirs[3 * r], dirs[3 * r + 1], dirs[3 * r + 2]};
        return scale * reference_loss(q, r, w, dir, c.space, c.near, c.far);
      };
      const std::vector<double> w = ref::composite(p, s).weights;
      std::size_t checked = 0;
      for (std::size_t r = 0; r < p.rays(); ++r) {
        for (std::size_t i = 0; i < p.count[r]; ++i) {
          const std::size_t k = p.offset[r] + i;
          ref::PackedRays up = p, down = p;
          const double h = 1e-5;
          up.raw_sigma[k] += h;
          down.raw_sigma[k] -= h;
          const double fd = (ray_loss(up, r) - ray_loss(down, r)) / (2 * h);
          // Magnitude of the chain: |dtau_i/draw_i| (T_{i+1} |g_i| + sum_{j>i} w_j |g_j|) with |g| <= 3 scale,
          // i.e. <= 3 scale |dtau/draw| (T_{i+1} + sum_{j>i} w_j) <= 6 scale |dtau/draw|; the fp32 weights
          // (1e-5 relative, test_composite.cpp) move g by 2e-5 scale and the suffix sums add n u: 3e-5 of that
          // magnitude (measured worst 5e-8 of it), 1e-6 |fd| + 1e-9 for the double central difference (h^2 terms,
          // 1e-16 / h).
          const double x = p.raw_sigma[k];
          const double dsigma = activation == DensityActivation::Exp ? std::exp(x) : 1 / (1 + std::exp(-x));
          const double magnitude = 6 * scale * p.delta[k] * dsigma;
          INFO("ray " << r << " sample " << i << " raw " << x << " w " << w[k]);
          REQUIRE(std::fabs(got[k] - fd) <= 3e-5 * magnitude + 1e-6 * std::fabs(fd) + 1e-9);
          ++checked;
        }
      }
      CHECK(checked > 150u);
      ++seed;
    }
  }
}

TEST_CASE("distortion_loss stays finite on extreme depths and flags broken rays", "[render][distortion][stress]") {
  Context& ctx = test_context();
  // Ray 0: depths at and below zero, near and beyond far, a huge delta; ray 1: a NaN weight; ray 2: a layout
  // past the buffer; ray 3: empty.
  ref::PackedRays p;
  p.offset = {0, 5, 100, 7};
  p.count = {5, 2, 3, 0};
  p.keys = {1, 2, 3, 4};
  p.samples = 7;
  p.t = {-1.0, 0.0, 0.3, 5e4, 1e30, 2.0, 2.5};
  p.delta = {0.5, 0.5, 1e30, 1e10, 1e30, 0.1, 0.1};
  p.raw_sigma.assign(7, 0.0);
  p.rgb.assign(21, 0.5);
  std::vector<double> w = {0.1, 0.2, 0.3, 0.2, 0.1, 0.5, 0.5};
  std::vector<float> dirs(12, 0.57735f);
  for (const SpaceCase& c : kSpaces) {
    INFO("space " << int(c.space));
    std::vector<double> wn = w;
    wn[6] = std::numeric_limits<double>::quiet_NaN();
    DistortionRun got = run_distortion(ctx, p, wn, dirs, DistortionParams{c.space, float(c.near), float(c.far), 1.0f});
    const double dir[3] = {0.57735f, 0.57735f, 0.57735f};
    CHECK(std::isfinite(got.loss[0]));
    CHECK(std::fabs(got.loss[0] - reference_loss(p, 0, w, dir, c.space, c.near, c.far)) <= 2e-5);
    for (int k = 0; k < 5; ++k) CHECK(std::isfinite(got.grad[k]));
    CHECK(std::isnan(got.loss[1]));
    CHECK(std::isnan(got.grad[5]));
    CHECK(std::isnan(got.loss[2]));  // refused layout
    CHECK(got.loss[3] == 0.0f);      // no samples, no loss
  }
}

TEST_CASE("distortion_loss refuses bounds it cannot normalise over", "[render][distortion]") {
  Context& ctx = test_context();
  ref::RandomPackedSpec spec;
  spec.rays = 2;
  ref::PackedRays p = ref::random_packed(spec, 5);
  DevicePacked d = upload_packed(ctx, p);
  d.rays.directions = DeviceBuffer<float>(ctx, std::vector<float>(6, 1.0f), "test.directions");
  DeviceBuffer<float> w(ctx, std::vector<float>(p.samples + 1, 0.1f), "test.weights");
  DeviceBuffer<float> loss(ctx, 2, "test.loss"), grad(ctx, p.samples + 1, "test.grad");
  auto run = [&](DistortionParams params) {
    distortion_loss(ctx, d.layout, d.rays, 2, d.t, d.delta, w, params, grad, &loss);
  };
  CHECK_THROWS_WITH(run({DistortionSpace::Linear, 4.0f, 2.0f, 1.0f}), Catch::Contains("near < far"));
  CHECK_THROWS_WITH(run({DistortionSpace::Inverse, 0.0f, 2.0f, 1.0f}), Catch::Contains("near > 0"));
  CHECK_THROWS_WITH(run({DistortionSpace::Linear, 0.0f, INFINITY, 1.0f}), Catch::Contains("finite"));
  CHECK_THROWS_WITH(run({DistortionSpace::Linear, 0.0f, 1.0f, NAN}), Catch::Contains("scale"));
}
