// Linear layers over concatenated inputs (the skip and view-branch concatenations) against a
// double reference that really concatenates: forward, dZ, dW, db and dX (overwrite and accumulate),
// at 1, 7, 1000 and 4096·64 rows; and the PyTorch-default Philox initialisation.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/nn/linear.h"
#include "nerfcl/shared/philox.h"
#include "nn_reference.h"
#include "support/test_context.h"

using namespace nerfcl;
using testing::kPoison;

namespace {

struct LinearRun {
  std::vector<float> y, grads, dx0, dx1;
};

// Runs a two-block layer [X0 (w0) | X1 (w1)] -> out on the device. X1 is a column block of a wider
// matrix (ld1 > w1). dX0 is overwritten, dX1 accumulated onto its initial contents.
LinearRun run_linear(Activation act, std::size_t rows, std::size_t w0, std::size_t w1, std::size_t out,
                     const std::vector<float>& params, const std::vector<float>& x0, const std::vector<float>& x1,
                     std::size_t ld1, const std::vector<float>& dy, const std::vector<float>& dx1_init) {
  Context& ctx = testing::test_context();
  const std::size_t param_offset = 9, guard = 13;
  Linear layer({w0, w1}, out, act, param_offset);
  std::vector<float> arena(param_offset + layer.parameter_count() + guard, kPoison);
  std::copy(params.begin(), params.end(), arena.begin() + param_offset);
  DeviceBuffer<float> p(ctx, arena, "lin.params"), g(ctx, arena.size(), "lin.grads");
  g.fill(kPoison);
  DeviceBuffer<float> dx0_buf(ctx, x0, "lin.x0"), dx1_buf(ctx, x1, "lin.x1");
  DeviceBuffer<float> y(ctx, rows * out + guard, "lin.y");
  y.fill(kPoison);
  const Linear::ForwardContext saved =
      layer.forward(ctx, p, {matrix(dx0_buf, w0), matrix(dx1_buf, w1, 2, ld1)}, mutable_matrix(y, out), rows);
  LinearRun run;
  run.y = y.download();
  DeviceBuffer<float> dy_buf(ctx, dy, "lin.dy"), dz(ctx, rows * out + guard, "lin.dz");
  dz.fill(kPoison);
  DeviceBuffer<float> gx0(ctx, rows * w0 + guard, "lin.dx0"), gx1(ctx, dx1_init, "lin.dx1");
  gx0.fill(kPoison);
  DeviceBuffer<float> partial(ctx, bias_partial_size(rows, out), "lin.partial");
  const std::vector<InputGradient> grad_inputs = {{mutable_matrix(gx0, w0), false},
                                                  {mutable_matrix(gx1, w1, 1, ld1), true}};
  layer.backward(ctx, p, g, saved, matrix(dy_buf, out), mutable_matrix(dz, out), grad_inputs, partial);
  run.grads = g.download();
  run.dx0 = gx0.download();
  run.dx1 = gx1.download();
  for (std::size_t i = 0; i < guard; ++i) {  // guard cells are never written: bit-exact
    REQUIRE(run.y[rows * out + i] == kPoison);
    REQUIRE(run.dx0[rows * w0 + i] == kPoison);
  }
  for (std::size_t i = 0; i < param_offset; ++i) REQUIRE(run.grads[i] == kPoison);
  for (std::size_t i = 0; i < guard; ++i) REQUIRE(run.grads[param_offset + layer.parameter_count() + i] == kPoison);
  run.grads.erase(run.grads.begin(), run.grads.begin() + param_offset);
  run.grads.resize(layer.parameter_count());
  return run;
}

// Checks one layer configuration; rows_checked: the rows whose outputs are compared (all when
// empty); dy is zero outside them so every parameter gradient involves only those rows.
void check_linear(Activation act, std::size_t rows, std::size_t w0, std::size_t w1, std::size_t out,
                  std::vector<std::size_t> rows_checked, std::uint32_t seed) {
  INFO(activation_name(act) << " rows=" << rows << " in=" << w0 << "+" << w1 << " out=" << out);
  const bool all_rows = rows_checked.empty();
  if (all_rows)
    for (std::size_t r = 0; r < rows; ++r) rows_checked.push_back(r);
  const std::size_t in = w0 + w1, ld1 = w1 + 3;
  const double bound = 1.0 / std::sqrt(double(in));
  const std::vector<float> params = testing::random_floats(out * (in + 1), -float(bound), float(bound), seed);
  const std::vector<float> x0 = testing::random_floats(rows * w0, -1.0f, 1.0f, seed + 1);
  const std::vector<float> x1 = testing::random_floats(2 + rows * ld1, -1.0f, 1.0f, seed + 2);
  std::vector<float> dy(rows * out, 0.0f);
  {
    const std::vector<float> r = testing::random_floats(rows_checked.size() * out, -1.0f, 1.0f, seed + 3);
    for (std::size_t q = 0; q < rows_checked.size(); ++q)
      std::copy(r.begin() + q * out, r.begin() + (q + 1) * out, dy.begin() + rows_checked[q] * out);
  }
  const std::vector<float> dx1_init = testing::random_floats(1 + rows * ld1, -0.5f, 0.5f, seed + 4);
  const LinearRun run = run_linear(act, rows, w0, w1, out, params, x0, x1, ld1, dy, dx1_init);

  // Reference over the checked rows, concatenating x = [x0 | x1] explicitly.
  std::vector<double> ref_y, got_y, ref_dx0, ref_dx1;
  std::vector<float> dev_y, dev_dx0, dev_dx1;
  std::vector<double> ref_grads(params.size(), 0.0);
  for (std::size_t r : rows_checked) {
    std::vector<double> x(x0.begin() + r * w0, x0.begin() + (r + 1) * w0);
    for (std::size_t c = 0; c < w1; ++c) x.push_back(x1[2 + r * ld1 + c]);
    std::vector<double> dx(in, 0.0);
    for (std::size_t o = 0; o < out; ++o) {
      double z = params[out * in + o];
      for (std::size_t i = 0; i < in; ++i) z += double(params[o * in + i]) * x[i];
      ref_y.push_back(testing::ref_activate(act, z));
      dev_y.push_back(run.y[r * out + o]);
      const double dz = dy[r * out + o] * testing::ref_derivative(act, z);
      ref_grads[out * in + o] += dz;
      for (std::size_t i = 0; i < in; ++i) {
        ref_grads[o * in + i] += dz * x[i];
        dx[i] += dz * params[o * in + i];
      }
    }
    for (std::size_t i = 0; i < w0; ++i) {
      ref_dx0.push_back(dx[i]);
      dev_dx0.push_back(run.dx0[r * w0 + i]);
    }
    for (std::size_t i = 0; i < w1; ++i) {
      ref_dx1.push_back(dx1_init[1 + r * ld1 + i] + dx[w0 + i]);
      dev_dx1.push_back(run.dx1[1 + r * ld1 + i]);
    }
  }
  // fp32 GEMMs with k ≤ 1000 terms (or 4096·64 terms of which only the checked rows are non-zero; adding zeros is
  // exact): the rounding errors of these random-sign sums grow like √k·2^-24·|partial sums|, a few 1e-7 of the
  // largest value, and activations add ≤ 7.2e-7; 1e-5 leaves 10x for another device's summation order and FMA.
  // No tolerance covers a ReLU input within the device's rounding (~2e-7) of 0 taking the other side; the closest
  // here is 2.2e-6 (computed for this data), over 10x the typical error.
  CHECK(testing::max_scaled_error(dev_y, ref_y) < 1e-5);
  CHECK(testing::max_scaled_error(run.grads, ref_grads) < 1e-5);
  CHECK(testing::max_scaled_error(dev_dx0, ref_dx0) < 1e-5);
  CHECK(testing::max_scaled_error(dev_dx1, ref_dx1) < 1e-5);
  if (!all_rows) {
    // Rows with zero upstream gradient get exactly zero input gradient (and keep the accumulated). Bit-exact on
    // every device: dz = 0·act' = 0, Σ 0·w = 0 and C + 0 = C in IEEE arithmetic (finite values).
    for (std::size_t r = 0; r < rows; r += 4099) {
      if (std::find(rows_checked.begin(), rows_checked.end(), r) != rows_checked.end()) continue;
      for (std::size_t i = 0; i < w0; ++i) REQUIRE(run.dx0[r * w0 + i] == 0.0f);
      for (std::size_t i = 0; i < w1; ++i) REQUIRE(run.dx1[1 + r * ld1 + i] == dx1_init[1 + r * ld1 + i]);
    }
  }
  // The padding columns of the strided dX1 block stay untouched (outside the GEMM's view: bit-exact).
  for (std::size_t r = 0; r < std::min<std::size_t>(rows, 50); ++r)
    for (std::size_t c = w1; c < ld1; ++c) REQUIRE(run.dx1[1 + r * ld1 + c] == dx1_init[1 + r * ld1 + c]);
}

}  // namespace

