// The hash table's sparse Adam step against a double-precision lazy Adam: touched entries follow Adam,
// untouched ones keep their bits; the listed (owned backward) and dense enumerations agree bit for bit,
// with each other and with the atomic backwards; the accumulator, marks and lists are left clear; a
// second backward replaces an unapplied one; a NaN contribution is reported; the field trains with it.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "nerfcl/nn/hash_adam.h"
#include "nerfcl/nn/hash_field.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

HashGridEncoding small_encoding() {
  HashGridEncoding e;
  e.levels = 4;
  e.log2_table_size = 10;  // levels 2 and 3 hashed into 1024 entries
  e.features_per_level = 2;
  e.base_resolution = 3;
  e.finest_resolution = 40;
  return e;
}

// Points of step s: packed into a corner that moves with s, so each step touches a different part of
// the finer levels and leaves most of them untouched.
std::vector<float> step_points(std::size_t n, int s) {
  std::vector<float> p = random_floats(n * 3, 0.0f, 0.35f, 900 + std::uint32_t(s));
  for (std::size_t i = 0; i < p.size(); ++i) p[i] += 0.2f * float(s % 3);
  return p;
}

// Lazy Adam in double: entries with a non-zero gradient in some feature take Kingma & Ba's update with
// the bias corrections of step t; the others keep p, m and v.
struct RefLazyAdam {
  double beta1, beta2, eps;
  std::vector<double> p, m, v;
  std::vector<double> m_scale;  // the same recurrence over |g|: the size of the terms m sums, for its rounding bound
  void step(const std::vector<float>& g, int features, std::uint64_t t, double lr) {
    for (std::size_t e = 0; e * features < g.size(); ++e) {
      bool touched = false;
      for (int f = 0; f < features; ++f) touched |= g[e * features + f] != 0.0f;
      if (!touched) continue;
      for (int f = 0; f < features; ++f) {
        const std::size_t i = e * features + f;
        m[i] = beta1 * m[i] + (1 - beta1) * g[i];
        m_scale[i] = beta1 * m_scale[i] + (1 - beta1) * std::fabs(double(g[i]));
        v[i] = beta2 * v[i] + (1 - beta2) * double(g[i]) * g[i];
        const double mhat = m[i] / (1 - std::pow(beta1, double(t)));
        const double vhat = v[i] / (1 - std::pow(beta2, double(t)));
        p[i] -= lr * mhat / (std::sqrt(vhat) + eps);
      }
    }
  }
};

// One optimiser step as HashField makes it: Adam's own groups (none here) count the step, then the table.
struct SparseRun {
  HashGrid grid;
  HashTableAdam update;
  Adam adam;
  DeviceBuffer<float> params;
  SparseRun(Context& ctx, const HashGridEncoding& e, HashGridAtomics atomics, const std::vector<float>& p0,
            const AdamConfig& config)
      : grid(ctx, e, atomics), update(ctx, grid), adam(ctx, p0.size(), config), params(ctx, p0, "test.params") {
    adam.set_groups({});
  }
  void step(const DeviceBuffer<float>& pts, std::size_t n, const DeviceBuffer<float>& g, bool drop_lists, float lr) {
    grid.backward_sparse(pts, n, g, grid.encoding().output_dim(), 0, update);
    if (drop_lists) update.drop_lists();
    adam.step(params, params, lr);  // no groups: counts the step only
    update.step(grid, params, 0, adam, lr);
  }
};

}  // namespace

