// The seed's radiance field: gamma(x), gamma(d) frequency encodings feeding NerfMlp, trained by Adam
// with NeRF's exponential learning-rate schedule.
#pragma once

#include <memory>

#include "nerfcl/nn/adam.h"
#include "nerfcl/nn/encode_frequency.h"
#include "nerfcl/nn/field.h"
#include "nerfcl/nn/mlp.h"

namespace nerfcl {

struct VanillaFieldConfig {
  MlpConfig mlp;                                // network shape (position_dim/direction_dim must match the encodings)
  FrequencyEncoding position{10, true, false};  // gamma(x): L = 10, raw input included, no pi
  FrequencyEncoding direction{4, true, false};  // gamma(d): L = 4
  AdamConfig adam;                              // optimiser
  LearningRateSchedule schedule;                // lr(step)
};

class VanillaField : public RadianceField {
 public:
  VanillaField(Context& ctx, const VanillaFieldConfig& config, std::size_t capacity, cl_uint seed);

  std::string type() const override { return "vanilla"; }
  std::size_t capacity() const override { return capacity_; }
  std::size_t parameter_count() const override { return mlp_->parameter_count(); }
  void forward(const DeviceBuffer<float>& points, const DeviceBuffer<float>& view_dirs, std::size_t n,
               DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) override;
  void backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb, std::size_t n) override;
  void density(const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw_sigma) override;
  FieldWork forward_work() const override;
  FieldWork backward_work() const override;
  FieldWork density_work() const override;
  GradientArrays gradient_arrays() override;  // the MLP's gradient arena
  void optimizer_step(std::uint64_t step) override;
  // One Adam group covers the arena (one launch per step); a flagged step is traced to its layer on
  // the host by finding the first non-finite gradient or parameter.
  std::string non_finite_parameters() const override;
  std::map<std::string, std::vector<float>> state(bool with_optimizer) const override;
  std::map<std::string, std::uint64_t> optimizer_steps() const override;
  void load_state(const std::map<std::string, std::vector<float>>& arrays,
                  const std::map<std::string, std::uint64_t>& optimizer_steps, bool with_optimizer) override;

  NerfMlp& mlp() { return *mlp_; }

 private:
  Context& ctx_;
  VanillaFieldConfig config_;
  std::size_t capacity_;
  std::unique_ptr<NerfMlp> mlp_;
  Adam adam_;
  DeviceBuffer<float> position_encoding_;   // [capacity, position_dim], kept for backward
  DeviceBuffer<float> direction_encoding_;  // [capacity, direction_dim]
  DeviceBuffer<float> scratch_rgb_;         // [capacity*3] rgb of density() (discarded)
  void encode(const DeviceBuffer<float>& points, const DeviceBuffer<float>* view_dirs, std::size_t n);
};

}  // namespace nerfcl
