// An analytic scene written as a Blender-format folder: thin dark metal rods and a small ball (a
// microphone-like stand-in for the thin, metallic NeRF-synthetic objects) rendered by sphere tracing
// their signed distance, supersampled, with straight-alpha RGBA like the Blender renders. It stresses
// what the bundled lego does not: an object covering ~10% of each view, thinner than a pixel in places.
#pragma once

#include <cstdint>
#include <string>

namespace nerfcl {

struct ThinSceneOptions {
  std::string out_dir;     // created; receives transforms_{train,test}.json, train/, test/
  int size = 100;          // width = height in pixels
  int supersampling = 4;   // s x s rays per pixel, averaged premultiplied (a box filter, as downscale)
  int train_views = 100;   // cameras on the upper hemisphere, radius 4.031 as the lego's
  int test_views = 25;     // a second, interleaved set of cameras
  std::uint32_t seed = 7;  // camera placement
};

struct ThinSceneReport {
  int views_written = 0;
  double mean_coverage = 0.0;  // mean alpha over all pixels of all views: the object's share of the image
};

// Writes the scene. camera_angle_x = 0.6911112 (the synthetic scenes' field of view); the object lies
// inside [-1.5, 1.5]^3. Throws Error for bad options or unwritable files.
ThinSceneReport write_thin_scene(const ThinSceneOptions& options);

}  // namespace nerfcl