TEST_CASE("Linear forward and backward over a concatenated input match the reference", "[nn][linear]") {
  std::uint32_t seed = 1000;
  for (Activation act : {Activation::None, Activation::ReLU, Activation::Sigmoid, Activation::Softplus})
    for (std::size_t rows : {1, 7, 1000}) check_linear(act, rows, 19, 12, 33, {}, seed += 10);
  // The network's concatenation shapes: [gamma(x) 63 | h 256] -> 256 and [feature 256 | gamma(d) 27] -> 128.
  check_linear(Activation::ReLU, 7, 63, 256, 256, {}, 2000);
  check_linear(Activation::ReLU, 1000, 256, 27, 128, {}, 2010);
}

TEST_CASE("Linear at 4096x64 rows matches the reference on sampled rows", "[nn][linear]") {
  // Upstream gradients are non-zero on the sampled rows only, so the full-size GEMMs (k = 262144 for
  // dW) are checked exactly against a reference that needs those rows alone.
  const std::size_t rows = testing::lane_size(4096 * 64, 2048);  // the simulator: a smaller k for dW
  std::mt19937 pick(5);
  std::vector<std::size_t> sample = {0, 1, rows - 1};
  while (sample.size() < 48) sample.push_back(pick() % rows);
  std::sort(sample.begin(), sample.end());
  sample.erase(std::unique(sample.begin(), sample.end()), sample.end());
  check_linear(Activation::ReLU, rows, 63, 32, 64, sample, 3000);
}

