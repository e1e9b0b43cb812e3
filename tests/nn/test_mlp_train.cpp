// End-to-end regression: a small NerfMlp (skip connection, 4-output head) with Adam learns a known
// 2D colour/density image through a host-computed frequency encoding, to a stated error within a
// bounded number of steps. Any wrong gradient (sign, block, activation) keeps it far above that.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/nn/adam.h"
#include "nerfcl/nn/mlp.h"
#include "support/test_context.h"

using namespace nerfcl;

namespace {
constexpr int kLevels = 4;                        // frequencies 2^0..2^3 (period ≥ 4 grid cells)
constexpr int kEncodedDim = 2 + 2 * 2 * kLevels;  // [u, v, sin/cos(2^l π u), sin/cos(2^l π v)]

void encode(double u, double v, float* out) {
  out[0] = float(u);
  out[1] = float(v);
  for (int l = 0; l < kLevels; ++l) {
    const double f = std::ldexp(M_PI, l);
    out[2 + 4 * l + 0] = float(std::sin(f * u));
    out[2 + 4 * l + 1] = float(std::cos(f * u));
    out[2 + 4 * l + 2] = float(std::sin(f * v));
    out[2 + 4 * l + 3] = float(std::cos(f * v));
  }
}

// The image: smooth colours in (0.1, 0.9) and a raw density with a ring.
void target(double u, double v, double rgb[3], double& sigma) {
  rgb[0] = 0.5 + 0.4 * std::sin(3.0 * u + 1.0) * std::cos(2.0 * v);
  rgb[1] = 0.5 + 0.4 * std::tanh(2.0 * (u * u + v * v) - 0.8);
  rgb[2] = 0.5 + 0.3 * std::cos(4.0 * u * v);
  sigma = 2.0 * std::exp(-8.0 * (std::sqrt(u * u + v * v) - 0.6) * (std::sqrt(u * u + v * v) - 0.6)) - 0.5;
}

struct Grid {
  std::size_t n = 0;
  std::vector<float> enc, rgb, sigma;
};

// side x side points of [-1, 1]^2, shifted by offset (in cells) for held-out evaluation.
Grid make_grid(int side, double offset) {
  Grid g;
  g.n = std::size_t(side) * side;
  g.enc.resize(g.n * kEncodedDim);
  for (int i = 0; i < side; ++i)
    for (int j = 0; j < side; ++j) {
      const std::size_t r = std::size_t(i) * side + j;
      const double u = -1.0 + 2.0 * (j + offset) / side, v = -1.0 + 2.0 * (i + offset) / side;
      encode(u, v, &g.enc[r * kEncodedDim]);
      double rgb[3], sigma;
      target(u, v, rgb, sigma);
      for (int k = 0; k < 3; ++k) g.rgb.push_back(float(rgb[k]));
      g.sigma.push_back(float(sigma));
    }
  return g;
}

struct Errors {
  double rgb = 0, sigma = 0;
};

Errors mse(const Grid& g, const std::vector<float>& rgb, const std::vector<float>& sigma) {
  Errors e;
  for (std::size_t i = 0; i < 3 * g.n; ++i) e.rgb += (rgb[i] - g.rgb[i]) * double(rgb[i] - g.rgb[i]);
  for (std::size_t i = 0; i < g.n; ++i) e.sigma += (sigma[i] - g.sigma[i]) * double(sigma[i] - g.sigma[i]);
  e.rgb /= double(3 * g.n);
  e.sigma /= double(g.n);
  return e;
}
}  // namespace

