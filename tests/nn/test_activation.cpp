// Activations, the fused bias+activation forward and the fused derivative + bias-gradient reduction,
// against double references (derivatives taken from z, the kernels take them from y).
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "nerfcl/nn/activation.h"
#include "nn_reference.h"
#include "support/test_context.h"

using namespace nerfcl;
using testing::kPoison;

namespace {
const Activation kAll[] = {Activation::None, Activation::ReLU, Activation::Sigmoid, Activation::Softplus};

// Inputs: seeded uniform values plus the extremes where naive formulas overflow or lose digits.
std::vector<float> activation_inputs(std::size_t n, std::uint32_t seed) {
  std::vector<float> x = testing::random_floats(n, -30.0f, 30.0f, seed);
  const float special[] = {0.0f, 1e-8f, -1e-8f, 50.0f, -50.0f, 100.0f, -100.0f, 0.5f, -0.5f};
  for (std::size_t i = 0; i < n && i < 9; ++i) x[i] = special[i];
  return x;
}

// OpenCL 1.2 §7.4 (no native_*): sigmoid 1/(1 + exp(-z)) ≤ 3 (exp) + 0.5 (add) + 2.5 ulp (divide) = 7.2e-7
// relative, softplus ≤ 3 (exp) + 2 (log1p) + 0.5 ulp = 6.6e-7, ReLU/none exact; the bias test's rounded z = y + b adds
// ≤ 2.1e-7 where sigmoid ≥ 0.1. The absolute 1e-7 covers tiny outputs: sigmoid(-100) = 0, softplus(-100) flushed.
bool close(double got, double want) { return std::fabs(got - want) <= 1e-6 * std::fabs(want) + 1e-7; }
// dx is computed from the device's y, which near y = 1 is off by ≤ 3.5·2^-24 = 2.1e-7 absolute (2.5-ulp division,
// rounding of 1 + e^-z); sigmoid' = y(1 - y) passes that on ×|1 - 2y| ≤ 1, so 2e-7·|dy| + 1e-7 covers |dy| ≤ 2.
// Softplus' = -expm1(-y) (3 ulp) inherits ≤ 6.6e-7·y·e^-y from y: inside the relative and |dy| terms.
bool close_dx(double got, double want, double dy) {
  return std::fabs(got - want) <= 1e-6 * std::fabs(want) + 2e-7 * std::fabs(dy) + 1e-7;
}
}  // namespace

TEST_CASE("activation_forward and activation_backward match double references", "[nn][activation]") {
  Context& ctx = testing::test_context();
  for (Activation act : kAll)
    for (std::size_t n : {1, 7, 1000}) {
      INFO(activation_name(act) << " n=" << n);
      const std::vector<float> x = activation_inputs(n, 11 + std::uint32_t(n));
      const std::vector<float> dy = testing::random_floats(n, -2.0f, 2.0f, 12);
      const std::size_t guard = 17;
      DeviceBuffer<float> dx_in(ctx, x, "act.x"), dy_buf(ctx, dy, "act.dy");
      DeviceBuffer<float> y(ctx, n + guard, "act.y"), dx(ctx, n + guard, "act.dx");
      y.fill(kPoison);
      dx.fill(kPoison);
      activation_forward(ctx, act, dx_in, y, n);
      activation_backward(ctx, act, y, dy_buf, dx, n);
      const std::vector<float> got_y = y.download(), got_dx = dx.download();
      std::size_t bad_y = 0, bad_dx = 0;
      for (std::size_t i = 0; i < n; ++i) {
        if (!close(got_y[i], testing::ref_activate(act, x[i]))) ++bad_y;
        if (!close_dx(got_dx[i], dy[i] * testing::ref_derivative(act, x[i]), dy[i])) ++bad_dx;
      }
      CHECK(bad_y == 0);
      CHECK(bad_dx == 0);
      for (std::size_t i = n; i < n + guard; ++i) {  // guard cells are never written: bit-exact
        REQUIRE(got_y[i] == kPoison);
        REQUIRE(got_dx[i] == kPoison);
      }
    }
}

