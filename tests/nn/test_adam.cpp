// Adam against a double-precision reference over 100 steps (with the learning-rate schedule and
// weight decay), parameter groups, bit-exact state save/restore, and the schedule itself.
#include <catch2/catch.hpp>
#include <cmath>
#include <optional>

#include "nerfcl/nn/adam.h"
#include "support/test_context.h"

using namespace nerfcl;

namespace {

// Kingma & Ba, Algorithm 1, in double.
struct RefAdam {
  double beta1, beta2;
  std::vector<double> m, v;
  std::uint64_t t = 0;
  RefAdam(std::size_t n, double b1, double b2) : beta1(b1), beta2(b2), m(n, 0.0), v(n, 0.0) {}
  void begin_step() { ++t; }
  void update(std::vector<double>& p, const std::vector<float>& g, std::size_t begin, std::size_t end, double lr,
              double eps, double wd) {
    for (std::size_t i = begin; i < end; ++i) {
      const double gi = g[i] + wd * p[i];
      m[i] = beta1 * m[i] + (1 - beta1) * gi;
      v[i] = beta2 * v[i] + (1 - beta2) * gi * gi;
      const double mhat = m[i] / (1 - std::pow(beta1, double(t)));
      const double vhat = v[i] / (1 - std::pow(beta2, double(t)));
      p[i] -= lr * mhat / (std::sqrt(vhat) + eps);
    }
  }
};

std::vector<float> step_gradients(std::size_t n, std::uint64_t step) {
  std::vector<float> g = testing::random_floats(n, -1.0f, 1.0f, 4000 + std::uint32_t(step));
  // Some gradients are tiny, zero, or have a persistent sign (a non-trivial v / eps regime).
  for (std::size_t i = 0; i < n; i += 7) g[i] *= 1e-6f;
  for (std::size_t i = 3; i < n; i += 11) g[i] = 0.0f;
  for (std::size_t i = 5; i < n; i += 13) g[i] = 0.25f + 0.1f * g[i];
  return g;
}

}  // namespace

TEST_CASE("Adam follows the double reference for 100 steps", "[nn][adam]") {
  Context& ctx = testing::test_context();
  for (float wd : {0.0f, 0.01f}) {
    INFO("weight decay " << wd);
    const std::size_t n = 1031;
    AdamConfig config;
    config.weight_decay = wd;
    LearningRateSchedule schedule;
    schedule.initial = 1e-2f;
    schedule.decay_rate = 0.1f;
    schedule.decay_steps = 50;  // fast decay, so the per-step rate matters
    const std::vector<float> p0 = testing::random_floats(n, -1.0f, 1.0f, 3999);
    DeviceBuffer<float> params(ctx, p0, "adam.params"), grads(ctx, n, "adam.grads");
    Adam adam(ctx, n, config);
    RefAdam ref(n, config.beta1, config.beta2);
    std::vector<double> p(p0.begin(), p0.end());
    double lr_sum = 0.0;
    for (std::uint64_t step = 0; step < 100; ++step) {
      const std::vector<float> g = step_gradients(n, step);
      grads.upload(g);
      const float lr = schedule.at(step);
      adam.step(params, grads, lr);
      ref.begin_step();
      ref.update(p, g, 0, n, lr, config.epsilon, wd);
      lr_sum += lr;
      if (step % 10 == 9) {
        const std::vector<float> got = params.download();
        // Per step the update u (|u| ≲ lr: |m̂|/√v̂ ≈ 1 at most here) is off by ≤ ~21·2^-24 = 1.25e-6 relative: sqrt
        // 3 ulp, division 2.5 ulp (OpenCL 1.2), a dozen correctly rounded ops (FMA contraction only removes some).
        // These do not all share a sign, so 100 steps stay well inside 1e-6·Σlr (a random walk gives ~1e-7·Σlr);
        // storing p in float rounds by ≤ 2^-24·|p| per step: 100·2^-24 = 6e-6 (1e-9 absolute for p near 0). A
        // missing bias correction or a wrong moment is off by ~lr = 1e-2.
        std::size_t bad = 0;
        for (std::size_t i = 0; i < n; ++i)
          if (!(std::fabs(got[i] - p[i]) <= 1e-6 * lr_sum + 6e-6 * std::fabs(p[i]) + 1e-9)) ++bad;
        INFO("after step " << step + 1);
        REQUIRE(bad == 0);
      }
    }
    CHECK(adam.steps() == 100);
    // The parameters did move: element 5's gradient keeps its sign, so it moves by ≈ Σlr = 0.22 (> 0.1).
    CHECK(std::fabs(params.download()[5] - p0[5]) > 0.1);
  }
}