TEST_CASE("a small NerfMlp with Adam learns a 2D image", "[nn][train]") {
  Context& ctx = testing::test_context();
  MlpConfig c;
  c.depth = 3;
  c.width = 64;
  c.skips = {0};  // layer 1 takes [gamma(x), h0]
  c.use_view_dirs = false;
  c.position_dim = kEncodedDim;
  const Grid train = make_grid(32, 0.0), held_out = make_grid(23, 0.37);
  NerfMlp net(ctx, c, train.n, 2024);
  Adam adam(ctx, net.parameter_count());
  LearningRateSchedule schedule;
  schedule.initial = 1e-2f;
  schedule.decay_rate = 0.1f;
  schedule.decay_steps = 1000;

  DeviceBuffer<float> enc(ctx, train.enc, "train.enc"), dir(ctx, 1, "train.dir");
  DeviceBuffer<float> sigma(ctx, train.n, "train.sigma"), rgb(ctx, 3 * train.n, "train.rgb");
  DeviceBuffer<float> gsigma(ctx, train.n, "train.gsigma"), grgb(ctx, 3 * train.n, "train.grgb");
  // L(θ) in double from a device forward (rgb MSE + sigma MSE, the loss trained below).
  auto device_loss = [&]() {
    net.forward_inference(enc, dir, train.n, sigma, rgb);
    const Errors e = mse(train, rgb.download(), sigma.download());
    return e.rgb + e.sigma;
  };
  // Directional derivative along the device gradient g: (L(θ + εĝ) - L(θ - εĝ)) / 2ε must equal
  // |g|. Adam tolerates a gradient that is merely mis-scaled per element (it still descends), so
  // this is what makes the test fail for such a bug too (a sigmoid derivative of y instead of
  // y(1-y) still trains, but gives ratios 0.92 and 0.70 at steps 100 and 300; correct: 1.0001, 0.998).
  std::vector<double> directional_ratio;
  auto directional_check = [&]() {
    const std::vector<float> theta = net.download_parameters(), g = net.gradients().download();
    double norm = 0.0;
    for (float v : g) norm += double(v) * v;
    norm = std::sqrt(norm);
    const double eps = 1e-4;  // |θ| ≈ 8; truncation ~ε² and fp32 loss noise ~1e-7/ε are both < 1e-3 of |g|
    auto shifted = [&](double sign) {
      std::vector<float> t(theta.size());
      for (std::size_t i = 0; i < t.size(); ++i) t[i] = float(theta[i] + sign * eps * g[i] / norm);
      net.upload_parameters(t);
      return device_loss();
    };
    const double slope = (shifted(1.0) - shifted(-1.0)) / (2.0 * eps);
    net.upload_parameters(theta);
    directional_ratio.push_back(slope / norm);
  };

  Errors first, last;
  const int steps = 400;
  for (int step = 0; step < steps; ++step) {
    net.forward(enc, dir, train.n, sigma, rgb);
    const std::vector<float> s = sigma.download(), r = rgb.download();
    const Errors e = mse(train, r, s);
    if (step == 0) first = e;
    last = e;
    // L = mean (rgb - target)² + mean (sigma - target)²: dL/drgb = 2 (rgb - t) / (3n), dL/dsigma = 2 (sigma - t) / n.
    std::vector<float> gs(train.n), gr(3 * train.n);
    for (std::size_t i = 0; i < 3 * train.n; ++i) gr[i] = float(2.0 * (r[i] - train.rgb[i]) / double(3 * train.n));
    for (std::size_t i = 0; i < train.n; ++i) gs[i] = float(2.0 * (s[i] - train.sigma[i]) / double(train.n));
    gsigma.upload(gs);
    grgb.upload(gr);
    net.backward(gsigma, grgb, train.n);
    if (step == 0 || step == 100 || step == 300)
      directional_check();  // after backward: forward_inference drops the saved forward
    adam.step(net.parameters(), net.gradients(), schedule.at(std::uint64_t(step)));
  }
  // Held-out points between the training grid's.
  DeviceBuffer<float> enc_h(ctx, held_out.enc, "train.enc_h");
  DeviceBuffer<float> sigma_h(ctx, held_out.n, "train.sigma_h"), rgb_h(ctx, 3 * held_out.n, "train.rgb_h");
  net.forward_inference(enc_h, dir, held_out.n, sigma_h, rgb_h);
  const Errors held = mse(held_out, rgb_h.download(), sigma_h.download());
  INFO("first rgb " << first.rgb << " sigma " << first.sigma << "; last rgb " << last.rgb << " sigma " << last.sigma
                    << "; held-out rgb " << held.rgb << " sigma " << held.sigma);
  // At initialisation rgb MSE is ~0.05 and sigma MSE ~0.7; after 400 steps PoCL reaches 8.4e-5 /
  // 2.8e-5 on the training grid and 8.6e-5 / 9.4e-5 held out. The bounds leave 2-5x for other
  // devices' rounding; a wrong gradient (sign, block, derivative) stays above them (tried: see
  // the nn report).
  INFO("directional derivative / |g| at steps 0, 100, 300: " << directional_ratio[0] << ", " << directional_ratio[1]
                                                             << ", " << directional_ratio[2]);
  // Measured 1.0001 and 0.998 at steps 100 and 300 (PoCL); the y-for-y(1-y) derivative bug gives 0.92 and 0.70.
  // 2e-2 sits between, 10x above the measured deviation (FD noise: θ rounded to float after the shift, ~1e-4).
  for (double ratio : directional_ratio) CHECK(std::fabs(ratio - 1.0) < 2e-2);
  CHECK(first.rgb > 0.01);   // ~0.05 at initialisation
  CHECK(last.rgb < 2e-4);    // PoCL 8.4e-5: 2.4x
  CHECK(last.sigma < 2e-4);  // PoCL 2.8e-5: 7x
  CHECK(held.rgb < 2e-4);    // PoCL 8.6e-5: 2.3x
  CHECK(held.sigma < 5e-4);  // PoCL 9.4e-5: 5x
}
