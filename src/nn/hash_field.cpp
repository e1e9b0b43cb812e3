// HashField: box mapping -> hash encoding -> density MLP -> [density outputs | SH(d)] -> colour MLP,
// the backward pass through the same chain, and Adam with per-range weight decay.
#include "nerfcl/nn/hash_field.h"

#include <algorithm>
#include <cmath>

#include "nerfcl/nn/encode_sh.h"
#include "nerfcl/nn/matrix.h"

namespace nerfcl {

namespace {
constexpr const char* kFieldKernels = "nn/hash_field.cl";

template <typename T>
void read_key(const nlohmann::json& value, const std::string& key, T& field) {
  try {
    field = value.get<T>();
  } catch (const nlohmann::json::exception& e) {
    throw Error("HashFieldConfig: bad value for '" + key + "': " + value.dump() + " (" + e.what() + ")");
  }
}
}  // namespace

// ---------------------------------------------------------------------------------------------
// HashFieldConfig

void HashFieldConfig::validate() const {
  grid.validate();
  const std::string owner = "HashFieldConfig: ";
  require(density_hidden_layers >= 0 && density_hidden_layers <= 8,
          owner + "density_hidden_layers must lie in [0, 8] (got " + std::to_string(density_hidden_layers) + ")");
  require(density_hidden_width >= 1, owner + "density_hidden_width must be positive");
  require(density_outputs >= 1, owner + "density_outputs must be positive (output 0 is the raw density)");
  require(sh_degree >= 1 && sh_degree <= kMaxShDegree,
          owner + "sh_degree must lie in [1, 4] (got " + std::to_string(sh_degree) + ")");
  require(color_hidden_layers >= 0 && color_hidden_layers <= 8,
          owner + "color_hidden_layers must lie in [0, 8] (got " + std::to_string(color_hidden_layers) + ")");
  require(color_hidden_width >= 1, owner + "color_hidden_width must be positive");
  require(std::isfinite(outside_raw_sigma), owner + "outside_raw_sigma must be finite");
  adam.validate();
  schedule.validate();
}

nlohmann::json HashFieldConfig::to_json() const {
  return {{"grid", grid.to_json()},
          {"density_hidden_layers", density_hidden_layers},
          {"density_hidden_width", density_hidden_width},
          {"density_outputs", density_outputs},
          {"sh_degree", sh_degree},
          {"color_hidden_layers", color_hidden_layers},
          {"color_hidden_width", color_hidden_width},
          {"outside_raw_sigma", outside_raw_sigma},
          {"sparse_table_update", sparse_table_update},
          {"adam", adam.to_json()},
          {"schedule", schedule.to_json()}};
}

HashFieldConfig HashFieldConfig::from_json(const nlohmann::json& json) {
  require(json.is_object(), "HashFieldConfig: expected a JSON object, got " + json.dump());
  HashFieldConfig c;
  for (const auto& [key, value] : json.items()) {
    if (key == "grid")
      c.grid = HashGridEncoding::from_json(value);
    else if (key == "density_hidden_layers")
      read_key(value, key, c.density_hidden_layers);
    else if (key == "density_hidden_width")
      read_key(value, key, c.density_hidden_width);
    else if (key == "density_outputs")
      read_key(value, key, c.density_outputs);
    else if (key == "sh_degree")
      read_key(value, key, c.sh_degree);
    else if (key == "color_hidden_layers")
      read_key(value, key, c.color_hidden_layers);
    else if (key == "color_hidden_width")
      read_key(value, key, c.color_hidden_width);
    else if (key == "outside_raw_sigma")
      read_key(value, key, c.outside_raw_sigma);
    else if (key == "sparse_table_update")
      read_key(value, key, c.sparse_table_update);
    else if (key == "adam")
      c.adam = AdamConfig::from_json(value);
    else if (key == "schedule")
      c.schedule = LearningRateSchedule::from_json(value);
    else
      throw Error("HashFieldConfig: unknown key '" + key + "'");
  }
  c.validate();
  return c;
}

// ---------------------------------------------------------------------------------------------
// Buffers

struct HashField::Buffers {
  DeviceBuffer<float> unit;                         // [n*3] points in the unit cube
  DeviceBuffer<float> mask;                         // [n] 1 inside the box, 0 outside, NaN for NaN points
  DeviceBuffer<float> features;                     // [n, L·F] hash encoding
  std::vector<DeviceBuffer<float>> density_hidden;  // per hidden layer [n, density_hidden_width]
  DeviceBuffer<float> density_out;                  // [n, density_outputs]
  DeviceBuffer<float> sh;                           // [n, sh_degree²] (training only)
  std::vector<DeviceBuffer<float>> color_hidden;    // per hidden layer [n, color_hidden_width] (training only)
  DeviceBuffer<float> rgb;                          // [n, 3] after the sigmoid (training only)