TEST_CASE("Linear with no rows zeroes its parameter gradients", "[nn][linear]") {
  Context& ctx = testing::test_context();
  Linear layer({3}, 2, Activation::ReLU, 1);
  DeviceBuffer<float> p(ctx, 16, "lin0.p"), g(ctx, 16, "lin0.g"), x(ctx, 4, "lin0.x"), y(ctx, 4, "lin0.y");
  DeviceBuffer<float> partial(ctx, 4, "lin0.partial");
  g.fill(kPoison);
  const auto saved = layer.forward(ctx, p, {matrix(x, 3)}, mutable_matrix(y, 2), 0);
  layer.backward(ctx, p, g, saved, matrix(y, 2), mutable_matrix(y, 2), {InputGradient{}}, partial);
  const std::vector<float> got = g.download();  // a fill and untouched guards: bit-exact
  CHECK(got[0] == kPoison);
  for (std::size_t i = 1; i <= layer.parameter_count(); ++i) CHECK(got[i] == 0.0f);
  CHECK(got[layer.parameter_count() + 1] == kPoison);
}

TEST_CASE("Linear::initialize is PyTorch's default from Philox", "[nn][linear]") {
  Linear layer({40, 24}, 50, Activation::ReLU, 3);
  std::vector<float> host(3 + layer.parameter_count() + 2, kPoison);
  layer.initialize(host, 1234u, 7u);
  const double bound = 1.0 / 8.0;  // 1/sqrt(fan_in = 64)
  CHECK(host[0] == kPoison);
  CHECK(host[3 + layer.parameter_count()] == kPoison);
  double sum = 0.0, sum_sq = 0.0;
  for (std::size_t i = 0; i < layer.parameter_count(); ++i) {
    const float v = host[3 + i];
    REQUIRE(std::fabs(v) <= bound);
    sum += v;
    sum_sq += double(v) * v;
    // Counter (layer, i, 0, 0), key (seed, NERFCL_STREAM_INIT), first word, mapped to [-b, b). Bit-exact: host
    // integer Philox, a 24-bit integer scaled by 2^-24 (exact) and the same double expression as Linear::initialize.
    const double u =
        (nerfcl_philox4x32_10(7u, std::uint32_t(i), 0u, 0u, 1234u, NERFCL_STREAM_INIT).x >> 8) / 16777216.0;
    REQUIRE(v == static_cast<float>((2.0 * u - 1.0) * bound));
  }
  const double n = double(layer.parameter_count());
  // Fixed host data: the mean's standard error is 0.072/sqrt(3250) = 1.3e-3 (0.01 is 8 of them); the variance's
  // is b²·sqrt(4/45)/sqrt(3250) = 8.2e-5 (5e-4 is 6 of them).
  CHECK(std::fabs(sum / n) < 0.01);                           // mean 0
  CHECK(std::fabs(sum_sq / n - bound * bound / 3.0) < 5e-4);  // variance b²/3 = 0.0052
  std::vector<float> other(host.size(), kPoison);
  layer.initialize(other, 1235u, 7u);
  CHECK(other != host);  // the seed matters
}
