// RadianceField: what the render pipeline needs from a model — raw density and colour at sample
// points (forward, with what backward needs saved), gradients into its own parameters, an optimiser
// step, density alone (for occupancy grids), and its state for checkpoints. The seed's vanilla MLP
// (frequency encoding + NerfMlp) and the hash-grid model both implement it.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl {

// Arithmetic and device memory traffic per sample of one field call, for the roofline table of `nerfcl
// bench step`: flops counts a multiply-add as 2 (GEMMs dominate; element-wise work is counted roughly),
// bytes counts each kernel's reads and writes of device memory once (table gathers at their useful size,
// every layer's activations in and out), ignoring what caches save or what cache lines waste.
struct FieldWork {
  double flops = 0.0;
  double bytes = 0.0;
};

// What a backward wrote that the ranks of a data-parallel run add up before the optimiser step
// (distributed/data_parallel.h): float ranges (summed in rank order), 64-bit fixed-point sums (added
// exactly) and flags (set on any rank -> set on all). Then gradients_summed() finishes the gradient.
struct GradientArrays {
  struct Floats {
    DeviceBuffer<float>* buffer = nullptr;
    std::size_t offset = 0, count = 0;
  };
  std::vector<Floats> floats;
  std::vector<DeviceBuffer<cl_long>*> fixed;
  std::vector<DeviceBuffer<cl_uint>*> flags;
};

class RadianceField {
 public:
  virtual ~RadianceField() = default;

  // "vanilla" or "hash": stored in checkpoints so eval/render rebuild the right model.
  virtual std::string type() const = 0;
  // Most samples one forward may take (buffers are allocated once for it).
  virtual std::size_t capacity() const = 0;
  virtual std::size_t parameter_count() const = 0;

  // points [n*3] in world space, view_dirs [n*3] unit vectors -> raw_sigma [n] (before the density
  // activation, which the compositor applies) and rgb [n*3] in [0, 1]. Saves what backward needs.
  virtual void forward(const DeviceBuffer<float>& points, const DeviceBuffer<float>& view_dirs, std::size_t n,
                       DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) = 0;
  // dL/draw_sigma [n] and dL/drgb [n*3] of the last forward -> the field's parameter gradients
  // (overwritten, not accumulated).
  virtual void backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb,
                        std::size_t n) = 0;
  // Raw density only at points [n*3] (n <= capacity), saving nothing: for occupancy-grid updates.
  virtual void density(const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw_sigma) = 0;

  // Work per sample of forward(), backward() and density() (see FieldWork).
  virtual FieldWork forward_work() const = 0;
  virtual FieldWork backward_work() const = 0;
  virtual FieldWork density_work() const = 0;

  // The arrays of the last backward that data-parallel ranks sum (see GradientArrays), and what turns
  // their sums into the gradient optimizer_step reads (the hash table converts its fixed point).
  virtual GradientArrays gradient_arrays() = 0;
  virtual void gradients_summed() {}

  // One optimiser step with the gradients of the last backward; the learning rate(s) are a pure
  // function of step.
  virtual void optimizer_step(std::uint64_t step) = 0;
  // What went non-finite in an optimiser step since the last load_state (Adam's device flags, read
  // with one small blocking read): "" when nothing, else e.g. "non-finite gradient in 'hash table'".
  virtual std::string non_finite_parameters() const = 0;

  // Named arrays of parameters (and optimiser moments when with_optimizer) for checkpoints, and the
  // inverse. load_state throws Error when a name is missing or a size differs.
  virtual std::map<std::string, std::vector<float>> state(bool with_optimizer) const = 0;
  virtual std::map<std::string, std::uint64_t> optimizer_steps() const = 0;
  virtual void load_state(const std::map<std::string, std::vector<float>>& arrays,
                          const std::map<std::string, std::uint64_t>& optimizer_steps, bool with_optimizer) = 0;
};

}  // namespace nerfcl