  Buffers(Context& ctx, const HashFieldConfig& c, std::size_t rows, bool with_color, const std::string& prefix)
      : unit(ctx, rows * 3, prefix + ".unit"),
        mask(ctx, rows, prefix + ".mask"),
        features(ctx, rows * c.grid.output_dim(), prefix + ".features"),
        density_out(ctx, rows * std::size_t(c.density_outputs), prefix + ".density_out") {
    for (int k = 0; k < c.density_hidden_layers; ++k)
      density_hidden.emplace_back(ctx, rows * std::size_t(c.density_hidden_width),
                                  prefix + ".density_hidden" + std::to_string(k));
    if (!with_color) return;
    sh = DeviceBuffer<float>(ctx, rows * sh_output_dim(c.sh_degree), prefix + ".sh");
    for (int k = 0; k < c.color_hidden_layers; ++k)
      color_hidden.emplace_back(ctx, rows * std::size_t(c.color_hidden_width),
                                prefix + ".color_hidden" + std::to_string(k));
    rgb = DeviceBuffer<float>(ctx, rows * 3, prefix + ".rgb");
  }
};

struct HashField::GradBuffers {
  DeviceBuffer<float> rgb_z;        // [n, 3] dL/d(pre-sigmoid)
  DeviceBuffer<float> slots[2];     // [n, max hidden width]: hidden-layer gradients, ping-pong by layer parity
  DeviceBuffer<float> density_out;  // [n, density_outputs] dL/d(density MLP outputs)
  DeviceBuffer<float> features;     // [n, L·F] dL/d(encoding)
  DeviceBuffer<float> partial;      // bias-gradient partial sums