TEST_CASE("sparse table Adam follows a double lazy Adam and leaves untouched entries alone", "[hash][hash_adam]") {
  Context& ctx = test_context();
  const HashGridEncoding e = small_encoding();
  const std::size_t P = e.parameter_count(), width = e.output_dim(), n = 300;
  AdamConfig config{0.9f, 0.99f, 1e-15f, 0.0f};
  const std::vector<float> p0 = random_floats(P, -1e-2f, 1e-2f, 901);
  SparseRun run(ctx, e, HashGridAtomics::Owned, p0, config);
  REQUIRE(run.update.lists_kept());
  HashGrid dense_grid(ctx, e, HashGridAtomics::Owned);  // the float gradient the update must act on
  DeviceBuffer<float> grad(ctx, P, "test.grad_table");
  RefLazyAdam ref{config.beta1,
                  config.beta2,
                  config.epsilon,
                  {p0.begin(), p0.end()},
                  std::vector<double>(P, 0.0),
                  std::vector<double>(P, 0.0),
                  std::vector<double>(P, 0.0)};
  double lr_sum = 0.0;
  std::vector<bool> touched_ever(P, false);
  for (int s = 0; s < 6; ++s) {
    INFO("step " << s + 1);
    const std::vector<float> pts = step_points(n, s);
    std::vector<float> g = random_floats(n * width, -1.0f, 1.0f, 950 + std::uint32_t(s));
    for (std::size_t k = 0; k < g.size(); k += 5) g[k] = 0.0f;  // some features get nothing
    DeviceBuffer<float> pts_dev(ctx, pts, "test.points"), g_dev(ctx, g, "test.grad_features");
    grad.fill(kPoison);
    dense_grid.backward(pts_dev, n, g_dev, width, 0, grad, 0);
    const std::vector<float> table_grad = grad.download();
    const std::vector<float> before = run.params.download();
    const float lr = 1e-2f * float(1 + s % 2);
    run.step(pts_dev, n, g_dev, false, lr);
    ref.step(table_grad, e.features_per_level, std::uint64_t(s + 1), lr);
    lr_sum += lr;
    const std::vector<float> got = run.params.download();
    const std::vector<float> m = run.adam.first_moments().download();
    std::size_t bad = 0, moved = 0, untouched = 0, kept = 0;
    for (std::size_t i = 0; i < P; ++i) {
      const std::size_t first = i - i % e.features_per_level;  // the entry's first feature
      bool touched = false;
      for (int f = 0; f < e.features_per_level; ++f) touched |= table_grad[first + f] != 0.0f;
      if (!touched) {
        // Lazy: an untouched entry keeps its exact bits (a dense Adam would move it by its momentum).
        ++untouched;
        kept += std::memcmp(&got[i], &before[i], sizeof(float)) == 0;
        continue;
      }
      touched_ever[i] = true;
      moved += got[i] != before[i];
      // The dense Adam test's bound (tests/nn/test_adam.cpp): ≤ 1.25e-6 relative per update of size ≲ lr, plus
      // the float storage of p (2^-24 |p| per step). m: each step rounds β1·m, (1-β1)·g and their sum (3 · 2^-24
      // of the terms' size m_scale), 6 steps: 1.1e-6 · m_scale; m near 0 after sign changes has no relative bound.
      if (!(std::fabs(got[i] - ref.p[i]) <= 1e-6 * lr_sum + 6e-6 * std::fabs(ref.p[i]) + 1e-9)) ++bad;
      if (!(std::fabs(m[i] - ref.m[i]) <= 2e-6 * ref.m_scale[i] + 1e-30)) ++bad;
    }
    CHECK(bad == 0);
    CHECK(moved > 100);  // the update did act
    CHECK(untouched > 0);
    CHECK(kept == untouched);
    // The invariant the next backward relies on: accumulator, marks and lists clear.
    for (cl_long q : run.grid.accumulator().download()) REQUIRE(q == 0);
    for (cl_uchar mark : run.update.marks().download()) REQUIRE(mark == 0);
    for (cl_uint count : run.update.counts().download()) REQUIRE(count == 0);
  }
  // The moving corner left part of the finer levels untouched over all six steps.
  std::size_t never_touched = 0;
  for (std::size_t i = 0; i < P; ++i) never_touched += !touched_ever[i];
  CHECK(never_touched > P / 10);
  CHECK_FALSE(run.update.non_finite().has_value());
}

TEST_CASE("sparse table Adam: listed and dense enumerations and every backward give the same bits",
          "[hash][hash_adam]") {
  Context& ctx = test_context();
  const HashGridEncoding e = small_encoding();
  const std::size_t P = e.parameter_count(), width = e.output_dim(), n = 500;
  const AdamConfig config{0.9f, 0.99f, 1e-15f, 0.0f};
  const std::vector<float> p0 = random_floats(P, -1e-2f, 1e-2f, 902);
  std::vector<std::pair<HashGridAtomics, bool>> paths = {
      {HashGridAtomics::Owned, false}, {HashGridAtomics::Owned, true}, {HashGridAtomics::Split32, false}};
  if (device_has_int64_atomics(ctx)) paths.push_back({HashGridAtomics::Int64, false});
  std::vector<std::vector<float>> params, moments;
  for (const auto& [atomics, drop] : paths) {
    SparseRun run(ctx, e, atomics, p0, config);
    for (int s = 0; s < 4; ++s) {
      DeviceBuffer<float> pts(ctx, step_points(n, s), "test.points");
      DeviceBuffer<float> g(ctx, random_floats(n * width, -1.0f, 1.0f, 960 + std::uint32_t(s)), "test.grad_features");
      run.step(pts, n, g, drop, 1e-2f);
    }
    params.push_back(run.params.download());
    std::vector<float> mv = run.adam.first_moments().download(), v = run.adam.second_moments().download();
    mv.insert(mv.end(), v.begin(), v.end());
    moments.push_back(mv);
  }
  // The update is a function of the exact fixed-point sums (the same for every backward) and of the
  // touched rule, which does not depend on how entries are enumerated.
  for (std::size_t r = 1; r < params.size(); ++r) {
    INFO("path " << r);
    CHECK(std::memcmp(params[r].data(), params[0].data(), P * sizeof(float)) == 0);
    CHECK(std::memcmp(moments[r].data(), moments[0].data(), 2 * P * sizeof(float)) == 0);
  }
  CHECK(params[0] != p0);
}

