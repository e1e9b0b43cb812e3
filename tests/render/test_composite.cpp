// composite_forward against the double-precision reference, and hand-checked closed forms.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/render/composite.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

struct ForwardRun {
  std::vector<float> rgb, depth, acc, weights;
};

ForwardRun run_forward(Context& ctx, const ref::PackedRays& p, const ref::CompositeSettings& s) {
  DevicePacked d = upload_packed(ctx, p);
  CompositeOutputs out;
  out.rgb = poisoned_floats(ctx, 3 * p.rays(), "test.out_rgb");
  out.depth = poisoned_floats(ctx, p.rays(), "test.out_depth");
  out.acc = poisoned_floats(ctx, p.rays(), "test.out_acc");
  out.weights = poisoned_floats(ctx, p.samples, "test.out_weights");
  composite_forward(ctx, d.layout, d.rays, p.rays(), d.raw_sigma, d.rgb, d.delta, d.t, composite_params(s), out);
  ForwardRun run{out.rgb.download(), out.depth.download(), out.acc.download(), out.weights.download()};
  CHECK(guard_damage(run.rgb, 3 * p.rays()) == 0);
  CHECK(guard_damage(run.depth, p.rays()) == 0);
  CHECK(guard_damage(run.acc, p.rays()) == 0);
  CHECK(guard_damage(run.weights, p.samples) == 0);
  return run;
}

// Kernel vs double reference, n <= 100 samples a ray: the sequential fp32 sums (optical depth, acc, depth, colour)
// carry <= n u = 6e-6 relative (u = 2^-24, linear worst case), exp/expm1 3 ulp, softplus (exp, log1p) 5 ulp, the fp32
// Box-Muller noise (log, sqrt 3 ulp, cospi 4 ulp) ~1e-6 of |noise|; FMA contraction only drops roundings. Hence 1e-5
// relative, plus 1e-6 absolute (~8 ulp of 1; x scale: 10 for depth, t <= 12) for values near 0.
bool close(double got, double want, double scale = 1.0) {
  return std::fabs(got - want) <= 1e-5 * std::fabs(want) + 1e-6 * scale;
}

}  // namespace

TEST_CASE("composite_forward matches the reference on random packed rays", "[render][composite]") {
  Context& ctx = test_context();
  struct Case {
    std::size_t rays, max_count;
    DensityActivation activation;
    double noise, termination;
  };
  constexpr DensityActivation R = DensityActivation::Relu, S = DensityActivation::Softplus, E = DensityActivation::Exp;
  const Case cases[] = {{1, 1, R, 0, 0},      {1, 100, R, 0, 0},    {63, 40, R, 0, 0},     {257, 64, S, 0, 0},
                        {300, 64, R, 1.0, 0}, {129, 64, S, 1.0, 0}, {200, 96, R, 0, 1e-3}, {65, 32, S, 0.5, 1e-2},
                        {257, 64, E, 0, 0},   {129, 64, E, 1.0, 0}, {65, 32, E, 0.5, 1e-2}};
  std::uint32_t seed = 1;
  for (const Case& c : cases) {
    INFO("rays " << c.rays << " max_count " << c.max_count << " activation " << int(c.activation) << " noise "
                 << c.noise << " termination " << c.termination);
    ref::RandomPackedSpec spec;
    spec.rays = c.rays;
    spec.max_count = c.max_count;
    spec.min_count = c.rays == 1 ? c.max_count : 0;
    spec.raw_lo = c.activation == R ? -2 : -6;
    spec.last_delta = (seed % 2) ? 1e10 : 0;
    const ref::PackedRays p = ref::random_packed(spec, seed++);
    ref::CompositeSettings s;
    s.activation = c.activation;
    s.noise_std = c.noise;
    s.seed = 31;
    s.step = 4;
    s.background[0] = 0.25;
    s.background[1] = 1.0;
    s.background[2] = 0.5;
    s.termination = c.termination;
    const ForwardRun got = run_forward(ctx, p, s);
    const ref::CompositeResult want = ref::composite(p, s);
    std::vector<char> owned(p.samples, 0);
    for (std::size_t r = 0; r < p.rays(); ++r) {
      INFO("ray " << r << " count " << p.count[r]);
      for (int k = 0; k < 3; ++k) REQUIRE(close(got.rgb[3 * r + k], want.rgb[3 * r + k]));
      REQUIRE(close(got.depth[r], want.depth[r], 10.0));
      REQUIRE(close(got.acc[r], want.acc[r]));
      for (std::size_t i = 0; i < p.count[r]; ++i) {
        const std::size_t s_index = p.offset[r] + i;
        owned[s_index] = 1;
        INFO("sample " << i);
        REQUIRE(close(got.weights[s_index], want.weights[s_index]));
      }
    }
    for (std::size_t k = 0; k < p.samples; ++k) {
      if (!owned[k]) REQUIRE(got.weights[k] == kPoison);  // gap samples are never written: exact
    }
  }
}