  GradBuffers(Context& ctx, const HashFieldConfig& c, std::size_t rows) {
    const std::size_t width =
        std::size_t(std::max({c.density_hidden_width, c.color_hidden_width, c.density_outputs, 3}));
    rgb_z = DeviceBuffer<float>(ctx, rows * 3, "hash.grad_rgb_z");
    slots[0] = DeviceBuffer<float>(ctx, rows * width, "hash.grad_slot0");
    slots[1] = DeviceBuffer<float>(ctx, rows * width, "hash.grad_slot1");
    density_out = DeviceBuffer<float>(ctx, rows * std::size_t(c.density_outputs), "hash.grad_density_out");
    features = DeviceBuffer<float>(ctx, rows * c.grid.output_dim(), "hash.grad_features");
    partial = DeviceBuffer<float>(ctx, bias_partial_size(rows, width), "hash.bias_partial");
  }
};

// ---------------------------------------------------------------------------------------------
// HashField

HashField::HashField(Context& ctx, const HashFieldConfig& config, const std::array<float, 3>& box_lo,
                     const std::array<float, 3>& box_hi, std::size_t capacity, cl_uint seed, HashGridAtomics atomics)
    : ctx_(ctx), config_(config), box_lo_(box_lo), box_hi_(box_hi), capacity_(capacity) {
  config_.validate();
  for (int a = 0; a < 3; ++a)
    require(std::isfinite(box_lo[a]) && std::isfinite(box_hi[a]) && box_lo[a] < box_hi[a],
            "HashField: the box needs finite lo < hi on every axis (axis " + std::to_string(a) + ": " +
                std::to_string(box_lo[a]) + " .. " + std::to_string(box_hi[a]) + ")");
  require(capacity_ >= 1, "HashField: capacity must be at least one sample");
  grid_ = std::make_unique<HashGrid>(ctx, config_.grid, atomics);

  std::size_t offset = config_.grid.parameter_count();
  const std::size_t d_width = std::size_t(config_.density_hidden_width), d_out = std::size_t(config_.density_outputs);
  const std::size_t c_width = std::size_t(config_.color_hidden_width);
  std::size_t in = config_.grid.output_dim();
  for (int k = 0; k <= config_.density_hidden_layers; ++k) {
    const bool last = k == config_.density_hidden_layers;
    density_layers_.emplace_back(std::vector<std::size_t>{in}, last ? d_out : d_width,
                                 last ? Activation::None : Activation::ReLU, offset);
    offset += density_layers_.back().parameter_count();
    in = density_layers_.back().output_width();
  }
  std::vector<std::size_t> blocks = {d_out, sh_output_dim(config_.sh_degree)};
  for (int k = 0; k <= config_.color_hidden_layers; ++k) {
    const bool last = k == config_.color_hidden_layers;
    color_layers_.emplace_back(blocks, last ? 3 : c_width, last ? Activation::Sigmoid : Activation::ReLU, offset);
    offset += color_layers_.back().parameter_count();
    blocks = {color_layers_.back().output_width()};
  }
  parameter_count_ = offset;

  std::vector<float> host(parameter_count_, 0.0f);
  HashGrid::initialize(config_.grid, host, 0, seed, kHashTableInitLayer);
  cl_uint layer_id = 0;
  for (const Linear& layer : density_layers_) layer.initialize(host, seed, layer_id++);
  for (const Linear& layer : color_layers_) layer.initialize(host, seed, layer_id++);
  params_ = DeviceBuffer<float>(ctx, host, "hash.parameters");
  grads_ = DeviceBuffer<float>(ctx, parameter_count_, "hash.gradients");
  grads_.fill(0.0f);

  // Weight decay on the weight matrices only (Instant-NGP regularises network weights, not the
  // table); biases and the table get plain Adam.
  adam_ = std::make_unique<Adam>(ctx, parameter_count_, config_.adam);
  const float eps = config_.adam.epsilon, wd = config_.adam.weight_decay;
  // The table is Adam's own group, or stepped by the sparse update beside it (nn/hash_adam.h).
  std::vector<AdamParameterGroup> groups;
  if (config_.sparse_table_update)
    table_adam_ = std::make_unique<HashTableAdam>(ctx, *grid_);
  else
    groups.push_back({0, config_.grid.parameter_count(), 1.0f, eps, 0.0f, "hash table"});
  for (const std::vector<Linear>* mlp : {&density_layers_, &color_layers_})
    for (std::size_t l = 0; l < mlp->size(); ++l) {
      const Linear& layer = (*mlp)[l];
      const std::string name =
          std::string(mlp == &density_layers_ ? "density" : "colour") + " MLP layer " + std::to_string(l);
      groups.push_back(
          {layer.weight_offset(), layer.output_width() * layer.input_width(), 1.0f, eps, wd, name + " weights"});
      groups.push_back({layer.bias_offset(), layer.output_width(), 1.0f, eps, 0.0f, name + " biases"});
    }
  adam_->set_groups(std::move(groups));

  train_ = std::make_unique<Buffers>(ctx, config_, capacity_, true, "hash.train");
}

HashField::~HashField() = default;

void HashField::normalize(const DeviceBuffer<float>& points, std::size_t n, Buffers& b) {
  require(n <= capacity_, "HashField: " + std::to_string(n) + " samples exceed its capacity of " +
                              std::to_string(capacity_) + " (evaluate in chunks)");
  require(points.size() >= n * 3, "HashField: points '" + points.name() + "' hold " + std::to_string(points.size()) +
                                      " values, " + std::to_string(n) + " samples need " + std::to_string(n * 3));
  if (n == 0) return;
  // Computed in double and rounded once, so inv·(hi - lo) is as close to 1 as float allows.
  float inv[3];
  for (int a = 0; a < 3; ++a) inv[a] = static_cast<float>(1.0 / (double(box_hi_[a]) - double(box_lo_[a])));
  ctx_.run(ctx_.kernel(kFieldKernels, "hash_field_normalize"), {n, ctx_.default_local_size()}, points,
           static_cast<cl_uint>(n), box_lo_[0], box_lo_[1], box_lo_[2], inv[0], inv[1], inv[2], b.unit, b.mask);
}

void HashField::density_forward(std::size_t n, Buffers& b, std::vector<Linear::ForwardContext>* saved) {
  const std::size_t features = config_.grid.output_dim();
  grid_->forward(b.unit, n, params_, 0, b.features, features, 0);
  if (saved) saved->clear();
  MatrixRef input = matrix(b.features, features);
  for (std::size_t k = 0; k < density_layers_.size(); ++k) {
    const Linear& layer = density_layers_[k];
    const bool last = k + 1 == density_layers_.size();
    MutableMatrixRef output = last ? mutable_matrix(b.density_out, layer.output_width())
                                   : mutable_matrix(b.density_hidden[k], layer.output_width());
    Linear::ForwardContext context = layer.forward(ctx_, params_, {input}, output, n);
    if (saved) saved->push_back(std::move(context));
    input = output;
  }
}

void HashField::write_raw_sigma(std::size_t n, const Buffers& b, DeviceBuffer<float>& raw_sigma) {
  require(raw_sigma.size() >= n, "HashField: raw_sigma '" + raw_sigma.name() + "' holds " +
                                     std::to_string(raw_sigma.size()) + " values, " + std::to_string(n) + " needed");
  if (n == 0) return;
  ctx_.run(ctx_.kernel(kFieldKernels, "hash_field_raw_sigma"), {n, ctx_.default_local_size()}, b.density_out,
           static_cast<cl_uint>(config_.density_outputs), b.mask, config_.outside_raw_sigma, static_cast<cl_uint>(n),
           raw_sigma);
}

void HashField::forward(const DeviceBuffer<float>& points, const DeviceBuffer<float>& view_dirs, std::size_t n,
                        DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) {
  saved_valid_ = false;
  require(view_dirs.size() >= n * 3 && rgb.size() >= n * 3, "HashField: view_dirs '" + view_dirs.name() +
                                                                "' and rgb '" + rgb.name() + "' need " +
                                                                std::to_string(n * 3) + " values each");
  Buffers& b = *train_;
  normalize(points, n, b);
  density_forward(n, b, &saved_density_);
  const std::size_t sh_dim = sh_output_dim(config_.sh_degree);
  encode_sh(ctx_, config_.sh_degree, view_dirs, n, b.sh, sh_dim, 0);
  saved_color_.clear();
  std::vector<MatrixRef> inputs = {matrix(b.density_out, std::size_t(config_.density_outputs)), matrix(b.sh, sh_dim)};
  for (std::size_t k = 0; k < color_layers_.size(); ++k) {
    const Linear& layer = color_layers_[k];
    const bool last = k + 1 == color_layers_.size();
    MutableMatrixRef output = last ? mutable_matrix(b.rgb, 3) : mutable_matrix(b.color_hidden[k], layer.output_width());
    saved_color_.push_back(layer.forward(ctx_, params_, inputs, output, n));
    inputs = {output};
  }
  write_raw_sigma(n, b, raw_sigma);
  rgb.copy_from(b.rgb, n * 3);
  saved_rows_ = n;
  saved_valid_ = true;
}

void HashField::backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb,
                         std::size_t n) {
  require(saved_valid_, "HashField::backward: no forward to differentiate (forward must come first)");
  require(n == saved_rows_, "HashField::backward: " + std::to_string(n) + " samples, the last forward had " +
                                std::to_string(saved_rows_));
  require(grad_raw_sigma.size() >= n && grad_rgb.size() >= n * 3,
          "HashField::backward: '" + grad_raw_sigma.name() + "' needs " + std::to_string(n) + " and '" +
              grad_rgb.name() + "' " + std::to_string(n * 3) + " values");
  if (!grad_) grad_ = std::make_unique<GradBuffers>(ctx_, config_, capacity_);
  GradBuffers& g = *grad_;
  const std::size_t d_out = std::size_t(config_.density_outputs);

  // Colour MLP, top down. Hidden layer k's output gradient lives in slot k % 2; each layer turns its
  // dY into dZ in place and writes dX into the other slot, or, at layer 0, into dL/d(density outputs)
  // (the SH block needs no gradient).
  MatrixRef dy = matrix(grad_rgb, 3);
  for (std::size_t k = color_layers_.size(); k-- > 0;) {
    const Linear& layer = color_layers_[k];
    const bool last = k + 1 == color_layers_.size();
    const MutableMatrixRef dz =
        last ? mutable_matrix(g.rgb_z, 3) : mutable_matrix(g.slots[k % 2], layer.output_width());
    std::vector<InputGradient> grad_inputs;
    if (k > 0)
      grad_inputs = {{mutable_matrix(g.slots[(k - 1) % 2], layer.input_width()), false}};
    else
      grad_inputs = {{mutable_matrix(g.density_out, d_out), false}, {MutableMatrixRef{}, false}};
    layer.backward(ctx_, params_, grads_, saved_color_[k], dy, dz, grad_inputs, g.partial);
    dy = grad_inputs[0].target;
  }
  // The raw density's own gradient joins the colour MLP's at density output 0.
  if (n > 0)
    ctx_.run(ctx_.kernel(kFieldKernels, "hash_field_density_grad"), {n, ctx_.default_local_size()}, grad_raw_sigma,
             train_->mask, static_cast<cl_uint>(n), g.density_out, static_cast<cl_uint>(d_out));
  // Density MLP, top down (the top layer has no activation: dZ = dY).
  dy = matrix(g.density_out, d_out);
  for (std::size_t k = density_layers_.size(); k-- > 0;) {
    const Linear& layer = density_layers_[k];
    const bool last = k + 1 == density_layers_.size();
    const MutableMatrixRef dz =
        last ? mutable_matrix(g.density_out, d_out) : mutable_matrix(g.slots[k % 2], layer.output_width());
    const MutableMatrixRef dx = k > 0 ? mutable_matrix(g.slots[(k - 1) % 2], layer.input_width())
                                      : mutable_matrix(g.features, layer.input_width());
    layer.backward(ctx_, params_, grads_, saved_density_[k], dy, dz, {{dx, false}}, g.partial);
    dy = dx;
  }
  if (table_adam_)
    grid_->backward_sparse(train_->unit, n, g.features, config_.grid.output_dim(), 0, *table_adam_);
  else
    grid_->backward(train_->unit, n, g.features, config_.grid.output_dim(), 0, grads_, 0);
}

