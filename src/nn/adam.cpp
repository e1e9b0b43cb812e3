// Adam host routine (bias corrections in double, one launch per parameter group) and the schedule.
#include "nerfcl/nn/adam.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace nerfcl {

namespace {
template <typename T>
void read_field(const nlohmann::json& json, const char* key, T& field, const char* owner) {
  if (!json.contains(key)) return;
  try {
    field = json.at(key).get<T>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string(owner) + ": bad value for '" + key + "': " + json.at(key).dump() + " (" + e.what() + ")");
  }
}
void reject_unknown(const nlohmann::json& json, std::initializer_list<const char*> keys, const char* owner) {
  require(json.is_object(), std::string(owner) + ": expected a JSON object, got " + json.dump());
  for (const auto& item : json.items()) {
    bool known = false;
    for (const char* k : keys) known = known || item.key() == k;
    require(known, std::string(owner) + ": unknown key '" + item.key() + "'");
  }
}
}  // namespace

void AdamConfig::validate() const {
  require(beta1 >= 0.0f && beta1 < 1.0f, "AdamConfig: beta1 must be in [0, 1), got " + std::to_string(beta1));
  require(beta2 >= 0.0f && beta2 < 1.0f, "AdamConfig: beta2 must be in [0, 1), got " + std::to_string(beta2));
  require(epsilon > 0.0f, "AdamConfig: epsilon must be positive, got " + std::to_string(epsilon));
  require(weight_decay >= 0.0f, "AdamConfig: weight_decay must be non-negative, got " + std::to_string(weight_decay));
}

nlohmann::json AdamConfig::to_json() const {
  return {{"beta1", beta1}, {"beta2", beta2}, {"epsilon", epsilon}, {"weight_decay", weight_decay}};
}

AdamConfig AdamConfig::from_json(const nlohmann::json& json) {
  reject_unknown(json, {"beta1", "beta2", "epsilon", "weight_decay"}, "AdamConfig");
  AdamConfig c;
  read_field(json, "beta1", c.beta1, "AdamConfig");
  read_field(json, "beta2", c.beta2, "AdamConfig");
  read_field(json, "epsilon", c.epsilon, "AdamConfig");
  read_field(json, "weight_decay", c.weight_decay, "AdamConfig");
  c.validate();
  return c;
}

float LearningRateSchedule::at(std::uint64_t step) const {
  return static_cast<float>(double(initial) * std::pow(double(decay_rate), double(step) / double(decay_steps)));
}

void LearningRateSchedule::validate() const {
  require(initial > 0.0f, "LearningRateSchedule: initial must be positive");
  require(decay_rate > 0.0f, "LearningRateSchedule: decay_rate must be positive");
  require(decay_steps > 0.0f, "LearningRateSchedule: decay_steps must be positive");
}

nlohmann::json LearningRateSchedule::to_json() const {
  return {{"initial", initial}, {"decay_rate", decay_rate}, {"decay_steps", decay_steps}};
}

LearningRateSchedule LearningRateSchedule::from_json(const nlohmann::json& json) {
  reject_unknown(json, {"initial", "decay_rate", "decay_steps"}, "LearningRateSchedule");
  LearningRateSchedule s;
  read_field(json, "initial", s.initial, "LearningRateSchedule");
  read_field(json, "decay_rate", s.decay_rate, "LearningRateSchedule");
  read_field(json, "decay_steps", s.decay_steps, "LearningRateSchedule");
  s.validate();
  return s;
}

Adam::Adam(Context& ctx, std::size_t parameter_count, AdamConfig config)
    : ctx_(ctx),
      count_(parameter_count),
      config_(config),
      m_(ctx, parameter_count, "adam.m"),
      v_(ctx, parameter_count, "adam.v") {
  config_.validate();
  require(count_ <= std::numeric_limits<cl_uint>::max(), "Adam: more than 2^32 - 1 parameters");
  set_groups({AdamParameterGroup{0, count_, 1.0f, config_.epsilon, config_.weight_decay}});
  reset();
}

std::string AdamNonFinite::describe() const {
  return gradient ? "non-finite gradient in '" + group + "'"
                  : "non-finite update of '" + group + "' (its gradient was finite)";
}

