// Adam (Kingma & Ba 2015) as one kernel over a flat parameter arena, with fp32 moments and bias
// correction, optional per-range parameter groups, and NeRF's exponential learning-rate schedule.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl {

struct AdamConfig {
  float beta1 = 0.9f;         // first-moment decay
  float beta2 = 0.999f;       // second-moment decay
  float epsilon = 1e-7f;      // added to sqrt(v̂) (bmild/nerf uses the Keras default 1e-7)
  float weight_decay = 0.0f;  // L2 term added to the gradient (g + wd·p), like torch.optim.Adam

  void validate() const;
  nlohmann::json to_json() const;
  static AdamConfig from_json(const nlohmann::json& json);  // missing keys keep defaults
};

// lr(step) = initial · decay_rate^(step / decay_steps): a pure function of the step (bmild/nerf:
// 5e-4 decaying by 10x over 250k steps).
struct LearningRateSchedule {
  float initial = 5e-4f;       // learning rate at step 0
  float decay_rate = 0.1f;     // factor reached after decay_steps
  float decay_steps = 250000;  // steps over which the rate falls by decay_rate

  float at(std::uint64_t step) const;
  void validate() const;
  nlohmann::json to_json() const;
  static LearningRateSchedule from_json(const nlohmann::json& json);
};

// A range of the arena with its own settings (e.g. a hash grid without weight decay).
struct AdamParameterGroup {
  std::size_t offset = 0;  // first parameter
  std::size_t count = 0;   // parameters in the group
  float lr_scale = 1.0f;   // the step's learning rate is multiplied by this
  float epsilon = 1e-7f;
  float weight_decay = 0.0f;
  std::string name = "parameters";  // names the group when its values turn non-finite ("hash table", ...)
};

// A parameter group whose step went non-finite (adam.cl's status flags), as Adam::non_finite reports it.
struct AdamNonFinite {
  std::string group;             // the group's name
  bool gradient = false;         // true: a NaN/inf gradient arrived; false: finite gradients, the update overflowed
  std::string describe() const;  // "non-finite gradient in 'hash table'" / "non-finite update of ..."
};

// Per parameter i of a group, at step t (1-based, counted by step()), with learning rate lr:
//   g = grad_i + wd·p_i;  m = β1·m + (1-β1)·g;  v = β2·v + (1-β2)·g²
//   p_i -= lr / (1 - β1^t) · m / (sqrt(v) / sqrt(1 - β2^t) + eps)
// which is Algorithm 1 of the paper (m̂ / (sqrt(v̂) + eps)), as torch.optim.Adam computes it.
class Adam {
 public:
  Adam(Context& ctx, std::size_t parameter_count, AdamConfig config = {});

  // Replaces the default single group (everything, with the config's epsilon and weight decay).
  // Groups must not overlap; parameters outside every group are left untouched.
  void set_groups(std::vector<AdamParameterGroup> groups);
  const std::vector<AdamParameterGroup>& groups() const { return groups_; }

  // One update of params from grads (one kernel launch per group; one for the default), in queue order.
  // Each launch flags its group when a gradient or an updated value is non-finite (see adam.cl).
  void step(DeviceBuffer<float>& params, const DeviceBuffer<float>& grads, float lr);
  // Reads the flags (one small blocking read, after the queue's work): the first group flagged since
  // reset(), upload_state() or clear_non_finite(), or nothing when every step so far was finite.
  std::optional<AdamNonFinite> non_finite() const;
  void clear_non_finite();

  // An update of parameters outside every group, made beside step() with its step count (the hash
  // table's sparse update, nn/hash_adam.h): the moments of the whole arena, and the coefficients of the
  // last step() at learning rate lr (step_size = lr / (1 - β1^t), inv_sqrt_bias2 = 1 / sqrt(1 - β2^t)).
  struct StepScalars {
    float step_size = 0.0f, inv_sqrt_bias2 = 0.0f;
  };
  StepScalars last_step_scalars(float lr) const;
  DeviceBuffer<float>& first_moments() { return m_; }
  DeviceBuffer<float>& second_moments() { return v_; }

  std::uint64_t steps() const { return steps_; }
  std::size_t parameter_count() const { return count_; }
  const AdamConfig& config() const { return config_; }
  // Checkpoint state: [m (parameter_count), v (parameter_count)] and the step count.
  std::vector<float> download_state() const;
  void upload_state(const std::vector<float>& state, std::uint64_t steps);
  void reset();  // zero moments, step 0

 private:
  Context& ctx_;
  std::size_t count_;
  AdamConfig config_;
  std::vector<AdamParameterGroup> groups_;
  DeviceBuffer<float> m_, v_;
  DeviceBuffer<cl_uint> status_;  // [groups] adam.cl's sticky non-finite flags, one word per group
  std::uint64_t steps_ = 0;
  std::pair<double, double> bias_corrections() const;  // 1 - β1^t, 1 - β2^t at t = steps_
};

}  // namespace nerfcl