TEST_CASE("Adam parameter groups use their own settings and leave the rest untouched", "[nn][adam]") {
  Context& ctx = testing::test_context();
  const std::size_t n = 900;
  const std::vector<float> p0 = testing::random_floats(n, -1.0f, 1.0f, 5000);
  DeviceBuffer<float> params(ctx, p0, "adamg.params"), grads(ctx, n, "adamg.grads");
  Adam adam(ctx, n);
  adam.set_groups({{400, 300, 0.5f, 1e-3f, 0.1f}, {0, 300, 1.0f, 1e-7f, 0.0f}});
  RefAdam ref(n, 0.9, 0.999);
  std::vector<double> p(p0.begin(), p0.end());
  for (std::uint64_t step = 0; step < 10; ++step) {
    const std::vector<float> g = step_gradients(n, step);
    grads.upload(g);
    adam.step(params, grads, 1e-2f);
    ref.begin_step();
    ref.update(p, g, 0, 300, 1e-2, 1e-7, 0.0);
    ref.update(p, g, 400, 700, 0.5e-2, 1e-3, 0.1);
  }
  const std::vector<float> got = params.download();
  for (std::size_t i = 0; i < n; ++i) {
    INFO("parameter " << i);
    // Outside the groups no kernel writes: bit-exact. Inside, 10 steps of lr ≤ 1e-2: updates ≤ 10·1.25e-6·1e-2
    // and float storage of |p| < 2 ≤ 10·2^-24 = 6e-7, together < 1e-6.
    if ((i >= 300 && i < 400) || i >= 700)
      REQUIRE(got[i] == p0[i]);
    else
      REQUIRE(std::fabs(got[i] - p[i]) <= 1e-6);
  }
  CHECK_THROWS_WITH(adam.set_groups({{0, 301}, {300, 10}}), Catch::Contains("overlap"));
  CHECK_THROWS_WITH(adam.set_groups({{800, 101}}), Catch::Contains("exceeds"));
}

TEST_CASE("Adam state round-trips bit-exactly through download and upload", "[nn][adam]") {
  Context& ctx = testing::test_context();
  const std::size_t n = 513;
  const std::vector<float> p0 = testing::random_floats(n, -1.0f, 1.0f, 6000);
  DeviceBuffer<float> pa(ctx, p0, "adams.a"), pb(ctx, n, "adams.b"), grads(ctx, n, "adams.grads");
  Adam a(ctx, n), b(ctx, n);
  for (std::uint64_t step = 0; step < 30; ++step) {
    grads.upload(step_gradients(n, step));
    a.step(pa, grads, 1e-3f);
  }
  // Restore into a fresh optimiser and parameter buffer, then continue both identically.
  b.upload_state(a.download_state(), a.steps());
  pb.upload(pa.download());
  CHECK(b.steps() == 30);
  for (std::uint64_t step = 30; step < 50; ++step) {
    grads.upload(step_gradients(n, step));
    a.step(pa, grads, 1e-3f);
    b.step(pb, grads, 1e-3f);
  }
  // Bit-exact on every device: the state is copied bit for bit, then both run the same kernel on the same bits
  // with the same host-computed step sizes (the same IEEE operations in the same order).
  CHECK(pa.download() == pb.download());
  CHECK(a.download_state() == b.download_state());
  CHECK_THROWS_WITH(b.upload_state(std::vector<float>(n), 1), Catch::Contains("expected 1026"));
  b.reset();
  CHECK(b.steps() == 0);
  CHECK(b.download_state() == std::vector<float>(2 * n, 0.0f));
}