TEST_CASE("activations propagate NaN", "[nn][activation]") {
  Context& ctx = testing::test_context();
  DeviceBuffer<float> x(ctx, std::vector<float>{std::nanf(""), 1.0f}, "act.nan_x"), y(ctx, 2, "act.nan_y");
  for (Activation act : kAll) {
    INFO(activation_name(act));
    activation_forward(ctx, act, x, y, 2);
    CHECK(std::isnan(y.download()[0]));
  }
}

TEST_CASE("bias_activation_forward works in place on a padded view", "[nn][activation]") {
  Context& ctx = testing::test_context();
  for (Activation act : kAll)
    for (std::size_t rows : {1, 7, 1000}) {
      INFO(activation_name(act) << " rows=" << rows);
      const std::size_t cols = 37, ld = 41, offset = 5, guard = 19;
      const std::vector<float> init = testing::random_floats(offset + rows * ld + guard, -8.0f, 8.0f, 21);
      const std::vector<float> bias = testing::random_floats(3 + cols, -1.0f, 1.0f, 22);
      DeviceBuffer<float> y(ctx, init, "act.view"), b(ctx, bias, "act.bias");
      bias_activation_forward(ctx, act, mutable_matrix(y, cols, offset, ld), rows, &b, 3);
      const std::vector<float> got = y.download();
      std::size_t bad = 0, touched = 0;
      for (std::size_t i = 0; i < got.size(); ++i) {
        const bool inside = i >= offset && i < offset + rows * ld && (i - offset) % ld < cols;
        if (inside) {
          const std::size_t c = (i - offset) % ld;
          if (!close(got[i], testing::ref_activate(act, double(init[i]) + double(bias[3 + c])))) ++bad;
        } else if (std::memcmp(&got[i], &init[i], sizeof(float)) != 0) {
          ++touched;  // outside the view: never written, so bit-identical on every device
        }
      }
      CHECK(bad == 0);
      CHECK(touched == 0);
    }
}