void HashField::density(const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw_sigma) {
  if (!inference_) inference_ = std::make_unique<Buffers>(ctx_, config_, capacity_, false, "hash.inference");
  normalize(points, n, *inference_);
  density_forward(n, *inference_, nullptr);
  write_raw_sigma(n, *inference_, raw_sigma);
}

GradientArrays HashField::gradient_arrays() {
  GradientArrays arrays;
  arrays.floats.push_back({&grads_, table_parameter_count(), mlp_parameter_count()});
  arrays.fixed.push_back(&grid_->accumulator());
  arrays.flags.push_back(&grid_->non_finite_flag());
  return arrays;
}

void HashField::gradients_summed() {
  if (table_adam_)
    table_adam_->drop_lists();  // the sums are every rank's; this rank's lists name only its own entries
  else
    grid_->convert_accumulated(grads_, 0);
}

void HashField::optimizer_step(std::uint64_t step) {
  const float lr = config_.schedule.at(step);
  adam_->step(params_, grads_, lr);
  if (table_adam_) table_adam_->step(*grid_, params_, 0, *adam_, lr);
}

std::string HashField::non_finite_parameters() const {
  std::optional<AdamNonFinite> flagged = table_adam_ ? table_adam_->non_finite() : std::nullopt;
  if (!flagged) flagged = adam_->non_finite();
  return flagged ? flagged->describe() : "";
}

