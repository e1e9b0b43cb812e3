// Host routines of kernels/nn/loss.cl: target gathering, the two-stage MSE reduction, and PSNR.
#include "nerfcl/nn/loss.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

namespace nerfcl {

namespace {
template <typename T>
void require_size(const char* routine, const DeviceBuffer<T>& buffer, std::size_t needed) {
  if (buffer.size() < needed)
    throw Error(std::string(routine) + ": buffer '" + buffer.name() + "' has " + std::to_string(buffer.size()) +
                " elements, needs " + std::to_string(needed));
}
}  // namespace

void gather_pixels(Context& context, const DeviceBuffer<float>& images, const DeviceBuffer<cl_uint>& pixel_ids,
                   std::size_t rays, DeviceBuffer<float>& target) {
  const char* routine = "gather_pixels";
  require(rays <= UINT32_MAX / 3, std::string(routine) + ": too many rays");
  require_size(routine, pixel_ids, rays);
  require_size(routine, target, rays * 3);
  const cl_ulong n_pixels = images.size() / 3;
  context.run(context.kernel("nn/loss.cl", "gather_pixels"), {rays, context.default_local_size()}, images, n_pixels,
              pixel_ids, static_cast<cl_uint>(rays), target);
}

void gather_pixels_random_background(Context& context, const DeviceBuffer<float>& images,
                                     const DeviceBuffer<float>& alpha, const DeviceBuffer<cl_uint>& pixel_ids,
                                     std::size_t rays, const std::array<float, 3>& stored_background, cl_uint seed,
                                     cl_uint step, DeviceBuffer<float>& target, DeviceBuffer<float>& background,
                                     cl_uint first_ray) {
  const char* routine = "gather_pixels_random_background";
  require(rays <= UINT32_MAX / 3, std::string(routine) + ": too many rays");
  require(alpha.size() * 3 == images.size(), std::string(routine) + ": alpha '" + alpha.name() +
                                                 "' must hold one value per pixel of '" + images.name() + "'");
  require_size(routine, pixel_ids, rays);
  require_size(routine, target, rays * 3);
  require_size(routine, background, rays * 3);
  const cl_ulong n_pixels = alpha.size();
  context.run(context.kernel("nn/loss.cl", "gather_pixels_random_background"), {rays, context.default_local_size()},
              images, alpha, n_pixels, pixel_ids, static_cast<cl_uint>(rays), first_ray, seed, step,
              stored_background[0], stored_background[1], stored_background[2], target, background);
}

LossWorkspace::LossWorkspace(Context& context)
    : partials(context, context.group_size_for(kLossGroupSize), "loss.partials") {}

void mse_loss(Context& context, const DeviceBuffer<float>& pred, const DeviceBuffer<float>& target, std::size_t rays,
              float grad_scale, DeviceBuffer<float>& grad, DeviceBuffer<float>& loss_out, std::size_t loss_index,
              LossWorkspace& workspace) {
  const char* routine = "mse_loss";
  require(rays >= 1, std::string(routine) + ": needs at least one ray");
  require(rays <= (1u << 24) / 3, std::string(routine) + ": at most 2^24 elements (the mean divides by float(n))");
  const std::size_t n = rays * 3;
  require_size(routine, pred, n);
  require_size(routine, target, n);
  require_size(routine, grad, n);
  require_size(routine, loss_out, loss_index + 1);
  const std::size_t group = context.group_size_for(kLossGroupSize);
  require_size(routine, workspace.partials, group);
  // The grid depends on n (and the device's group size) only, so the order of the sum is fixed for a given n.
  const std::size_t groups = std::min((n + group - 1) / group, group);
  const float grad_factor = static_cast<float>(2.0 * grad_scale / static_cast<double>(n));
  const Defines defines = {{"NERFCL_LOSS_GROUP", std::to_string(group)}};
  context.run(context.kernel("nn/loss.cl", "mse_partial", defines), {groups * group, group}, pred, target,
              static_cast<cl_uint>(n), grad_factor, grad, workspace.partials);
  context.run(context.kernel("nn/loss.cl", "mse_final", defines), {group, group}, workspace.partials,
              static_cast<cl_uint>(groups), static_cast<cl_uint>(n), loss_out, static_cast<cl_uint>(loss_index));
}

double psnr_from_mse(double mse) {
  if (mse == 0.0) return std::numeric_limits<double>::infinity();
  if (!(mse > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  return -10.0 * std::log10(mse);
}

}  // namespace nerfcl