TEST_CASE("compositing closed forms: opaque sample, empty space, uniform medium", "[render][composite]") {
  Context& ctx = test_context();
  ref::CompositeSettings s;
  s.background[0] = 0.25;
  s.background[1] = 0.5;
  s.background[2] = 1.0;

  SECTION("one opaque sample gives its colour, depth and acc = 1") {
    ref::PackedRays p;
    p.offset = {0, 1};
    p.count = {1, 4};
    p.keys = {0, 1};
    p.samples = 5;
    p.raw_sigma = {1000, 0, -3, 1e4, 50};  // ray 1: empty, empty, opaque, behind
    p.delta = {1e10, 0.1, 0.1, 0.1, 1e10};
    p.t = {3.5, 2, 2.1, 2.2, 2.3};
    p.rgb = {0.125, 0.75, 0.375, 0.9, 0.9, 0.9, 0.8, 0.8, 0.8, 0.3, 0.6, 0.7, 0.1, 0.1, 0.1};
    const ForwardRun got = run_forward(ctx, p, s);
    // alpha = -expm1(-tau), tau >= 1000, is 1 only if correctly rounded: expm1's 3 ulp put w within 3 u of 1
    // (u = 2^-24) and exp(-1000) may be 3 denormal ulps. Colour and acc then move by <= 4 u = 2.4e-7, depth
    // (3.5 w) by <= 7.5e-7, so 1e-6.
    const double m = 1e-6;
    CHECK(got.rgb[0] == Approx(0.125).margin(m));
    CHECK(got.rgb[1] == Approx(0.75).margin(m));
    CHECK(got.rgb[2] == Approx(0.375).margin(m));
    CHECK(got.depth[0] == Approx(3.5).margin(m));
    CHECK(got.acc[0] == Approx(1.0).margin(m));
    CHECK(got.rgb[3] == Approx(0.3f).margin(m));
    CHECK(got.rgb[4] == Approx(0.6f).margin(m));
    CHECK(got.rgb[5] == Approx(0.7f).margin(m));
    CHECK(got.depth[1] == Approx(2.2f).margin(m));
    CHECK(got.acc[1] == Approx(1.0).margin(m));
    // weights[1] is exact: sigma = 0 gives tau = 0 and w = exp(-0) * -expm1(-0) = 1 * 0, C99 Annex F edge cases
    // that OpenCL 1.2 (s7.5) requires of every device.
    CHECK(got.weights[1] == 0.0f);
    CHECK(got.weights[3] == Approx(1.0).margin(m));
    CHECK(got.weights[4] == Approx(0.0).margin(m));
  }
  SECTION("empty space gives the background, zero depth and acc") {
    for (DensityActivation activation :
         {DensityActivation::Relu, DensityActivation::Softplus, DensityActivation::Exp}) {
      const bool smooth = activation != DensityActivation::Relu;
      ref::RandomPackedSpec spec;
      spec.rays = 20;
      spec.raw_lo = smooth ? -200 : -5;
      spec.raw_hi = smooth ? -150 : 0;  // softplus(-150) = exp(-150) = e^-150 underflows to 0 in fp32
      s.activation = activation;
      const ref::PackedRays p = ref::random_packed(spec, 77);
      const ForwardRun got = run_forward(ctx, p, s);
      // ReLU: tau = 0, so every w is exactly 0 (exp(-0) = 1, expm1(-0) = -0: Annex F edge cases, OpenCL 1.2 s7.5).
      // Softplus and exp: exp(-150) is 0 only if correctly rounded; its 3-ulp allowance admits denormals (w <= ~1e-44),
      // so depth and acc get a 1e-30 margin. rgb stays exact either way: 1 - acc = 1 and bg + ~1e-44 rounds to bg.
      for (std::size_t r = 0; r < p.rays(); ++r) {
        for (int c = 0; c < 3; ++c) REQUIRE(got.rgb[3 * r + c] == static_cast<float>(s.background[c]));
        REQUIRE(got.depth[r] == Approx(0.0).margin(1e-30));
        REQUIRE(got.acc[r] == Approx(0.0).margin(1e-30));
      }
    }
  }
  SECTION("a uniform medium of density sigma over length L has acc = 1 - exp(-sigma L)") {
    for (std::size_t n : {1, 7, 64, 192}) {
      for (double sigma : {0.01, 0.5, 3.0}) {
        const double length = 4.0;
        ref::PackedRays p;
        p.offset = {0};
        p.count = {static_cast<cl_uint>(n)};
        p.keys = {0};
        p.samples = n;
        p.raw_sigma.assign(n, sigma);
        p.delta.assign(n, static_cast<float>(length / n));
        p.t.resize(n);
        for (std::size_t i = 0; i < n; ++i) p.t[i] = 2.0f + static_cast<float>(length * i / n);
        p.rgb.assign(3 * n, 0.5);
        const ForwardRun got = run_forward(ctx, p, s);
        // sigma and delta are rounded to float; the closed form uses the rounded values.
        const double tau = double(float(sigma)) * double(float(length / n)) * n;
        INFO("n " << n << " sigma " << sigma);
        // fp32 sum of n <= 192 weights: exp and expm1 3 ulp (<= 3.1e-7 each if biased alike), the optical depth's
        // running sum (identical taus round alike: ~2e-7 at sigma 0.5, n 192) and acc's adds (~2.4e-7 rms): ~1.3e-6.
        CHECK(std::fabs(got.acc[0] - (1.0 - std::exp(-tau))) <= 2e-6);
        CHECK(std::fabs(got.rgb[0] - (0.5 * (1 - std::exp(-tau)) + 0.25 * std::exp(-tau))) <= 2e-6);
      }
    }
  }
  SECTION("early termination drops the samples behind T < eps") {
    ref::PackedRays p;
    p.offset = {0};
    p.count = {4};
    p.keys = {0};
    p.samples = 4;
    p.raw_sigma = {30, 30, 30, 30};
    p.delta = {0.1, 0.1, 0.1, 0.1};  // T = 1, e^-3, e^-6, e^-9
    p.t = {2, 2.1, 2.2, 2.3};
    p.rgb.assign(12, 0.5);
    s.termination = 3e-3;  // keeps T = 1 and e^-3 = 0.0498, drops e^-6 = 0.00248 and e^-9
    const ForwardRun got = run_forward(ctx, p, s);
    // tau = 30 * 0.1f rounds to 3 exactly; w_1 = exp(-3) * -expm1(-3): 3 + 3 + 0.5 ulp <= 7.7e-7 relative.
    CHECK(got.weights[1] == Approx(std::exp(-3.0) * (1 - std::exp(-3.0))).epsilon(1e-5));
    // Dropped samples get a literal 0 (exact); T = e^-6 = 2.5e-3 is 17% below 3e-3, so no ulp flips the decision.
    CHECK(got.weights[2] == 0.0f);
    CHECK(got.weights[3] == 0.0f);
    // acc = w_0 + w_1: 3 ulp of w_0 (1.8e-7), w_1's 7.7e-7 relative (3.6e-8) and the add (3e-8): <= 2.5e-7.
    CHECK(got.acc[0] == Approx(1 - std::exp(-6.0)).epsilon(1e-6));
  }
}