std::map<std::string, std::vector<float>> HashField::state(bool with_optimizer) const {
  const std::size_t table = table_parameter_count();
  std::map<std::string, std::vector<float>> arrays;
  const std::vector<float> all = params_.download();
  arrays["hash.table"].assign(all.begin(), all.begin() + table);
  arrays["hash.mlp"].assign(all.begin() + table, all.end());
  if (with_optimizer) {
    const std::vector<float> moments = adam_->download_state();  // [m (P), v (P)]
    const auto m = moments.begin(), v = moments.begin() + parameter_count_;
    arrays["hash.table.adam_m"].assign(m, m + table);
    arrays["hash.mlp.adam_m"].assign(m + table, v);
    arrays["hash.table.adam_v"].assign(v, v + table);
    arrays["hash.mlp.adam_v"].assign(v + table, moments.end());
  }
  return arrays;
}

std::map<std::string, std::uint64_t> HashField::optimizer_steps() const { return {{"hash.adam", adam_->steps()}}; }

void HashField::load_state(const std::map<std::string, std::vector<float>>& arrays,
                           const std::map<std::string, std::uint64_t>& steps, bool with_optimizer) {
  auto get = [&](const std::string& name, std::size_t size) -> const std::vector<float>& {
    const auto it = arrays.find(name);
    require(it != arrays.end(), "hash field state has no '" + name + "'");
    require(it->second.size() == size, "hash field state '" + name + "' has " + std::to_string(it->second.size()) +
                                           " values, the configured field " + std::to_string(size) +
                                           " (was it saved with another grid or MLP shape?)");
    return it->second;
  };
  const std::size_t table = table_parameter_count(), mlp = mlp_parameter_count();
  std::vector<float> all = get("hash.table", table);
  const std::vector<float>& mlp_values = get("hash.mlp", mlp);
  all.insert(all.end(), mlp_values.begin(), mlp_values.end());
  std::vector<float> moments;
  std::uint64_t adam_steps = 0;
  if (with_optimizer) {
    for (const char* moment : {"adam_m", "adam_v"}) {
      const std::vector<float>& t = get(std::string("hash.table.") + moment, table);
      const std::vector<float>& w = get(std::string("hash.mlp.") + moment, mlp);
      moments.insert(moments.end(), t.begin(), t.end());
      moments.insert(moments.end(), w.begin(), w.end());
    }
    const auto it = steps.find("hash.adam");
    require(it != steps.end(), "hash field state has no optimizer step count 'hash.adam'");
    adam_steps = it->second;
  }
  // Everything checked: now change the field.
  params_.upload(all);
  if (with_optimizer) adam_->upload_state(moments, adam_steps);
  if (table_adam_) {
    if (table_adam_->pending()) table_adam_->discard(*grid_);  // a backward of the weights replaced
    if (with_optimizer) table_adam_->clear_non_finite();
  }
  saved_valid_ = false;
}