TEST_CASE("activation_backward_bias gives dz and deterministic column sums", "[nn][activation]") {
  Context& ctx = testing::test_context();
  for (Activation act : kAll)
    for (std::size_t rows : {1, 7, 1000})
      for (bool in_place : {false, true}) {
        INFO(activation_name(act) << " rows=" << rows << " in_place=" << in_place);
        const std::size_t cols = 37, ld = 40, offset = 3;
        const std::size_t size = offset + rows * ld;
        const std::vector<float> z = testing::random_floats(size, -6.0f, 6.0f, 31);
        std::vector<float> y(size);
        for (std::size_t i = 0; i < size; ++i) y[i] = static_cast<float>(testing::ref_activate(act, z[i]));
        const std::vector<float> dy = testing::random_floats(size, -1.0f, 1.0f, 32);
        DeviceBuffer<float> y_buf(ctx, y, "abb.y"), dy_buf(ctx, dy, "abb.dy"), dz_buf(ctx, size + 8, "abb.dz");
        dz_buf.fill(kPoison);
        const std::size_t bias_offset = 4, bias_guard = 6;
        DeviceBuffer<float> bias_grad(ctx, bias_offset + cols + bias_guard, "abb.bias_grad");
        bias_grad.fill(kPoison);
        DeviceBuffer<float> partial(ctx, bias_partial_size(rows, cols), "abb.partial");
        partial.fill(kPoison);
        const MatrixRef yv = matrix(y_buf, cols, offset, ld);
        const MutableMatrixRef dz =
            in_place ? mutable_matrix(dy_buf, cols, offset, ld) : mutable_matrix(dz_buf, cols, offset, ld);
        activation_backward_bias(ctx, act, yv, matrix(dy_buf, cols, offset, ld), &dz, rows, &bias_grad, bias_offset,
                                 false, partial);
        const std::vector<float> got_dz = in_place ? dy_buf.download() : dz_buf.download();
        const std::vector<float> got_b = bias_grad.download();
        std::size_t bad_dz = 0, bad_b = 0;
        for (std::size_t c = 0; c < cols; ++c) {
          double sum = 0.0, abs_sum = 0.0;
          for (std::size_t r = 0; r < rows; ++r) {
            const std::size_t i = offset + r * ld + c;
            const double want = dy[i] * testing::ref_derivative(act, z[i]);
            // For Activation::None the kernel writes nothing: dz is dy.
            const double got = act == Activation::None ? (in_place ? got_dz[i] : dy[i]) : got_dz[i];
            if (!close_dx(got, want, dy[i])) ++bad_dz;
            sum += want;
            abs_sum += std::fabs(want);
          }
          // fp32 sums over 256-row blocks, then over ≤ 4 blocks: ≤ 255 + 3 roundings on any term's path, so
          // |error| ≤ 258·2^-24·Σ|terms| = 1.54e-5·Σ|terms|; the 6e-7·Σ|terms| + 1e-7 left cover each dz's own error
          // (y was rounded to float: ≤ 2^-25·|dy| per term, plus a few ulp of dz).
          if (!(std::fabs(got_b[bias_offset + c] - sum) <= 1.6e-5 * abs_sum + 1e-7)) ++bad_b;
        }
        CHECK(bad_dz == 0);
        CHECK(bad_b == 0);
        for (std::size_t i = 0; i < bias_offset; ++i) REQUIRE(got_b[i] == kPoison);
        for (std::size_t i = bias_offset + cols; i < got_b.size(); ++i) REQUIRE(got_b[i] == kPoison);
        if (act == Activation::None && !in_place) {
          const std::vector<float> untouched = dz_buf.download();
          for (float v : untouched) REQUIRE(v == kPoison);
        }

        // Accumulate adds to the existing gradient. Bit-exact on every device: the second run repeats the same
        // kernels in the same fixed order (no atomics) on the same data, and first + first = 2·first exactly.
        if (!in_place) {
          const std::vector<float> first = got_b;
          activation_backward_bias(ctx, act, yv, matrix(dy_buf, cols, offset, ld), &dz, rows, &bias_grad, bias_offset,
                                   true, partial);
          const std::vector<float> twice = bias_grad.download();
          for (std::size_t c = 0; c < cols; ++c)
            REQUIRE(twice[bias_offset + c] == first[bias_offset + c] + first[bias_offset + c]);
        }
      }
}

TEST_CASE("activation_backward_bias with no rows zeroes or keeps the bias gradient", "[nn][activation]") {
  // Bit-exact: with no rows the routine only fills zeros or writes nothing (no arithmetic).
  Context& ctx = testing::test_context();
  DeviceBuffer<float> dy(ctx, 8, "abb0.dy"), bias(ctx, 8, "abb0.bias"), partial(ctx, 8, "abb0.partial");
  bias.fill(0.5f);
  activation_backward_bias(ctx, Activation::None, matrix(dy, 4), matrix(dy, 4), nullptr, 0, &bias, 2, true, partial);
  CHECK(bias.download() == std::vector<float>(8, 0.5f));
  activation_backward_bias(ctx, Activation::None, matrix(dy, 4), matrix(dy, 4), nullptr, 0, &bias, 2, false, partial);
  CHECK(bias.download() == std::vector<float>{0.5f, 0.5f, 0, 0, 0, 0, 0.5f, 0.5f});
}

TEST_CASE("activation names round-trip", "[nn][activation]") {
  for (Activation act : kAll) CHECK(parse_activation(activation_name(act)) == act);
  CHECK_THROWS_AS(parse_activation("tanh"), Error);
}
