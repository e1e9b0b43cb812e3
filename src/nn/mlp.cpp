// NerfMlp: builds the layer graph from MlpConfig, plans buffer reuse, runs forward/backward.
#include "nerfcl/nn/mlp.h"

#include <algorithm>
#include <set>

namespace nerfcl {

// ---------------------------------------------------------------------------------------------
// Buffer plans. Backward walks the layers in reverse; the gradient w.r.t. a layer's output lives
// in a slot from its first consumer's backward until its own backward is done. Inference walks
// forward; a layer's output lives in a slot until its last consumer has run. Slots are reused
// greedily, so the vanilla model needs 2 gradient slots and 2 inference slots.
struct NerfMlp::Plan {
  struct BackwardStep {
    int layer = 0;
    int dy_slot = -1;                    // -1: the caller's head gradient
    int dz_slot = -1;                    // -1: dZ is dY (identity activation)
    std::vector<int> input_slots;        // per input block: slot of a Layer source, else -1
    std::vector<bool> input_accumulate;  // add to the target instead of overwriting
  };
  std::vector<BackwardStep> backward;
  int gradient_slots = 0;
  std::vector<int> inference_slot;               // per layer: slot of its output (-1: a head, written outside)
  std::vector<std::vector<int>> inference_free;  // per layer: slots free once it has run
  int inference_slots = 0;
};

namespace {
struct SlotPool {
  std::vector<int> free;
  int count = 0;
  int take() {
    if (free.empty()) return count++;
    const int s = free.back();
    free.pop_back();
    return s;
  }
  void give(int s) {
    if (s >= 0) free.push_back(s);
  }
};
}  // namespace

// ---------------------------------------------------------------------------------------------
// MlpConfig

void MlpConfig::validate() const {
  require(depth >= 1, "MlpConfig: depth must be at least 1 (got " + std::to_string(depth) + ")");
  require(width >= 1, "MlpConfig: width must be positive (got " + std::to_string(width) + ")");
  require(position_dim >= 1, "MlpConfig: position_dim must be positive (got " + std::to_string(position_dim) + ")");
  std::set<int> seen;
  for (int s : skips) {
    require(s >= 0 && s <= depth - 2, "MlpConfig: skip " + std::to_string(s) + " must be in [0, depth - 2] = [0, " +
                                          std::to_string(depth - 2) + "] (the layer after it takes the skip)");
    require(seen.insert(s).second, "MlpConfig: skip " + std::to_string(s) + " is listed twice");
  }
  if (use_view_dirs) {
    require(view_width >= 1, "MlpConfig: view_width must be positive (got " + std::to_string(view_width) + ")");
    require(direction_dim >= 1,
            "MlpConfig: direction_dim must be positive with use_view_dirs (got " + std::to_string(direction_dim) + ")");
  }
}

nlohmann::json MlpConfig::to_json() const {
  return nlohmann::json{{"depth", depth},
                        {"width", width},
                        {"skips", skips},
                        {"use_view_dirs", use_view_dirs},
                        {"view_width", view_width},
                        {"position_dim", position_dim},
                        {"direction_dim", direction_dim}};
}

MlpConfig MlpConfig::from_json(const nlohmann::json& json) {
  require(json.is_object(), "MlpConfig: expected a JSON object, got " + json.dump());
  MlpConfig c;
  for (const auto& [key, value] : json.items()) {
    try {
      if (key == "depth")
        c.depth = value.get<int>();
      else if (key == "width")
        c.width = value.get<int>();
      else if (key == "skips")
        c.skips = value.get<std::vector<int>>();
      else if (key == "use_view_dirs")
        c.use_view_dirs = value.get<bool>();
      else if (key == "view_width")
        c.view_width = value.get<int>();
      else if (key == "position_dim")
        c.position_dim = value.get<int>();
      else if (key == "direction_dim")
        c.direction_dim = value.get<int>();
      else
        throw Error("MlpConfig: unknown key '" + key + "'");
    } catch (const nlohmann::json::exception& e) {
      throw Error("MlpConfig: bad value for '" + key + "': " + value.dump() + " (" + e.what() + ")");
    }
  }
  c.validate();
  return c;
}

bool MlpConfig::operator==(const MlpConfig& o) const { return difference(o).empty(); }

std::string MlpConfig::difference(const MlpConfig& o) const {
  std::string out;
  auto field = [&](const char* name, const std::string& a, const std::string& b) {
    if (a == b) return;
    if (!out.empty()) out += "; ";
    out += std::string(name) + " " + a + " vs " + b;
  };
  auto list = [](const std::vector<int>& v) {
    std::string s = "[";
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + std::to_string(v[i]);
    return s + "]";
  };
  field("depth", std::to_string(depth), std::to_string(o.depth));
  field("width", std::to_string(width), std::to_string(o.width));
  field("skips", list(skips), list(o.skips));
  field("use_view_dirs", use_view_dirs ? "true" : "false", o.use_view_dirs ? "true" : "false");
  field("position_dim", std::to_string(position_dim), std::to_string(o.position_dim));
  // Branch settings only matter when the branch exists.
  if (use_view_dirs || o.use_view_dirs) {
    field("view_width", std::to_string(view_width), std::to_string(o.view_width));
    field("direction_dim", std::to_string(direction_dim), std::to_string(o.direction_dim));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// NerfMlp construction

std::size_t NerfMlp::source_width(const Source& s) const {
  switch (s.kind) {
    case Source::Position:
      return static_cast<std::size_t>(config_.position_dim);
    case Source::Direction:
      return static_cast<std::size_t>(config_.direction_dim);
    case Source::Layer:
      return layers_.at(s.layer).output_width();
  }
  return 0;
}

void NerfMlp::add_layer(const std::string& name, std::vector<Source> sources, std::size_t out, Activation act,
                        Head head) {
  std::vector<std::size_t> widths;
  for (const Source& s : sources) widths.push_back(source_width(s));
  layers_.emplace_back(widths, out, act, parameter_count_);
  parameter_count_ += layers_.back().parameter_count();
  sources_.push_back(std::move(sources));
  heads_.push_back(head);
  names_.push_back(name);
  max_width_ = std::max(max_width_, out);
}

NerfMlp::NerfMlp(Context& ctx, const MlpConfig& config, std::size_t capacity_rows, cl_uint seed)
    : ctx_(ctx), config_(config), capacity_(capacity_rows), plan_(std::make_unique<Plan>()) {
  config_.validate();
  require(capacity_ >= 1, "NerfMlp: capacity must be at least one row");
  const std::size_t width = static_cast<std::size_t>(config_.width);
  const std::set<int> skips(config_.skips.begin(), config_.skips.end());
  for (int i = 0; i < config_.depth; ++i) {
    std::vector<Source> in;
    if (i == 0)
      in = {{Source::Position}};
    else if (skips.count(i - 1))
      in = {{Source::Position}, {Source::Layer, i - 1}};  // [gamma(x), h_{i-1}]
    else
      in = {{Source::Layer, i - 1}};
    add_layer("trunk" + std::to_string(i), in, width, Activation::ReLU, Head::None);
  }
  const int trunk = config_.depth - 1;
  add_layer("sigma", {{Source::Layer, trunk}}, 1, Activation::None, Head::Sigma);
  if (config_.use_view_dirs) {
    add_layer("feature", {{Source::Layer, trunk}}, width, Activation::None, Head::None);
    const int feature = static_cast<int>(layers_.size()) - 1;
    add_layer("view", {{Source::Layer, feature}, {Source::Direction}}, static_cast<std::size_t>(config_.view_width),
              Activation::ReLU, Head::None);
    add_layer("rgb", {{Source::Layer, feature + 1}}, 3, Activation::Sigmoid, Head::Rgb);
  } else {
    add_layer("rgb", {{Source::Layer, trunk}}, 3, Activation::Sigmoid, Head::Rgb);
  }

  // Backward plan (reverse layer order).
  const int count = static_cast<int>(layers_.size());
  {
    SlotPool pool;
    std::vector<int> slot_of(count, -1);
    for (int L = count - 1; L >= 0; --L) {
      Plan::BackwardStep step;
      step.layer = L;
      if (heads_[L] == Head::None) {
        require(slot_of[L] >= 0, "NerfMlp: layer " + names_[L] + " feeds nothing");
        step.dy_slot = slot_of[L];
        step.dz_slot = slot_of[L];  // in place (unused for the identity)
      } else if (layers_[L].activation() != Activation::None) {
        step.dz_slot = pool.take();
      }
      for (const Source& s : sources_[L]) {
        if (s.kind != Source::Layer) {
          step.input_slots.push_back(-1);
          step.input_accumulate.push_back(false);  // decided at run time (optional outputs)
          continue;
        }
        const bool first = slot_of[s.layer] < 0;
        if (first) slot_of[s.layer] = pool.take();
        step.input_slots.push_back(slot_of[s.layer]);
        step.input_accumulate.push_back(!first);
      }
      pool.give(step.dz_slot >= 0 ? step.dz_slot : step.dy_slot);
      plan_->backward.push_back(step);
    }
    plan_->gradient_slots = pool.count;
  }
  // Inference plan (forward order).
  {
    std::vector<int> last_use(count, -1);
    for (int L = 0; L < count; ++L)
      for (const Source& s : sources_[L])
        if (s.kind == Source::Layer) last_use[s.layer] = L;
    SlotPool pool;
    plan_->inference_slot.assign(count, -1);
    plan_->inference_free.assign(count, {});
    for (int L = 0; L < count; ++L) {
      if (heads_[L] == Head::None) plan_->inference_slot[L] = pool.take();
      for (const Source& s : sources_[L])
        if (s.kind == Source::Layer && last_use[s.layer] == L) {
          plan_->inference_free[L].push_back(plan_->inference_slot[s.layer]);
          pool.give(plan_->inference_slot[s.layer]);
        }
    }
    plan_->inference_slots = pool.count;
  }

  // Parameters: PyTorch-default init on the host (Philox, so identical on every device), uploaded.
  std::vector<float> host(parameter_count_, 0.0f);
  for (int L = 0; L < count; ++L) layers_[L].initialize(host, seed, static_cast<cl_uint>(L));
  params_ = DeviceBuffer<float>(ctx_, host, "mlp.parameters");
  grads_ = DeviceBuffer<float>(ctx_, parameter_count_, "mlp.gradients");
  grads_.fill(0.0f);
}

NerfMlp::~NerfMlp() = default;

void NerfMlp::allocate_training() {
  if (!activations_.empty()) return;
  inference_slots_.clear();  // the training activations serve inference from now on
  for (std::size_t L = 0; L < layers_.size(); ++L) {
    // The raw-sigma head writes straight into the caller's buffer (its backward needs no output).
    const bool external = heads_[L] == Head::Sigma;
    activations_.emplace_back(ctx_, external ? 0 : capacity_ * layers_[L].output_width(), "mlp." + names_[L]);
  }
  for (int s = 0; s < plan_->gradient_slots; ++s)
    grad_slots_.emplace_back(ctx_, capacity_ * max_width_, "mlp.grad_slot" + std::to_string(s));
  partial_ = DeviceBuffer<float>(ctx_, bias_partial_size(capacity_, max_width_), "mlp.bias_partial");
}

void NerfMlp::check_io(const DeviceBuffer<float>& pos_enc, const DeviceBuffer<float>& dir_enc, std::size_t n,
                       const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb) const {
  require(n <= capacity_, "NerfMlp: " + std::to_string(n) + " rows exceed the capacity of " +
                              std::to_string(capacity_) + " (evaluate in chunks)");
  auto need = [&](const DeviceBuffer<float>& b, std::size_t count, const char* what) {
    require(b.size() >= count, std::string("NerfMlp: ") + what + " '" + b.name() + "' holds " +
                                   std::to_string(b.size()) + " elements, " + std::to_string(n) + " rows need " +
                                   std::to_string(count));
  };
  need(pos_enc, n * config_.position_dim, "pos_enc");
  if (config_.use_view_dirs) need(dir_enc, n * config_.direction_dim, "dir_enc");
  need(raw_sigma, n, "raw_sigma");
  need(rgb, n * 3, "rgb");
}

// ---------------------------------------------------------------------------------------------
// Forward / backward

void NerfMlp::forward(const DeviceBuffer<float>& pos_enc, const DeviceBuffer<float>& dir_enc, std::size_t n,
                      DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) {
  check_io(pos_enc, dir_enc, n, raw_sigma, rgb);
  allocate_training();
  saved_.clear();
  for (std::size_t L = 0; L < layers_.size(); ++L) {
    std::vector<MatrixRef> inputs;
    for (const Source& s : sources_[L]) {
      if (s.kind == Source::Position)
        inputs.push_back(matrix(pos_enc, config_.position_dim));
      else if (s.kind == Source::Direction)
        inputs.push_back(matrix(dir_enc, config_.direction_dim));
      else
        inputs.push_back(matrix(activations_[s.layer], layers_[s.layer].output_width()));
    }
    const MutableMatrixRef out = heads_[L] == Head::Sigma ? mutable_matrix(raw_sigma, 1)
                                                          : mutable_matrix(activations_[L], layers_[L].output_width());
    saved_.push_back(layers_[L].forward(ctx_, params_, inputs, out, n));
    if (heads_[L] == Head::Rgb) rgb.copy_from(activations_[L], n * 3);
  }
  saved_rows_ = n;
  saved_valid_ = true;
}

void NerfMlp::forward_inference(const DeviceBuffer<float>& pos_enc, const DeviceBuffer<float>& dir_enc, std::size_t n,
                                DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) {
  check_io(pos_enc, dir_enc, n, raw_sigma, rgb);
  const bool reuse_training = !activations_.empty();
  if (!reuse_training && inference_slots_.empty())
    for (int s = 0; s < plan_->inference_slots; ++s)
      inference_slots_.emplace_back(ctx_, capacity_ * max_width_, "mlp.inference_slot" + std::to_string(s));
  saved_valid_ = false;
  auto output_of = [&](std::size_t L) -> DeviceBuffer<float>& {
    return reuse_training ? activations_[L] : inference_slots_[plan_->inference_slot[L]];
  };
  for (std::size_t L = 0; L < layers_.size(); ++L) {
    std::vector<MatrixRef> inputs;
    for (const Source& s : sources_[L]) {
      if (s.kind == Source::Position)
        inputs.push_back(matrix(pos_enc, config_.position_dim));
      else if (s.kind == Source::Direction)
        inputs.push_back(matrix(dir_enc, config_.direction_dim));
      else
        inputs.push_back(matrix(output_of(s.layer), layers_[s.layer].output_width()));
    }
    MutableMatrixRef out;
    if (heads_[L] == Head::Sigma)
      out = mutable_matrix(raw_sigma, 1);
    else if (heads_[L] == Head::Rgb)
      out = mutable_matrix(rgb, 3);
    else
      out = mutable_matrix(output_of(L), layers_[L].output_width());
    layers_[L].forward(ctx_, params_, inputs, out, n);
  }
}

void NerfMlp::backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb, std::size_t n,
                       DeviceBuffer<float>* grad_pos_enc, DeviceBuffer<float>* grad_dir_enc, bool accumulate) {
  require(saved_valid_, "NerfMlp::backward: no saved forward (call forward, not forward_inference, first)");
  require(n == saved_rows_,
          "NerfMlp::backward: " + std::to_string(n) + " rows, but the last forward had " + std::to_string(saved_rows_));
  auto need = [&](const DeviceBuffer<float>& b, std::size_t count, const char* what) {
    require(b.size() >= count, std::string("NerfMlp::backward: ") + what + " '" + b.name() + "' holds " +
                                   std::to_string(b.size()) + " elements, " + std::to_string(count) + " needed");
  };
  need(grad_raw_sigma, n, "grad_raw_sigma");
  need(grad_rgb, 3 * n, "grad_rgb");
  if (grad_pos_enc) need(*grad_pos_enc, n * config_.position_dim, "grad_pos_enc");
  if (grad_dir_enc && config_.use_view_dirs) need(*grad_dir_enc, n * config_.direction_dim, "grad_dir_enc");
  bool pos_written = false, dir_written = false;
  for (const Plan::BackwardStep& step : plan_->backward) {
    const int L = step.layer;
    const Linear& layer = layers_[L];
    const std::size_t out = layer.output_width();
    MatrixRef dy;
    if (heads_[L] == Head::Sigma)
      dy = matrix(grad_raw_sigma, 1);
    else if (heads_[L] == Head::Rgb)
      dy = matrix(grad_rgb, 3);
    else
      dy = matrix(grad_slots_[step.dy_slot], out);
    const MutableMatrixRef dz = step.dz_slot >= 0 ? mutable_matrix(grad_slots_[step.dz_slot], out) : MutableMatrixRef{};
    std::vector<InputGradient> grad_inputs;
    for (std::size_t j = 0; j < sources_[L].size(); ++j) {
      const Source& s = sources_[L][j];
      InputGradient g;
      if (s.kind == Source::Layer) {
        g.target = mutable_matrix(grad_slots_[step.input_slots[j]], layers_[s.layer].output_width());
        g.accumulate = step.input_accumulate[j];
      } else if (s.kind == Source::Position && grad_pos_enc) {
        g.target = mutable_matrix(*grad_pos_enc, config_.position_dim);
        g.accumulate = pos_written;
        pos_written = true;
      } else if (s.kind == Source::Direction && grad_dir_enc) {
        g.target = mutable_matrix(*grad_dir_enc, config_.direction_dim);
        g.accumulate = dir_written;
        dir_written = true;
      }
      grad_inputs.push_back(g);
    }
    layer.backward(ctx_, params_, grads_, saved_[L], dy, dz, grad_inputs, partial_, accumulate);
  }
}

// ---------------------------------------------------------------------------------------------
// Shapes, FLOPs, parameters

std::vector<GemmShape> NerfMlp::forward_gemm_calls(std::size_t rows) const {
  std::vector<GemmShape> calls;
  for (const Linear& layer : layers_)
    for (const GemmShape& s : layer.forward_gemm_shapes(rows)) calls.push_back(s);
  return calls;
}

std::vector<GemmShape> NerfMlp::backward_gemm_calls(std::size_t rows) const {
  std::vector<GemmShape> calls;
  for (const Plan::BackwardStep& step : plan_->backward) {
    std::vector<bool> wanted;
    for (const Source& s : sources_[step.layer]) wanted.push_back(s.kind == Source::Layer);
    for (const GemmShape& s : layers_[step.layer].backward_gemm_shapes(rows, wanted)) calls.push_back(s);
  }
  return calls;
}

std::vector<GemmShape> NerfMlp::gemm_shapes(std::size_t rows) const {
  std::vector<GemmShape> all = forward_gemm_calls(rows);
  for (const GemmShape& s : backward_gemm_calls(rows)) all.push_back(s);
  std::vector<GemmShape> unique;
  for (const GemmShape& s : all)
    if (std::find(unique.begin(), unique.end(), s) == unique.end()) unique.push_back(s);
  return unique;
}

double NerfMlp::flops_per_sample_forward() const {
  double flops = 0.0;
  for (const Linear& layer : layers_) flops += layer.forward_flops_per_row();
  return flops;
}

double NerfMlp::flops_per_sample_backward() const {
  double flops = 0.0;
  for (std::size_t L = 0; L < layers_.size(); ++L) {
    flops += layers_[L].forward_flops_per_row();  // dW
    for (std::size_t j = 0; j < sources_[L].size(); ++j)
      if (sources_[L][j].kind == Source::Layer)
        flops += 2.0 * double(layers_[L].output_width()) * double(layers_[L].input_widths()[j]);  // dX
  }
  return flops;
}

std::vector<float> NerfMlp::download_parameters() const { return params_.download(); }

void NerfMlp::upload_parameters(const std::vector<float>& values) {
  require(values.size() == parameter_count_, "NerfMlp::upload_parameters: " + std::to_string(values.size()) +
                                                 " values for a network of " + std::to_string(parameter_count_) +
                                                 " parameters");
  params_.upload(values);
}

void NerfMlp::upload_parameters(const MlpConfig& saved_config, const std::vector<float>& values) {
  const std::string diff = saved_config.difference(config_);
  require(diff.empty(), "NerfMlp: checkpoint network does not match this network (saved vs current: " + diff + ")");
  upload_parameters(values);
}

std::size_t NerfMlp::activation_bytes() const {
  std::size_t bytes = partial_.bytes();
  for (const auto& b : activations_) bytes += b.bytes();
  for (const auto& b : grad_slots_) bytes += b.bytes();
  for (const auto& b : inference_slots_) bytes += b.bytes();
  return bytes;
}

}  // namespace nerfcl