double HashField::mlp_flops_per_sample_forward() const {
  double flops = 0.0;
  for (const std::vector<Linear>* mlp : {&density_layers_, &color_layers_})
    for (const Linear& layer : *mlp) flops += layer.forward_flops_per_row();
  return flops;
}

double HashField::mlp_flops_per_sample_backward() const {
  // dW = dZ^T X for every layer; dX = dZ W for every layer except the SH block of colour layer 0.
  double flops = 0.0;
  for (const std::vector<Linear>* mlp : {&density_layers_, &color_layers_})
    for (const Linear& layer : *mlp) flops += 2.0 * layer.forward_flops_per_row();
  flops -= 2.0 * double(color_layers_.front().output_width()) * double(sh_output_dim(config_.sh_degree));
  return flops;
}

namespace {
// Forward (or backward, with dX of every input but skipped_dx columns of the first layer) of an MLP.
FieldWork mlp_work(const std::vector<Linear>& layers, bool backward, std::size_t first_layer_dx) {
  FieldWork work;
  for (std::size_t l = 0; l < layers.size(); ++l) {
    const Linear& layer = layers[l];
    const std::size_t dx = l == 0 ? first_layer_dx : layer.input_width();
    work.flops += backward ? layer.forward_flops_per_row() * (1.0 + double(dx) / double(layer.input_width()))
                           : layer.forward_flops_per_row();
    work.bytes += backward ? layer.backward_bytes_per_row(dx) : layer.forward_bytes_per_row();
  }
  return work;
}
}  // namespace

FieldWork HashField::density_work() const {
  // Normalise the points (12 B in, 12 B out), the table lookups (8 corners × L levels, trilinear weights
  // and F multiply-adds each), the density MLP, and the raw density written out.
  const double corners = 8.0 * config_.grid.levels;
  const FieldWork mlp = mlp_work(density_layers_, false, 0);
  return {corners * (2.0 * config_.grid.features_per_level + 6.0) + mlp.flops,
          24.0 + grid_->forward_bytes_per_sample() + mlp.bytes + 4.0};
}

FieldWork HashField::forward_work() const {
  // density_work plus the SH encoding (direction in, degree² values out, ~3 flops each) and the colour
  // MLP; rgb written out.
  const double sh = double(sh_output_dim(config_.sh_degree));
  const FieldWork density = density_work(), color = mlp_work(color_layers_, false, 0);
  return {density.flops + 3.0 * sh + color.flops, density.bytes + 12.0 + 4.0 * sh + color.bytes + 12.0};
}

FieldWork HashField::backward_work() const {
  // Both MLPs backwards (dX everywhere but the SH block of colour layer 0), then the table's gradient:
  // 8 corners × L levels × F fixed-point atomic adds, and its conversion to floats (per table entry,
  // amortised over the batch elsewhere: not counted here).
  const FieldWork density = mlp_work(density_layers_, true, density_layers_.front().input_width());
  const FieldWork color = mlp_work(color_layers_, true, static_cast<std::size_t>(config_.density_outputs));
  return {density.flops + color.flops + 8.0 * config_.grid.levels * 2.0 * config_.grid.features_per_level,
          density.bytes + color.bytes + grid_->backward_bytes_per_sample()};
}

}  // namespace nerfcl
