// HashField: Instant-NGP's NeRF model behind RadianceField. Points are mapped into [0, 1]^3 by the
// scene box, hash-encoded, and fed to a small density MLP whose first output is the raw density;
// its outputs and the spherical harmonics of the view direction feed a small colour MLP. One Adam
// over a flat arena [hash table | MLP parameters], without weight decay on the table and biases.
#pragma once

#include <array>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nerfcl/nn/adam.h"
#include "nerfcl/nn/field.h"
#include "nerfcl/nn/hash_adam.h"
#include "nerfcl/nn/hash_grid.h"
#include "nerfcl/nn/linear.h"

namespace nerfcl {

// Defaults are Instant-NGP's NeRF configuration (configs/nerf/base.json) except the finest grid
// resolution, which suits the 100×100 scenes. How to set finest_resolution from the scene: N_max is
// the number of grid cells across the box at the finest level, so take about 2-5 cells per pixel of
// the box's image footprint: Instant-NGP uses 2048 for the 800-pixel synthetic scenes (box [-1.5, 1.5]^3
// in Blender units), and 512 is ample for 100-pixel images (the default preset uses 256, Instant-NGP's 2.56
// cells per pixel: measured better on the held-out lego views, docs/studies.md). The per-level scale follows,
// b = exp((ln N_max - ln N_min) / (L - 1)) (1.26 for 16 -> 512 over 16 levels; 1.38 for 16 -> 2048).
// The schedule decays smoothly (Instant-NGP: constant for 20k steps, then x0.33 every 10k).
struct HashFieldConfig {
  HashGridEncoding grid;             // L = 16, T = 19, F = 2, N_min = 16, N_max = 512
  int density_hidden_layers = 1;     // hidden layers of the density MLP (ReLU)
  int density_hidden_width = 64;     // their width
  int density_outputs = 16;          // density MLP outputs: [raw sigma, 15 geometry features], all fed to colour
  int sh_degree = 4;                 // spherical-harmonics bands of the view direction (degree² = 16 values)
  int color_hidden_layers = 2;       // hidden layers of the colour MLP (ReLU)
  int color_hidden_width = 64;       // their width
  float outside_raw_sigma = -20.0f;  // raw density of points outside the box (softplus(-20) = 2e-9)
  bool sparse_table_update = false;  // Adam steps only the table entries the step's gradient touched (lazy Adam,
                                     // nn/hash_adam.h); false: every entry every step, as Instant-NGP
  AdamConfig adam{0.9f, 0.99f, 1e-15f, 1e-6f};            // weight_decay applies to the MLP weight matrices only
  LearningRateSchedule schedule{1e-2f, 0.1f, 100000.0f};  // lr = 1e-2 · 0.1^(step / 1e5)

  void validate() const;  // throws Error naming the bad field
  nlohmann::json to_json() const;
  static HashFieldConfig from_json(const nlohmann::json& json);  // missing keys keep defaults; unknown keys throw
  bool operator==(const HashFieldConfig& o) const { return to_json() == o.to_json(); }
};

// Parameter arena (parameters() / gradients()), in order:
//   [0, table_parameter_count())                    hash table, HashGridEncoding layout
//   density layers d_0 .. d_H:   d_0: L·F -> width (ReLU), hidden: width -> width (ReLU),
//                                d_H: width -> density_outputs (none); H = density_hidden_layers
//   colour layers  c_0 .. c_K:   c_0: [density_outputs | SH] -> width (ReLU), hidden: width -> width
//                                (ReLU), c_K: width -> 3 (sigmoid); K = color_hidden_layers
// each layer [W [out, in] row-major, b [out]] (Linear). With 0 hidden layers an MLP is one layer.
// Initialisation from Philox (seed, NERFCL_STREAM_INIT): layer k (density then colour order) with
// counter (k, i, 0, 0) as PyTorch's nn.Linear; the table U[-1e-4, 1e-4) with kHashTableInitLayer.
// raw_sigma = density output 0 inside the box, outside_raw_sigma outside (NaN for NaN points).
class HashField : public RadianceField {
 public:
  static constexpr cl_uint kHashTableInitLayer = 1u << 16;