TEST_CASE("sparse table Adam: a second backward replaces an unapplied one; NaN is reported", "[hash][hash_adam][nan]") {
  Context& ctx = test_context();
  const HashGridEncoding e = small_encoding();
  const std::size_t P = e.parameter_count(), width = e.output_dim(), n = 200;
  const AdamConfig config{0.9f, 0.99f, 1e-15f, 0.0f};
  const std::vector<float> p0 = random_floats(P, -1e-2f, 1e-2f, 903);
  DeviceBuffer<float> pts_a(ctx, step_points(n, 0), "test.points_a"), pts_b(ctx, step_points(n, 1), "test.points_b");
  DeviceBuffer<float> g(ctx, random_floats(n * width, -1.0f, 1.0f, 970), "test.grad_features");
  SparseRun once(ctx, e, HashGridAtomics::Owned, p0, config), twice(ctx, e, HashGridAtomics::Owned, p0, config);
  once.step(pts_b, n, g, false, 1e-2f);
  twice.grid.backward_sparse(pts_a, n, g, width, 0, twice.update);  // never applied
  REQUIRE(twice.update.pending());
  twice.step(pts_b, n, g, false, 1e-2f);
  CHECK(std::memcmp(once.params.download().data(), twice.params.download().data(), P * sizeof(float)) == 0);
  REQUIRE_THROWS_WITH(once.update.step(once.grid, once.params, 0, once.adam, 1e-2f),
                      Catch::Contains("no backward to apply"));

  // A NaN contribution: reported as a non-finite gradient of the table, by either enumeration, even when
  // it is the only contribution (nothing else touched).
  for (bool drop : {false, true}) {
    INFO("dense enumeration " << drop);
    std::vector<float> bad(n * width, 0.0f);
    bad[3] = std::nanf("");
    DeviceBuffer<float> bad_dev(ctx, bad, "test.bad_grad");
    SparseRun run(ctx, e, HashGridAtomics::Owned, p0, config);
    run.step(pts_a, n, bad_dev, drop, 1e-2f);
    const auto flagged = run.update.non_finite();
    REQUIRE(flagged.has_value());
    CHECK(flagged->describe() == "non-finite gradient in 'hash table'");
    run.update.clear_non_finite();
    CHECK_FALSE(run.update.non_finite().has_value());
  }
}

TEST_CASE("hash field with the sparse table update fits a colour and resumes from its state",
          "[hash][hash_adam][fit]") {
  Context& ctx = test_context();
  HashFieldConfig config;
  config.grid = small_encoding();
  config.sparse_table_update = true;
  REQUIRE(HashFieldConfig::from_json(config.to_json()).sparse_table_update);
  const std::size_t n = 256;
  HashField field(ctx, config, {-1, -1, -1}, {1, 1, 1}, n, 5);
  DeviceBuffer<float> pts(ctx, random_floats(n * 3, -0.5f, 0.5f, 980), "test.points");
  std::vector<float> dirs(n * 3, 0.0f);
  for (std::size_t i = 0; i < n; ++i) dirs[3 * i + 2] = 1.0f;
  DeviceBuffer<float> dirs_dev(ctx, dirs, "test.dirs"), sigma(ctx, n, "test.sigma"), rgb(ctx, n * 3, "test.rgb");
  DeviceBuffer<float> grad_sigma(ctx, n, "test.grad_sigma"), grad_rgb(ctx, n * 3, "test.grad_rgb");
  grad_sigma.fill(0.0f);
  // Fit rgb to (0.8, 0.2, 0.5) by the MSE's gradient 2 (rgb - target) / (3n).
  const float target[3] = {0.8f, 0.2f, 0.5f};
  auto loss_and_grad = [&]() {
    field.forward(pts, dirs_dev, n, sigma, rgb);
    const std::vector<float> c = rgb.download();
    std::vector<float> g(n * 3);
    double loss = 0.0;
    for (std::size_t i = 0; i < n * 3; ++i) {
      const double d = double(c[i]) - target[i % 3];
      loss += d * d / double(n * 3);
      g[i] = float(2.0 * d / double(n * 3));
    }
    grad_rgb.upload(g);
    return loss;
  };
  const double first = loss_and_grad();
  for (std::uint64_t step = 0; step < 60; ++step) {
    loss_and_grad();
    field.backward(grad_sigma, grad_rgb, n);
    field.optimizer_step(step);
  }
  const double last = loss_and_grad();
  CHECK(last < 0.05 * first);
  CHECK(field.non_finite_parameters().empty());
  // The state round-trips into a second field that then takes the same step bit for bit.
  HashField copy(ctx, config, {-1, -1, -1}, {1, 1, 1}, n, 6);
  copy.load_state(field.state(true), field.optimizer_steps(), true);
  for (HashField* f : {&field, &copy}) {
    f->forward(pts, dirs_dev, n, sigma, rgb);
    f->backward(grad_sigma, grad_rgb, n);
    f->optimizer_step(60);
  }
  CHECK(field.parameters().download() == copy.parameters().download());
}
