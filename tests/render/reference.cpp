// Double-precision references of the render kernels and the poison/guard helpers.
#include "render/reference.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "nerfcl/shared/philox.h"

namespace nerfcl::testing {

DeviceBuffer<float> poisoned_floats(Context& ctx, std::size_t count, const std::string& name) {
  DeviceBuffer<float> buffer(ctx, count + kGuard, name);
  buffer.fill(kPoison);
  return buffer;
}

DeviceBuffer<cl_uint> poisoned_uints(Context& ctx, std::size_t count, const std::string& name) {
  DeviceBuffer<cl_uint> buffer(ctx, count + kGuard, name);
  buffer.fill(kPoisonUint);
  return buffer;
}

std::size_t guard_damage(const std::vector<float>& host, std::size_t count) {
  std::size_t bad = 0;
  for (std::size_t i = count; i < host.size(); ++i) bad += !(host[i] == kPoison);  // a NaN counts as damage
  return bad + (host.size() < count + kGuard ? 1 : 0);
}

std::size_t guard_damage(const std::vector<cl_uint>& host, std::size_t count) {
  std::size_t bad = 0;
  for (std::size_t i = count; i < host.size(); ++i) bad += host[i] != kPoisonUint;
  return bad + (host.size() < count + kGuard ? 1 : 0);
}

namespace ref {

void camera_ray(const nerfcl_camera& c, double row, double col, double origin[3], double direction[3]) {
  const double cam[3] = {(col + 0.5 - c.cx) / c.fx, -(row + 0.5 - c.cy) / c.fy, -1.0};
  for (int a = 0; a < 3; ++a) {
    direction[a] = 0;
    for (int b = 0; b < 3; ++b) direction[a] += double(c.rotation[3 * a + b]) * cam[b];
    origin[a] = c.origin[a];
  }
}

void random_rotation(std::uint32_t seed, float rotation[9]) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> normal;
  double q[4], n = 0;
  for (double& v : q) {
    v = normal(gen);
    n += v * v;
  }
  n = std::sqrt(n);
  const double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
  const double m[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                       2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                       2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
  for (int i = 0; i < 9; ++i) rotation[i] = static_cast<float>(m[i]);
}

double density_noise_unit(std::uint32_t seed, std::uint32_t step, std::uint32_t key, std::uint32_t index) {
  const nerfcl_u32x4 r = nerfcl_random4(seed, NERFCL_STREAM_DENSITY_NOISE, step, key, index, 0);
  const double u1 = nerfcl_uniform01_open0(r.x), u2 = nerfcl_uniform01(r.y);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

namespace {
// density.cl's activations in double: relu, softplus, exp truncated at kExpDensityMax (slope 0 above it).
double activate(double x, DensityActivation activation) {
  if (activation == DensityActivation::Softplus) return x > 30 ? x + std::log1p(std::exp(-x)) : std::log1p(std::exp(x));
  if (activation == DensityActivation::Exp) return std::exp(std::min(x, double(kExpDensityMax)));
  return x > 0 ? x : 0;
}
double activate_slope(double x, DensityActivation activation) {
  if (activation == DensityActivation::Softplus) return 1.0 / (1.0 + std::exp(-x));
  if (activation == DensityActivation::Exp) return x < kExpDensityMax ? std::exp(x) : 0;
  return x > 0 ? 1 : 0;
}
}  // namespace

namespace {
// One ray: colour, depth and acc; weights[i] and (with gc) grad_scale[i] for its count samples.
void ray_eval(const PackedRays& p, const CompositeSettings& s, std::size_t r, double colour_out[3], double& depth_out,
              double& acc_out, double* weights, double* grad_scale, const double* gc, double gd, double ga) {
  const std::size_t first = p.offset[r], count = p.count[r];
  std::vector<double> next_t(count, 0.0), slope(count, 0.0);
  double optical = 0, acc = 0, depth = 0, colour[3] = {0, 0, 0};
  for (std::size_t i = 0; i < count; ++i) weights[i] = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t k = first + i;
    const double transmittance = std::exp(-optical);
    if (transmittance < s.termination) break;  // this and every later sample: weight 0
    const double noise =
        s.noise_std == 0 ? 0.0 : s.noise_std * density_noise_unit(s.seed, s.step, p.keys[r], cl_uint(i));
    const double x = p.raw_sigma[k] + noise;
    const double sigma = activate(x, s.activation);
    const double tau = sigma * p.delta[k];
    weights[i] = transmittance * (1.0 - std::exp(-tau));
    optical += tau;
    next_t[i] = std::exp(-optical);
    slope[i] = p.delta[k] * activate_slope(x, s.activation);
    acc += weights[i];
    depth += weights[i] * p.t[k];
    for (int c = 0; c < 3; ++c) colour[c] += weights[i] * p.rgb[3 * k + c];
  }
  for (int c = 0; c < 3; ++c) colour_out[c] = colour[c] + (1.0 - acc) * s.background[c];
  depth_out = depth;
  acc_out = acc;
  if (gc && grad_scale) {
    double suffix = 0;
    for (std::size_t i = count; i-- > 0;) {
      const std::size_t k = first + i;
      double g = gd * p.t[k] + ga;
      for (int c = 0; c < 3; ++c) g += gc[c] * (p.rgb[3 * k + c] - s.background[c]);
      grad_scale[i] = slope[i] * (next_t[i] * std::fabs(g) + suffix);
      suffix += weights[i] * std::fabs(g);
    }
  }
}
}  // namespace

void composite_ray(const PackedRays& p, const CompositeSettings& s, std::size_t r, CompositeResult& res,
                   const double* gc, double gd, double ga) {
  const std::size_t first = p.offset[r];
  ray_eval(p, s, r, &res.rgb[3 * r], res.depth[r], res.acc[r], res.weights.data() + first,
           gc ? res.grad_scale.data() + first : nullptr, gc, gd, ga);
}

CompositeResult composite(const PackedRays& p, const CompositeSettings& s) {
  CompositeResult res;
  res.rgb.assign(p.rays() * 3, 0);
  res.depth.assign(p.rays(), 0);
  res.acc.assign(p.rays(), 0);
  res.weights.assign(p.samples, 0);
  res.grad_scale.assign(p.samples, 0);
  for (std::size_t r = 0; r < p.rays(); ++r) composite_ray(p, s, r, res);
  return res;
}

double composite_ray_loss(const PackedRays& p, const CompositeSettings& s, std::size_t r, const double* gc, double gd,
                          double ga) {
  std::vector<double> weights(p.count[r]);
  double colour[3], depth, acc;
  ray_eval(p, s, r, colour, depth, acc, weights.data(), nullptr, nullptr, 0, 0);
  return gc[0] * colour[0] + gc[1] * colour[1] + gc[2] * colour[2] + gd * depth + ga * acc;
}

double distortion_loss(const double* t, const double* delta, const double* w, std::size_t n, double norm, bool inverse,
                       double near, double far) {
  auto normalised = [&](double depth) {  // s(t), clamped to [0, 1]
    const double s =
        inverse ? (depth <= 0 ? 0.0 : (1 / near - 1 / depth) / (1 / near - 1 / far)) : (depth - near) / (far - near);
    return std::min(1.0, std::max(0.0, s));
  };
  std::vector<double> m(n), u(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double a = normalised(t[i]), b = normalised(t[i] + delta[i] / norm);
    m[i] = 0.5 * (a + b);
    u[i] = b - a;
  }
  double loss = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j) loss += w[i] * w[j] * std::fabs(m[i] - m[j]);
    loss += w[i] * w[i] * u[i] / 3;
  }
  return loss;
}