  // box_lo < box_hi per axis: the scene's bounding box in world units, mapped onto [0, 1]^3.
  // capacity: most samples one forward / density call takes.
  HashField(Context& ctx, const HashFieldConfig& config, const std::array<float, 3>& box_lo,
            const std::array<float, 3>& box_hi, std::size_t capacity, cl_uint seed,
            HashGridAtomics atomics = HashGridAtomics::Auto);
  ~HashField() override;

  std::string type() const override { return "hash"; }
  std::size_t capacity() const override { return capacity_; }
  std::size_t parameter_count() const override { return parameter_count_; }
  void forward(const DeviceBuffer<float>& points, const DeviceBuffer<float>& view_dirs, std::size_t n,
               DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb) override;
  void backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb, std::size_t n) override;
  // Uses its own buffers: it leaves the last forward's saved values intact.
  void density(const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw_sigma) override;
  FieldWork forward_work() const override;
  FieldWork backward_work() const override;
  FieldWork density_work() const override;
  // The MLP part of the arena as floats; the table as the grid's fixed-point sums and flag, converted
  // to floats again by gradients_summed().
  GradientArrays gradient_arrays() override;
  void gradients_summed() override;
  void optimizer_step(std::uint64_t step) override;
  // Adam groups: "hash table", "density MLP layer k weights|biases", "colour MLP layer k weights|biases".
  std::string non_finite_parameters() const override;
  // "hash.table", "hash.mlp"; with_optimizer adds "hash.table.adam_m", "hash.table.adam_v",
  // "hash.mlp.adam_m", "hash.mlp.adam_v". optimizer_steps(): {"hash.adam": steps}.
  std::map<std::string, std::vector<float>> state(bool with_optimizer) const override;
  std::map<std::string, std::uint64_t> optimizer_steps() const override;
  void load_state(const std::map<std::string, std::vector<float>>& arrays,
                  const std::map<std::string, std::uint64_t>& optimizer_steps, bool with_optimizer) override;

  const HashFieldConfig& config() const { return config_; }
  const std::array<float, 3>& box_lo() const { return box_lo_; }
  const std::array<float, 3>& box_hi() const { return box_hi_; }
  HashGrid& grid() { return *grid_; }
  DeviceBuffer<float>& parameters() { return params_; }
  DeviceBuffer<float>& gradients() { return grads_; }
  std::size_t table_parameter_count() const { return config_.grid.parameter_count(); }
  std::size_t mlp_parameter_count() const { return parameter_count_ - table_parameter_count(); }
  const std::vector<Linear>& density_layers() const { return density_layers_; }
  const std::vector<Linear>& color_layers() const { return color_layers_; }
  float learning_rate(std::uint64_t step) const { return config_.schedule.at(step); }

  // GEMM FLOPs per sample (2 per multiply-add) of one forward and of one backward (dW of every
  // layer, dX where needed), and device bytes per sample of the encoding.
  double mlp_flops_per_sample_forward() const;
  double mlp_flops_per_sample_backward() const;

 private:
  struct Buffers;      // forward values of one pass (training, or density())
  struct GradBuffers;  // backward scratch
  Context& ctx_;
  HashFieldConfig config_;
  std::array<float, 3> box_lo_, box_hi_;
  std::size_t capacity_;
  std::size_t parameter_count_ = 0;
  std::unique_ptr<HashGrid> grid_;
  std::vector<Linear> density_layers_, color_layers_;
  DeviceBuffer<float> params_, grads_;
  std::unique_ptr<Adam> adam_;
  std::unique_ptr<HashTableAdam> table_adam_;  // the table's update when sparse_table_update
  std::unique_ptr<Buffers> train_, inference_;
  std::unique_ptr<GradBuffers> grad_;
  std::vector<Linear::ForwardContext> saved_density_, saved_color_;
  std::size_t saved_rows_ = 0;
  bool saved_valid_ = false;

  void normalize(const DeviceBuffer<float>& points, std::size_t n, Buffers& b);
  void density_forward(std::size_t n, Buffers& b, std::vector<Linear::ForwardContext>* saved);
  void write_raw_sigma(std::size_t n, const Buffers& b, DeviceBuffer<float>& raw_sigma);
};

}  // namespace nerfcl