TEST_CASE("learning-rate schedule is NeRF's exponential decay", "[nn][adam]") {
  // Host double arithmetic. at(0) is exact (pow(x, 0) = 1); the others carry ≤ 4 float/double roundings
  // (5e-4f, 0.1f, the result: ≤ 2.4e-7 relative), inside epsilon(1e-6). The JSON round trip is exact.
  const LearningRateSchedule s;
  CHECK(s.at(0) == 5e-4f);
  CHECK(s.at(250000) == Approx(5e-5).epsilon(1e-6));
  CHECK(s.at(125000) == Approx(5e-4 * std::sqrt(0.1)).epsilon(1e-6));
  CHECK(s.at(500000) == Approx(5e-6).epsilon(1e-6));
  CHECK(LearningRateSchedule::from_json(s.to_json()).at(1234) == s.at(1234));
  CHECK_THROWS_WITH(LearningRateSchedule::from_json({{"decay_steps", 0}}), Catch::Contains("decay_steps"));
  const AdamConfig c = AdamConfig::from_json({{"epsilon", 1e-8}});
  CHECK(c.epsilon == 1e-8f);
  CHECK(c.beta2 == 0.999f);
  CHECK_THROWS_WITH(AdamConfig::from_json({{"beta3", 1}}), Catch::Contains("unknown key 'beta3'"));
  CHECK_THROWS_AS(AdamConfig::from_json({{"beta1", 1.0}}), Error);
}

TEST_CASE("Adam flags the group whose gradient or update turned non-finite", "[nn][adam][nan]") {
  Context& ctx = testing::test_context();
  const std::size_t n = 600;
  const std::vector<float> p0 = testing::random_floats(n, -1.0f, 1.0f, 5100);
  DeviceBuffer<float> params(ctx, p0, "adamf.params"), grads(ctx, n, "adamf.grads");
  Adam adam(ctx, n);
  adam.set_groups({{0, 200, 1.0f, 1e-7f, 0.0f, "table"},
                   {200, 200, 1.0f, 1e-7f, 0.0f, "weights"},
                   {400, 200, 1.0f, 1e-7f, 0.0f, "biases"}});
  std::vector<float> g = step_gradients(n, 0);
  grads.upload(g);
  adam.step(params, grads, 1e-2f);
  CHECK_FALSE(adam.non_finite().has_value());  // finite everywhere, including the zero and tiny gradients

  // One NaN gradient in the middle group: that group is named, as a gradient fault.
  g[321] = std::nanf("");
  grads.upload(g);
  adam.step(params, grads, 1e-2f);
  std::optional<AdamNonFinite> flagged = adam.non_finite();
  REQUIRE(flagged.has_value());
  CHECK(flagged->group == "weights");
  CHECK(flagged->gradient);
  CHECK_THAT(flagged->describe(), Catch::Contains("gradient in 'weights'"));
  adam.clear_non_finite();
  CHECK_FALSE(adam.non_finite().has_value());

  // Finite gradients but an update past FLT_MAX: the last group is named, as an update fault. Adam's
  // first step is exactly lr·sign(g) (m̂ = g, sqrt(v̂) = |g|, eps negligible), so a parameter at 3.4e38
  // with g = -1 and lr = 1e37 becomes 3.5e38 > FLT_MAX (3.40282e38) = +inf, while every other
  // parameter moves by 1e37 and stays finite.
  std::vector<float> p_big = p0;
  p_big[555] = 3.4e38f;
  params.upload(p_big);
  g = step_gradients(n, 1);
  g[555] = -1.0f;
  grads.upload(g);
  adam.reset();
  adam.step(params, grads, 1e37f);
  flagged = adam.non_finite();
  REQUIRE(flagged.has_value());
  CHECK(flagged->group == "biases");
  CHECK_FALSE(flagged->gradient);
  CHECK_THAT(flagged->describe(), Catch::Contains("update of 'biases'"));
  // reset() and upload_state() start clean.
  adam.reset();
  CHECK_FALSE(adam.non_finite().has_value());
}
