// VanillaField: frequency encodings + NerfMlp + Adam behind the RadianceField interface.
#include "nerfcl/nn/vanilla_field.h"

#include <cmath>

namespace nerfcl {

VanillaField::VanillaField(Context& ctx, const VanillaFieldConfig& config, std::size_t capacity, cl_uint seed)
    : ctx_(ctx),
      config_(config),
      capacity_(capacity),
      mlp_(std::make_unique<NerfMlp>(ctx, config.mlp, capacity, seed)),
      adam_(ctx, mlp_->parameter_count(), config.adam),
      position_encoding_(ctx, capacity * static_cast<std::size_t>(config.mlp.position_dim),
                         "vanilla.position_encoding"),
      direction_encoding_(ctx,
                          config.mlp.use_view_dirs ? capacity * static_cast<std::size_t>(config.mlp.direction_dim) : 0,
                          "vanilla.direction_encoding"),
      scratch_rgb_(ctx, capacity * 3, "vanilla.scratch_rgb") {
  require(config.position.output_dim() == config.mlp.position_dim,
          "vanilla field: gamma(x) has " + std::to_string(config.position.output_dim()) + " values, the MLP expects " +
              std::to_string(config.mlp.position_dim));
  require(!config.mlp.use_view_dirs || config.direction.output_dim() == config.mlp.direction_dim,
          "vanilla field: gamma(d) width does not match the MLP's direction_dim");
}

void VanillaField::encode(const DeviceBuffer<float>& points, const DeviceBuffer<float>* view_dirs, std::size_t n) {
  require(n <= capacity_,
          "vanilla field: " + std::to_string(n) + " samples exceed its capacity of " + std::to_string(capacity_));
  const std::size_t position_dim = static_cast<std::size_t>(config_.mlp.position_dim);
  encode_frequency(ctx_, config_.position, points, n, position_encoding_, position_dim, 0);
  if (view_dirs && config_.mlp.use_view_dirs) {
    const std::size_t direction_dim = static_cast<std::size_t>(config_.mlp.direction_dim);
    encode_frequency(ctx_, config_.direction, *view_dirs, n, direction_encoding_, direction_dim, 0);
  }
}

void VanillaField::forward(const DeviceBuffer<float>& points, const DeviceBuffer<float>& view_dirs, std::size_t n,
                           DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) {
  encode(points, &view_dirs, n);
  mlp_->forward(position_encoding_, direction_encoding_, n, raw_sigma, rgb);
}

void VanillaField::backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb,
                            std::size_t n) {
  mlp_->backward(grad_raw_sigma, grad_rgb, n);
}

void VanillaField::density(const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw_sigma) {
  // The density head reads only the trunk; the colour branch still runs on stale direction values
  // and its output is discarded.
  encode(points, nullptr, n);
  mlp_->forward_inference(position_encoding_, direction_encoding_, n, raw_sigma, scratch_rgb_);
}

GradientArrays VanillaField::gradient_arrays() {
  GradientArrays arrays;
  arrays.floats.push_back({&mlp_->gradients(), 0, mlp_->parameter_count()});
  return arrays;
}

void VanillaField::optimizer_step(std::uint64_t step) {
  adam_.step(mlp_->parameters(), mlp_->gradients(), config_.schedule.at(step));
}

FieldWork VanillaField::forward_work() const {
  // gamma(x), gamma(d): 12 B in, one sin or cos (~10 flops) per value out; then every GEMM and activation.
  FieldWork work{10.0 * double(config_.mlp.position_dim + config_.mlp.direction_dim),
                 24.0 + 4.0 * double(config_.mlp.position_dim + config_.mlp.direction_dim)};
  for (const Linear& layer : mlp_->layers()) work.bytes += layer.forward_bytes_per_row();
  work.flops += mlp_->flops_per_sample_forward();
  return work;
}

FieldWork VanillaField::density_work() const {
  // density() runs the whole inference network (the colour branch on stale directions).
  return forward_work();
}

FieldWork VanillaField::backward_work() const {
  // dW of every layer and dX into the layers' inputs that are activations (not the encodings).
  FieldWork work{mlp_->flops_per_sample_backward(), 0.0};
  for (const Linear& layer : mlp_->layers()) work.bytes += layer.backward_bytes_per_row(layer.input_width());
  return work;
}

std::string VanillaField::non_finite_parameters() const {
  const std::optional<AdamNonFinite> flagged = adam_.non_finite();
  if (!flagged) return "";
  // The arena the flag points at: the gradients for a bad gradient, else the updated parameters.
  std::vector<float> values(mlp_->parameter_count());
  (flagged->gradient ? mlp_->gradients() : mlp_->parameters()).download(values.data(), values.size());
  std::size_t first = 0;
  while (first < values.size() && std::isfinite(values[first])) ++first;
  AdamNonFinite located = *flagged;
  located.group = "vanilla MLP";
  const std::vector<Linear>& layers = mlp_->layers();
  for (std::size_t l = 0; l < layers.size(); ++l) {
    const Linear& layer = layers[l];
    const std::size_t weights = layer.output_width() * layer.input_width();
    if (first >= layer.weight_offset() && first < layer.weight_offset() + weights)
      located.group = "vanilla MLP layer '" + mlp_->layer_names()[l] + "' weights";
    if (first >= layer.bias_offset() && first < layer.bias_offset() + layer.output_width())
      located.group = "vanilla MLP layer '" + mlp_->layer_names()[l] + "' biases";
  }
  return located.describe();
}

std::map<std::string, std::vector<float>> VanillaField::state(bool with_optimizer) const {
  std::map<std::string, std::vector<float>> arrays;
  arrays["parameters"] = mlp_->download_parameters();
  if (with_optimizer) arrays["adam"] = adam_.download_state();
  return arrays;
}

std::map<std::string, std::uint64_t> VanillaField::optimizer_steps() const { return {{"adam", adam_.steps()}}; }

void VanillaField::load_state(const std::map<std::string, std::vector<float>>& arrays,
                              const std::map<std::string, std::uint64_t>& steps, bool with_optimizer) {
  const auto parameters = arrays.find("parameters");
  require(parameters != arrays.end(), "vanilla field state has no 'parameters'");
  require(parameters->second.size() == mlp_->parameter_count(),
          "saved vanilla network has " + std::to_string(parameters->second.size()) +
              " parameters, the configured one " + std::to_string(mlp_->parameter_count()));
  mlp_->upload_parameters(parameters->second);
  if (with_optimizer) {
    const auto adam = arrays.find("adam");
    const auto adam_steps = steps.find("adam");
    require(adam != arrays.end() && adam_steps != steps.end(), "vanilla field state has no Adam moments");
    adam_.upload_state(adam->second, adam_steps->second);
  }
}

}  // namespace nerfcl