void Adam::set_groups(std::vector<AdamParameterGroup> groups) {
  std::vector<AdamParameterGroup> sorted = groups;
  std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.offset < b.offset; });
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    const AdamParameterGroup& g = sorted[i];
    require(g.offset <= count_ && g.count <= count_ - g.offset, "Adam: group [" + std::to_string(g.offset) + ", +" +
                                                                    std::to_string(g.count) + ") exceeds " +
                                                                    std::to_string(count_) + " parameters");
    require(g.epsilon > 0.0f && g.weight_decay >= 0.0f && g.lr_scale >= 0.0f,
            "Adam: group at " + std::to_string(g.offset) + " needs epsilon > 0, weight_decay >= 0, lr_scale >= 0");
    if (i > 0)
      require(
          sorted[i - 1].offset + sorted[i - 1].count <= g.offset,
          "Adam: groups at " + std::to_string(sorted[i - 1].offset) + " and " + std::to_string(g.offset) + " overlap");
  }
  groups_ = std::move(groups);
  status_ = DeviceBuffer<cl_uint>(ctx_, std::max<std::size_t>(groups_.size(), 1), "adam.status");
  status_.fill(0u);
}

std::optional<AdamNonFinite> Adam::non_finite() const {
  std::vector<cl_uint> flags(status_.size());
  status_.download(flags.data(), flags.size());
  for (std::size_t i = 0; i < groups_.size(); ++i)
    if (flags[i] != 0) return AdamNonFinite{groups_[i].name, (flags[i] & 1u) != 0};
  return std::nullopt;
}

void Adam::clear_non_finite() { status_.fill(0u); }

void Adam::step(DeviceBuffer<float>& params, const DeviceBuffer<float>& grads, float lr) {
  require(params.size() >= count_ && grads.size() >= count_, "Adam::step: '" + params.name() + "' or '" + grads.name() +
                                                                 "' holds fewer than " + std::to_string(count_) +
                                                                 " values");
  ++steps_;
  const auto [bias1, bias2] = bias_corrections();
  const float inv_sqrt_bias2 = static_cast<float>(1.0 / std::sqrt(bias2));
  cl::Kernel& kernel = ctx_.kernel("nn/adam.cl", "adam_step");
  for (std::size_t slot = 0; slot < groups_.size(); ++slot) {
    const AdamParameterGroup& g = groups_[slot];
    if (g.count == 0) continue;
    const float step_size = static_cast<float>(double(lr) * double(g.lr_scale) / bias1);
    ctx_.run(kernel, {g.count, ctx_.default_local_size()}, params, grads, m_, v_, static_cast<cl_uint>(g.offset),
             static_cast<cl_uint>(g.count), config_.beta1, config_.beta2, g.epsilon, g.weight_decay, step_size,
             inv_sqrt_bias2, status_, static_cast<cl_uint>(slot));
  }
}

std::pair<double, double> Adam::bias_corrections() const {
  // In double: 1 - β^t loses all digits in float once β^t is near 1 (small t).
  const double t = static_cast<double>(steps_);
  return {1.0 - std::pow(double(config_.beta1), t), 1.0 - std::pow(double(config_.beta2), t)};
}

Adam::StepScalars Adam::last_step_scalars(float lr) const {
  require(steps_ >= 1, "Adam::last_step_scalars: no step taken yet");
  const auto [bias1, bias2] = bias_corrections();
  return {static_cast<float>(double(lr) / bias1), static_cast<float>(1.0 / std::sqrt(bias2))};
}

std::vector<float> Adam::download_state() const {
  std::vector<float> state(2 * count_);
  m_.download(state.data(), count_);
  v_.download(state.data() + count_, count_);
  return state;
}

void Adam::upload_state(const std::vector<float>& state, std::uint64_t steps) {
  require(state.size() == 2 * count_, "Adam::upload_state: " + std::to_string(state.size()) + " values, expected " +
                                          std::to_string(2 * count_) + " (m and v of " + std::to_string(count_) +
                                          " parameters)");
  m_.upload(state.data(), count_);
  v_.upload(state.data() + count_, count_);
  steps_ = steps;
  clear_non_finite();
}

void Adam::reset() {
  m_.fill(0.0f);
  v_.fill(0.0f);
  steps_ = 0;
  clear_non_finite();
}

}  // namespace nerfcl
