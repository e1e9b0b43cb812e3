// The NeRF MLP (Mildenhall et al. 2020, bmild/nerf's init_nerf_model): a ReLU trunk over gamma(x)
// with skip connections, a raw density head, and a view-dependent colour branch over gamma(d).
// Parameters and gradients are two flat device arenas; activations are allocated once for a row
// capacity and reused.
#pragma once

#include <cstddef>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nerfcl/nn/linear.h"

namespace nerfcl {

struct MlpConfig {
  int depth = 8;                 // trunk layers (width each, ReLU)
  int width = 256;               // trunk width
  std::vector<int> skips = {4};  // after trunk layer i, the next layer takes [gamma(x), h_i] (bmild order)
  bool use_view_dirs = true;     // colour branch over gamma(d); false: both heads read the trunk (Tiny NeRF)
  int view_width = 128;          // width of the view branch layer (ReLU)
  int position_dim = 63;         // width of gamma(x): 3 + 3·2·L with L = 10 frequencies
  int direction_dim = 27;        // width of gamma(d): 3 + 3·2·4

  void validate() const;  // throws Error naming the bad field
  nlohmann::json to_json() const;
  static MlpConfig from_json(const nlohmann::json& json);  // missing keys keep defaults; unknown keys throw
  bool operator==(const MlpConfig& other) const;
  bool operator!=(const MlpConfig& other) const { return !(*this == other); }
  // "" when equal, else a readable list of the differing fields ("width 256 vs 128; ...").
  std::string difference(const MlpConfig& other) const;
};

// Parameter arena layout (what download_parameters() returns), each layer as [W [out, in] row-major,
// b [out]], in this order:
//   trunk 0..depth-1: in = position_dim for layer 0, width + position_dim for a layer after a skip
//                     (input [gamma(x), h]), width otherwise; out = width; ReLU
//   sigma:            in = width, out = 1, no activation (raw density; the compositor activates it)
//   with view dirs:   feature (width -> width, none), view ([feature, gamma(d)] -> view_width, ReLU),
//                     rgb (view_width -> 3, sigmoid)
//   without:          rgb (width -> 3, sigmoid); sigma and rgb together are the Tiny-NeRF 4-output
//                     head stored as two layers (same maths and init, since fan_in is the same).
// Layer k (in this order) is initialised with Philox counter (k, i, 0, 0); see Linear::initialize.
class NerfMlp {
 public:
  NerfMlp(Context& ctx, const MlpConfig& config, std::size_t capacity_rows, cl_uint seed);
  ~NerfMlp();
  NerfMlp(const NerfMlp&) = delete;
  NerfMlp& operator=(const NerfMlp&) = delete;

  const MlpConfig& config() const { return config_; }
  std::size_t capacity() const { return capacity_; }
  std::size_t parameter_count() const { return parameter_count_; }
  DeviceBuffer<float>& parameters() { return params_; }
  DeviceBuffer<float>& gradients() { return grads_; }
  const std::vector<Linear>& layers() const { return layers_; }
  const std::vector<std::string>& layer_names() const { return names_; }

  // pos_enc [n, position_dim] and dir_enc [n, direction_dim] row-major (dir_enc ignored without view
  // dirs); writes raw_sigma [n] (no activation) and rgb [n, 3] (after the sigmoid). Saves what
  // backward needs: pos_enc and dir_enc must stay unchanged until backward. n ≤ capacity. The
  // training activations (one buffer per layer) are allocated on the first call.
  void forward(const DeviceBuffer<float>& pos_enc, const DeviceBuffer<float>& dir_enc, std::size_t n,
               DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb);
  // Same outputs, keeping nothing for backward (it invalidates the last forward). Uses the training
  // activations if they exist, else a few reused buffers (as many as the layer graph keeps alive at
  // once, each [capacity, widest layer]), so chunked evaluation never needs more than training.
  void forward_inference(const DeviceBuffer<float>& pos_enc, const DeviceBuffer<float>& dir_enc, std::size_t n,
                         DeviceBuffer<float>& raw_sigma, DeviceBuffer<float>& rgb);
  // Given dL/draw_sigma [n] and dL/drgb [n, 3] (w.r.t. the sigmoid output) for the last forward,
  // overwrites gradients() (or adds to it when accumulate). Optionally writes dL/dpos_enc
  // [n, position_dim] and dL/ddir_enc [n, direction_dim].
  void backward(const DeviceBuffer<float>& grad_raw_sigma, const DeviceBuffer<float>& grad_rgb, std::size_t n,
                DeviceBuffer<float>* grad_pos_enc = nullptr, DeviceBuffer<float>* grad_dir_enc = nullptr,
                bool accumulate = false);

  // Every GEMM shape one forward + backward at rows calls (no input gradients), first occurrence
  // order; for tuning.
  std::vector<GemmShape> gemm_shapes(std::size_t rows) const;
  // Every GEMM call of one forward / one backward (no input gradients), repeats included, in order.
  std::vector<GemmShape> forward_gemm_calls(std::size_t rows) const;
  std::vector<GemmShape> backward_gemm_calls(std::size_t rows) const;
  double flops_per_sample_forward() const;   // 2 · multiply-adds of the forward GEMMs
  double flops_per_sample_backward() const;  // 2 · multiply-adds of the backward GEMMs (no input grads)

  std::vector<float> download_parameters() const;            // bit-exact copy of the arena
  void upload_parameters(const std::vector<float>& values);  // size must equal parameter_count()
  // For checkpoints: throws Error naming the differences unless saved_config equals config().
  void upload_parameters(const MlpConfig& saved_config, const std::vector<float>& values);

  // Bytes of device memory held for activations and scratch (parameters excluded).
  std::size_t activation_bytes() const;

 private:
  struct Source {
    enum Kind { Position, Direction, Layer } kind;
    int layer = -1;
  };
  enum class Head { None, Sigma, Rgb };
  struct Plan;  // buffer assignment of backward and of inference (computed once)

  Context& ctx_;
  MlpConfig config_;
  std::size_t capacity_ = 0;
  std::size_t parameter_count_ = 0;
  std::size_t max_width_ = 0;
  std::vector<Linear> layers_;
  std::vector<std::vector<Source>> sources_;
  std::vector<Head> heads_;
  std::vector<std::string> names_;
  std::unique_ptr<Plan> plan_;
  DeviceBuffer<float> params_, grads_;
  std::vector<DeviceBuffer<float>> activations_;  // training: one [capacity, out] per layer (sigma: unused)
  std::vector<DeviceBuffer<float>> grad_slots_;   // backward: reused [capacity, max_width] buffers
  std::vector<DeviceBuffer<float>> inference_slots_;
  DeviceBuffer<float> partial_;  // bias-gradient partial sums
  std::vector<Linear::ForwardContext> saved_;
  std::size_t saved_rows_ = 0;
  bool saved_valid_ = false;

  void add_layer(const std::string& name, std::vector<Source> sources, std::size_t out, Activation act, Head head);
  std::size_t source_width(const Source& s) const;
  void check_io(const DeviceBuffer<float>& pos_enc, const DeviceBuffer<float>& dir_enc, std::size_t n,
                const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb) const;
  void allocate_training();
};

}  // namespace nerfcl