std::vector<double> sample_pdf(const std::vector<double>& t, const std::vector<double>& w, const std::vector<double>& u,
                               std::vector<double>* slope) {
  const std::size_t nc = t.size();
  std::vector<double> bins(nc - 1), pdf(nc - 2), cdf(nc - 1, 0.0);
  for (std::size_t j = 0; j + 1 < nc; ++j) bins[j] = 0.5 * (t[j] + t[j + 1]);
  double total = 0;
  for (std::size_t j = 0; j < nc - 2; ++j) total += w[j + 1] + 1e-5;
  for (std::size_t j = 0; j < nc - 2; ++j) pdf[j] = (w[j + 1] + 1e-5) / total;
  for (std::size_t j = 0; j < nc - 2; ++j) cdf[j + 1] = cdf[j] + pdf[j];
  // The kernel's last CDF entry is exactly 1. The seed's cumsum may round to 1 + ulp, and then u = 1
  // with a zero-mass last bin falls back one bin (the guarded step makes the inverse discontinuous
  // there): both are valid inverses, the test pins the kernel's. The kernel sets its last CDF entry and
  // its last deterministic u to the literal 1 (not total / total and (nf - 1) / (nf - 1), which are 1 only
  // under a correctly rounded division; OpenCL 1.2 allows 2.5 ulp), so this holds on every device.
  cdf[nc - 2] = 1.0;
  std::vector<double> out(u.size());
  if (slope) slope->assign(u.size(), 0.0);
  for (std::size_t k = 0; k < u.size(); ++k) {
    // searchsorted(cdf, u, side='right'): first index whose cdf is > u.
    const std::size_t inds = std::upper_bound(cdf.begin(), cdf.end(), u[k]) - cdf.begin();
    const std::size_t below = inds > 0 ? inds - 1 : 0;
    const std::size_t above = std::min(inds, nc - 2);
    double denom = cdf[above] - cdf[below];
    if (denom < 1e-5) denom = 1;
    const double f = (u[k] - cdf[below]) / denom;
    out[k] = bins[below] + f * (bins[above] - bins[below]);
    if (slope) (*slope)[k] = std::fabs(bins[above] - bins[below]) / denom;
  }
  return out;
}

