// Plain C++ double-precision references of the render kernels, written from the formulas (not from
// the kernel code), plus buffer helpers for poisoning outputs and checking guard regions.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/render/composite.h"
#include "nerfcl/shared/layout.h"
#include "support/test_context.h"

namespace nerfcl::testing {

// Elements appended after every output buffer that a kernel must leave as they were.
constexpr std::size_t kGuard = 37;
constexpr cl_uint kPoisonUint = 0xDEADBEEFu;

// A device buffer of count + kGuard elements, all set to the poison value.
DeviceBuffer<float> poisoned_floats(Context& ctx, std::size_t count, const std::string& name);
DeviceBuffer<cl_uint> poisoned_uints(Context& ctx, std::size_t count, const std::string& name);
// Number of elements of host[count .. count + kGuard) that are not the poison value (0 = untouched).
std::size_t guard_damage(const std::vector<float>& host, std::size_t count);
std::size_t guard_damage(const std::vector<cl_uint>& host, std::size_t count);
// Bitwise equality of two float ranges (NaN == NaN when the bits match).
inline bool same_bits(const float* a, const float* b, std::size_t n) {
  return std::memcmp(a, b, n * sizeof(float)) == 0;
}

namespace ref {

// World-space ray of pixel (row, col): d = R ((col + 0.5 - cx)/fx, -(row + 0.5 - cy)/fy, -1), o = origin.
void camera_ray(const nerfcl_camera& camera, double row, double col, double origin[3], double direction[3]);

// A random proper rotation (uniform quaternion), row-major.
void random_rotation(std::uint32_t seed, float rotation[9]);

// Standard normal from the same Philox words the kernels use (Box-Muller on (x, y) in double).
double density_noise_unit(std::uint32_t seed, std::uint32_t step, std::uint32_t key, std::uint32_t index);

// Packed samples of R rays for compositing, in double where the test perturbs them.
struct PackedRays {
  std::vector<cl_uint> offset, count, keys;  // [R]
  std::vector<double> raw_sigma, delta, t;   // [S]
  std::vector<double> rgb;                   // [S*3]
  std::size_t samples = 0;                   // S: size of the flat arrays (gaps included)
  std::size_t rays() const { return offset.size(); }
};

struct CompositeSettings {
  DensityActivation activation = DensityActivation::Relu;
  double noise_std = 0;
  std::uint32_t seed = 0, step = 0;
  double background[3] = {1, 1, 1};
  double termination = 0;
};

// Per-ray outputs of volume rendering; weights [S] only at the ray's own samples.
struct CompositeResult {
  std::vector<double> rgb, depth, acc, weights;
  std::vector<double> grad_scale;  // per sample: |dtau/draw| (T_{i+1}|g_i| + sum_{j>i} w_j |g_j|), for tolerances
};

// Composites ray r of p into res (res sized by composite()). With upstream gradients (gc [3], gd, ga)
// it also fills res.grad_scale at the ray's samples.
void composite_ray(const PackedRays& p, const CompositeSettings& s, std::size_t r, CompositeResult& res,
                   const double* gc = nullptr, double gd = 0, double ga = 0);
CompositeResult composite(const PackedRays& p, const CompositeSettings& s);

// Scalar loss L = sum_r <gc_r, C_r> + gd_r D_r + ga_r A_r of one ray (for finite differences).
double composite_ray_loss(const PackedRays& p, const CompositeSettings& s, std::size_t r, const double* gc, double gd,
                          double ga);

// mip-NeRF 360's distortion loss of one ray by its pairwise double sum (kernels/render/distortion.cl states it):
// samples [t_i, t_i + delta_i / |d|] (n of them, |d| = norm) mapped to s in [0, 1] (linear over [near, far],
// or in 1/t when inverse), L = sum_ij w_i w_j |m_i - m_j| + 1/3 sum_i w_i^2 (b_i - a_i).
double distortion_loss(const double* t, const double* delta, const double* w, std::size_t n, double norm, bool inverse,
                       double near, double far);

// The seed's sample_pdf for one ray, in double: fine depths (unsorted order = order of u) given the
// coarse depths t [nc], weights w [nc] and u [nf]; also the interpolation slope |dt/du| of each sample.
std::vector<double> sample_pdf(const std::vector<double>& t, const std::vector<double>& w, const std::vector<double>& u,
                               std::vector<double>* slope = nullptr);

// Random packed rays: counts in [min_count, max_count], gaps of skipped samples between rays when gaps,
// sorted depths from 2 with spacing in [0, 0.1], raw density in [raw_lo, raw_hi], colours in [0, 1],
// deltas log-uniform in [delta_lo, delta_hi] (the last sample of a ray gets last_delta when > 0).
struct RandomPackedSpec {
  std::size_t rays = 10, min_count = 0, max_count = 16;
  bool gaps = true;
  double raw_lo = -2, raw_hi = 8, delta_lo = 0.005, delta_hi = 0.2, last_delta = 0;
};
PackedRays random_packed(const RandomPackedSpec& spec, std::uint32_t seed);

}  // namespace ref

// The device copies of a PackedRays (float values equal to the reference's doubles).
struct DevicePacked {
  SampleLayout layout;
  RayBuffers rays;
  DeviceBuffer<float> raw_sigma, rgb, delta, t;
};
DevicePacked upload_packed(Context& ctx, const ref::PackedRays& p);
CompositeParams composite_params(const ref::CompositeSettings& s);
std::vector<float> to_floats(const std::vector<double>& v);

}  // namespace nerfcl::testing
