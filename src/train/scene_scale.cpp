// Settings by the scene's scale (see scene_scale.h).
#include "nerfcl/train/scene_scale.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "nerfcl/render/contraction.h"
#include "nerfcl/train/scene_device.h"

namespace nerfcl {

namespace {
double median(std::vector<double> values) {
  require(!values.empty(), "box_pixels: the scene has no training views");
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

// Pixels an extent spans in view v at the distance of centre from its camera, at most the view's longer
// side: a view resolves no more than its own frame across whatever it frames (a capture's cameras stand
// inside or near the box, where E f / d would count pixels the view never holds).
double pixels_at(const View& v, const std::array<float, 3>& centre, double extent) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double d =
        double(v.camera_to_world[static_cast<std::size_t>(a * 4 + 3)]) - centre[static_cast<std::size_t>(a)];
    d2 += d * d;
  }
  // A camera at the centre sees the box at every scale: count it as the nearest sensible distance, one extent.
  const double distance = std::max(std::sqrt(d2), 1e-3 * extent);
  const double frame = double(std::max(v.intrinsics.width, v.intrinsics.height));
  return std::min(extent * double(v.intrinsics.fx) / distance, frame);
}

int pick(int field, int by_level) { return field == kByTheScene ? by_level : field; }
}  // namespace

double box_pixels(const TrainConfig& config, const Scene& scene) {
  require(config.scene_box.size() == 6, "box_pixels needs a resolved scene_box");
  require(!scene.train.empty(), "box_pixels: the scene has no training views");
  const auto& b = config.scene_box;
  if (config.scene_space == "ndc") return double(b[3] - b[0]) * double(scene.train.front().intrinsics.width) / 2.0;
  std::array<float, 3> centre{};
  double extent = 0;
  if (config.scene_space == "contract") {
    const ContractionFrame frame = ContractionFrame::from_values(config.contract_frame);
    centre = frame.centre;
    extent = 2.0 * (2.0 / double(frame.unit));  // the grid spans twice the inner cube, whose side is 2 h
  } else {
    for (int a = 0; a < 3; ++a) {
      centre[static_cast<std::size_t>(a)] =
          0.5f * (b[static_cast<std::size_t>(a)] + b[static_cast<std::size_t>(a + 3)]);
      extent = std::max(extent, double(b[static_cast<std::size_t>(a + 3)] - b[static_cast<std::size_t>(a)]));
    }
  }
  std::vector<double> pixels;
  for (const View& v : scene.train) pixels.push_back(pixels_at(v, centre, extent));
  return median(std::move(pixels));
}

int detail_level(double pixels) {
  if (!(pixels > 0)) return 0;
  const int level = static_cast<int>(std::lround(std::log2(pixels / kReferenceBoxPixels)));
  return std::clamp(level, 0, 3);
}

void resolve_scene_scale(TrainConfig& config, const Scene& scene) {
  const int level = detail_level(box_pixels(config, scene));
  config.hash_finest_resolution = pick(config.hash_finest_resolution, 256 << level);
  config.hash_log2_table_size = pick(config.hash_log2_table_size, 16 + level);
  config.occupancy_resolution = pick(config.occupancy_resolution, level >= 2 ? 128 : 64);
  config.march_refined_samples = pick(config.march_refined_samples, 256 << std::min(level, 2));
  config.render_march_samples = pick(config.render_march_samples, 512 << std::min(level, 1));
  // A 128^3 grid has 8x the cells of a 64^3 one: updates half as often, probing 1/8 as large a fraction of the
  // empty cells, keep the probes per step near the 64^3 grid's (bench step at level 3: the update was 41% of
  // a step with 8 and 0.25).
  const bool fine_grid = config.occupancy_resolution >= 128;
  config.occupancy_update_interval = pick(config.occupancy_update_interval, fine_grid ? 16 : 8);
  if (config.occupancy_probe_fraction == -1) config.occupancy_probe_fraction = fine_grid ? 0.25f / 8 : 0.25f;
  config.supersample = pick(config.supersample, level == 0 ? 2 : 1);
  config.render_supersample = pick(config.render_supersample, level == 0 ? 3 : 1);
}

void resolve_config_from_scene(TrainConfig& config, const Scene& scene) {
  resolve_scene_space(config, scene);
  if (config.near_plane < 0) config.near_plane = scene.near_plane;
  if (config.far_plane < 0) config.far_plane = scene.far_plane;
  if (config.scene_box.empty()) config.scene_box = resolve_scene_box(scene, config.near_plane, config.far_plane);
  resolve_scene_scale(config, scene);
  config.validate();
}

std::string describe_scene_scale(const TrainConfig& config, const Scene& scene) {
  const double pixels = box_pixels(config, scene);
  std::ostringstream text;
  text << "box " << std::lround(pixels) << " px across, detail level " << detail_level(pixels) << ": finest "
       << config.hash_finest_resolution << ", table 2^" << config.hash_log2_table_size << ", "
       << config.occupancy_resolution << "^3 grid, rendered with step / " << config.render_march_samples << ", "
       << config.render_supersample << "x" << config.render_supersample << " rays per pixel";
  return text.str();
}

}  // namespace nerfcl