TEST_CASE("composite rejects bad parameters and flags layouts outside the buffers", "[render][composite]") {
  Context& ctx = test_context();
  ref::PackedRays p;
  p.offset = {0, 3};
  p.count = {3, 5};  // ray 1 runs past the 4 samples
  p.keys = {0, 1};
  p.samples = 4;
  p.raw_sigma = {1, 1, 1, 1};
  p.delta = {0.1, 0.1, 0.1, 0.1};
  p.t = {2, 2.1, 2.2, 2.3};
  p.rgb.assign(12, 0.5);
  const ForwardRun got = run_forward(ctx, p, ref::CompositeSettings{});
  CHECK(std::isfinite(got.rgb[0]));
  CHECK(std::isnan(got.rgb[3]));
  CHECK(std::isnan(got.acc[1]));
  CHECK(got.weights[3] == kPoison);  // ray 1's invalid layout writes no weights: exact
  DevicePacked d = upload_packed(ctx, p);
  CompositeOutputs out(ctx, 1, 4, "test.small");
  CHECK_THROWS_WITH(
      composite_forward(ctx, d.layout, d.rays, 2, d.raw_sigma, d.rgb, d.delta, d.t, CompositeParams{}, out),
      Catch::Contains("test.small.rgb"));
  CompositeParams bad;
  bad.noise_std = -1;
  CompositeOutputs ok(ctx, 2, 4);
  CHECK_THROWS_WITH(composite_forward(ctx, d.layout, d.rays, 2, d.raw_sigma, d.rgb, d.delta, d.t, bad, ok),
                    Catch::Contains("noise_std"));
}