PackedRays random_packed(const RandomPackedSpec& spec, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_int_distribution<std::size_t> count_dist(spec.min_count, spec.max_count), gap_dist(0, 2);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  PackedRays p;
  p.offset.resize(spec.rays);
  p.count.resize(spec.rays);
  p.keys.resize(spec.rays);
  std::size_t total = 0;
  for (std::size_t r = 0; r < spec.rays; ++r) {
    if (spec.gaps) total += gap_dist(gen);
    p.offset[r] = static_cast<cl_uint>(total);
    p.count[r] = static_cast<cl_uint>(count_dist(gen));
    p.keys[r] = static_cast<cl_uint>(7919u * r + seed);
    total += p.count[r];
  }
  p.samples = total;
  // Gap samples get finite junk the kernels must ignore.
  p.raw_sigma.assign(total, 3.0);
  p.delta.assign(total, 0.5);
  p.t.assign(total, 1.0);
  p.rgb.assign(3 * total, 0.5);
  const double log_lo = std::log(spec.delta_lo), log_hi = std::log(spec.delta_hi);
  for (std::size_t r = 0; r < spec.rays; ++r) {
    float depth = 2.0f;
    for (std::size_t i = 0; i < p.count[r]; ++i) {
      const std::size_t s = p.offset[r] + i;
      depth += 0.1f * unit(gen);
      p.t[s] = depth;
      p.raw_sigma[s] = static_cast<float>(spec.raw_lo + (spec.raw_hi - spec.raw_lo) * unit(gen));
      p.delta[s] = static_cast<float>(std::exp(log_lo + (log_hi - log_lo) * unit(gen)));
      if (spec.last_delta > 0 && i + 1 == p.count[r]) p.delta[s] = static_cast<float>(spec.last_delta);
      for (int c = 0; c < 3; ++c) p.rgb[3 * s + c] = unit(gen);
    }
  }
  return p;
}

}  // namespace ref

std::vector<float> to_floats(const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); }

DevicePacked upload_packed(Context& ctx, const ref::PackedRays& p) {
  DevicePacked d;
  d.layout.ray_offset = DeviceBuffer<cl_uint>(ctx, p.offset, "test.ray_offset");
  d.layout.ray_count = DeviceBuffer<cl_uint>(ctx, p.count, "test.ray_count");
  d.rays.keys = DeviceBuffer<cl_uint>(ctx, p.keys, "test.keys");
  d.raw_sigma = DeviceBuffer<float>(ctx, to_floats(p.raw_sigma), "test.raw_sigma");
  d.rgb = DeviceBuffer<float>(ctx, to_floats(p.rgb), "test.rgb");
  d.delta = DeviceBuffer<float>(ctx, to_floats(p.delta), "test.delta");
  d.t = DeviceBuffer<float>(ctx, to_floats(p.t), "test.t");
  return d;
}

CompositeParams composite_params(const ref::CompositeSettings& s) {
  CompositeParams params;
  params.activation = s.activation;
  params.noise_std = static_cast<float>(s.noise_std);
  params.key = RandomKey{s.seed, s.step};
  for (int c = 0; c < 3; ++c) params.background[c] = static_cast<float>(s.background[c]);
  params.termination_threshold = static_cast<float>(s.termination);
  return params;
}

}  // namespace nerfcl::testing
