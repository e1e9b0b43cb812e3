// TrainConfig validation and JSON round-trip (one field table drives both directions).
#include "nerfcl/train/config.h"

#include <cmath>
#include <fstream>
#include <set>

#include "nerfcl/util/error.h"

namespace nerfcl {

// X-macro of every serialised field: the JSON key is the member name. Laid out by hand, one group of
// TrainConfig per line (clang-format reflows macro continuations differently on every pass).
// clang-format off
#define NERFCL_TRAIN_CONFIG_FIELDS(X) \
  X(data) X(downscale) X(background) X(train_background) X(pixel_jitter) X(supersample) X(supersample_after) X(supersample_jitter) X(render_supersample) X(near_plane) X(far_plane) X(max_test_views) \
  X(model) X(depth) X(width) X(skip_layer) X(view_dirs) X(view_width) X(position_levels) X(direction_levels) X(include_input) \
  X(density_activation) X(hash_levels) X(hash_log2_table_size) X(hash_finest_resolution) X(hash_learning_rate) X(hash_sparse_update) X(scene_box) \
  X(scene_space) X(ndc_frame) X(contract_frame) X(contract_inner_scale) \
  X(coarse_samples) X(fine_samples) X(hierarchical) X(density_noise) \
  X(skip_empty) X(occupancy_resolution) X(march_samples) X(march_refine_after) X(march_refined_samples) X(render_march_samples) X(march_budget) X(batch_samples) X(early_termination) X(render_early_termination) X(occupancy_threshold) \
  X(occupancy_decay) X(occupancy_update_interval) X(occupancy_probe_fraction) X(occupancy_warmup) X(distortion_weight) \
  X(batch_rays) X(batching) X(learning_rate) X(lr_decay_rate) X(lr_decay_steps) X(adam_epsilon) X(steps) X(epochs) X(time_budget) X(seed) \
  X(eval_every) X(eval_every_seconds) X(eval_views) X(eval_pixels) X(checkpoint_every) X(log_every) X(device)
// clang-format on

std::string TrainConfig::batch_description() const {
  if (skip_empty && batch_samples > 0)
    return std::to_string(batch_samples) + " samples/step from " + std::to_string(batch_rays) + " rays";
  return std::to_string(batch_rays) + " rays/step";
}

nlohmann::json TrainConfig::to_json() const {
  nlohmann::json json;
#define NERFCL_WRITE(name) json[#name] = name;
  NERFCL_TRAIN_CONFIG_FIELDS(NERFCL_WRITE)
#undef NERFCL_WRITE
  return json;
}

TrainConfig TrainConfig::from_json(const nlohmann::json& json, const TrainConfig& base) {
  require(json.is_object(), "config must be a JSON object");
  static const std::set<std::string> known = {
#define NERFCL_NAME(name) #name,
      NERFCL_TRAIN_CONFIG_FIELDS(NERFCL_NAME)
#undef NERFCL_NAME
  };
  for (const auto& item : json.items())
    if (!known.count(item.key())) throw Error("unknown config field '" + item.key() + "'");
  TrainConfig config = base;
#define NERFCL_READ(name)                                                                                     \
  if (json.contains(#name)) {                                                                                 \
    try {                                                                                                     \
      json.at(#name).get_to(config.name);                                                                     \
    } catch (const nlohmann::json::exception& error) {                                                        \
      throw Error(std::string("config field '" #name "' has the wrong type (") + json.at(#name).type_name() + \
                  "): " + error.what());                                                                      \
    }                                                                                                         \
  }
  NERFCL_TRAIN_CONFIG_FIELDS(NERFCL_READ)
#undef NERFCL_READ
  return config;
}

std::vector<std::string> TrainConfig::result_differences(const TrainConfig& other) const {
  static const std::set<std::string> free_to_change = {
      "steps", "epochs", "time_budget", "eval_every", "eval_every_seconds", "eval_views", "eval_pixels",
      "checkpoint_every", "log_every", "max_test_views", "device",
      // rendering's settings change what a model renders, not what it trains
      "render_supersample", "render_march_samples", "render_early_termination"};
  const nlohmann::json mine = to_json(), theirs = other.to_json();
  std::vector<std::string> differences;
  for (const auto& item : mine.items())
    if (!free_to_change.count(item.key()) && item.value() != theirs.at(item.key())) differences.push_back(item.key());
  return differences;
}

TrainConfig TrainConfig::load(const std::string& path, const TrainConfig& base) {
  std::ifstream file(path);
  if (!file) throw Error("cannot open config file '" + path + "'");
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(file);
  } catch (const nlohmann::json::exception& error) {
    throw Error("config file '" + path + "' is not valid JSON: " + error.what());
  }
  try {
    return from_json(json, base);
  } catch (const Error& error) {
    throw Error("config file '" + path + "': " + error.what());
  }
}

namespace {
template <typename T>
void check_range(const char* name, T value, T lo, T hi) {
  if (!(value >= lo && value <= hi))
    throw Error(std::string("option ") + name + " = " + std::to_string(value) + " is out of range [" +
                std::to_string(lo) + ", " + std::to_string(hi) + "]");
}
void check_choice(const char* name, const std::string& value, const std::set<std::string>& choices) {
  if (choices.count(value)) return;
  std::string list;
  for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
  throw Error(std::string("option ") + name + " = '" + value + "' must be one of: " + list);
}
}  // namespace

void TrainConfig::validate() const {
  require(!data.empty(), "option data must name a scene");
  check_range("downscale", downscale, 1, 64);
  check_choice("background", background, {"auto", "white", "black"});
  check_choice("train_background", train_background, {"fixed", "random"});
  // -1 (kByTheScene, train/scene_scale.h): chosen from the scene's scale when a run resolves its config.
  auto check_range_or_scene = [](const char* name, int value, int lo, int hi) {
    if (value != -1) check_range(name, value, lo, hi);
  };
  check_range_or_scene("supersample", supersample, 1, 4);  // = kMaxSupersample (render/supersample.h)
  require(supersample_after >= 0,
          "option supersample_after must be >= 0 (got " + std::to_string(supersample_after) + ")");
  check_range_or_scene("render_supersample", render_supersample, 0, 4);
  require(supersample <= 1 || !pixel_jitter, "supersample > 1 places its own rays in each pixel: drop pixel_jitter");
  require(std::isfinite(near_plane) && std::isfinite(far_plane), "near/far must be finite");
  if (near_plane >= 0 && far_plane >= 0)
    require(far_plane > near_plane, "option far_plane must be greater than near_plane");
  check_range("max_test_views", max_test_views, 0, 100000);
  check_choice("model", model, {"vanilla", "hash"});
  check_range("hash_levels", hash_levels, 1, 32);
  check_range_or_scene("hash_log2_table_size", hash_log2_table_size, 4, 26);
  check_range_or_scene("hash_finest_resolution", hash_finest_resolution, 16, 1 << 16);
  check_range("hash_learning_rate", hash_learning_rate, 1e-8f, 1.0f);
  require(scene_box.empty() || scene_box.size() == 6, "option scene_box needs 6 values (lo xyz, hi xyz)");
  for (std::size_t i = 0; i < scene_box.size(); ++i)
    require(std::isfinite(scene_box[i]), "scene_box values must be finite");
  if (scene_box.size() == 6)
    for (int a = 0; a < 3; ++a) require(scene_box[a] < scene_box[a + 3], "scene_box lo must be below hi on every axis");
  check_range("depth", depth, 1, 32);
  check_range("width", width, 1, 4096);
  check_range("skip_layer", skip_layer, -1, depth - 2);
  check_range("view_width", view_width, 1, 4096);
  check_range("position_levels", position_levels, 0, 24);
  check_range("direction_levels", direction_levels, 0, 24);
  require(position_dim() > 0, "the position encoding has no values: set position_levels > 0 or include_input");
  require(!view_dirs || direction_dim() > 0, "the direction encoding has no values: set direction_levels > 0");
  check_choice("density_activation", density_activation, {"relu", "softplus", "exp"});
  check_choice("scene_space", scene_space, {"auto", "world", "ndc", "contract"});
  require(ndc_frame.empty() || ndc_frame.size() == 15, "option ndc_frame needs 15 values (render/ndc.h)");
  require(contract_frame.empty() || contract_frame.size() == 4,
          "option contract_frame needs 4 values (render/contraction.h)");
  check_range("contract_inner_scale", contract_inner_scale, 0.01f, 100.0f);
  require(scene_space != "contract" || skip_empty,
          "scene_space contract needs skip_empty: only the marcher places samples in contracted space");
  check_range("coarse_samples", coarse_samples, hierarchical ? 3 : 1, 4096);
  if (hierarchical) check_range("fine_samples", fine_samples, 1, 4096);
  check_range("density_noise", density_noise, 0.0f, 1e4f);
  require(!(skip_empty && hierarchical),
          "skip_empty trains one network (nerfacc's MLP NeRF): set hierarchical to false (--no-hierarchical)");
  check_range_or_scene("occupancy_resolution", occupancy_resolution, 8, 512);
  check_range("march_samples", march_samples, 8, 1 << 16);
  check_range("march_budget", march_budget, 1, 1 << 16);
  check_range("batch_samples", batch_samples, 0, 1 << 30);
  check_range("march_refine_after", march_refine_after, 0, 1 << 30);
  if (march_refined_samples != 0) check_range_or_scene("march_refined_samples", march_refined_samples, 8, 1 << 16);
  if (render_march_samples != 0) check_range_or_scene("render_march_samples", render_march_samples, 8, 1 << 16);
  check_range("early_termination", early_termination, 0.0f, 0.5f);
  require(!std::isnan(render_early_termination), "option render_early_termination is NaN");
  if (render_early_termination >= 0) check_range("render_early_termination", render_early_termination, 0.0f, 0.5f);
  require(!std::isnan(occupancy_threshold), "option occupancy_threshold is NaN");
  if (occupancy_threshold >= 0) check_range("occupancy_threshold", occupancy_threshold, 1e-6f, 0.999f);
  check_range("occupancy_decay", occupancy_decay, 0.0f, 1.0f);
  check_range_or_scene("occupancy_update_interval", occupancy_update_interval, 1, 1 << 20);
  require(!std::isnan(occupancy_probe_fraction), "option occupancy_probe_fraction is NaN");
  if (occupancy_probe_fraction != -1) check_range("occupancy_probe_fraction", occupancy_probe_fraction, 0.0f, 1.0f);
  check_range("occupancy_warmup", occupancy_warmup, 0, 1 << 30);
  check_range("distortion_weight", distortion_weight, 0.0f, 10.0f);
  require(distortion_weight == 0 || skip_empty, "distortion_weight needs skip_empty: the loss is on marched samples");
  check_range("batch_rays", batch_rays, 1, 1 << 20);
  check_choice("batching", batching, {"all", "image"});
  check_range("learning_rate", learning_rate, 1e-8f, 1.0f);
  check_range("lr_decay_rate", lr_decay_rate, 1e-6f, 1.0f);
  check_range("lr_decay_steps", lr_decay_steps, 1.0f, 1e12f);
  check_range("adam_epsilon", adam_epsilon, 1e-20f, 1.0f);
  check_range<std::int64_t>("steps", steps, 0, std::int64_t(1) << 40);
  check_range("epochs", epochs, 0.0, 1e6);
  require(steps > 0 || epochs > 0 || time_budget > 0, "set steps, epochs or time_budget: the run has no length");
  check_range("time_budget", time_budget, 0.0, 1e8);
  check_range<std::int64_t>("eval_every", eval_every, 0, std::int64_t(1) << 40);
  check_range("eval_every_seconds", eval_every_seconds, 0.0, 1e8);
  check_range("eval_views", eval_views, 0, 100000);
  check_range("eval_pixels", eval_pixels, 0, 1 << 30);
  check_range<std::int64_t>("checkpoint_every", checkpoint_every, 1, std::int64_t(1) << 40);
  check_range<std::int64_t>("log_every", log_every, 1, std::int64_t(1) << 40);
}

}  // namespace nerfcl
