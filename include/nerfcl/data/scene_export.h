// Writes a (downscaled) copy of a Blender scene as a Blender-format folder: transforms_*.json plus
// RGBA PNGs box-filtered with straight alpha preserved. Used to build the bundled data/lego_100.
#pragma once

#include <string>
#include <vector>

namespace nerfcl {

struct ExportOptions {
  std::string out_dir;                                         // created if missing
  int downscale = 1;                                           // box filter factor (premultiplied average)
  std::vector<std::string> splits = {"train", "val", "test"};  // splits to write (absent ones are skipped)
  int test_every = 1;                                          // keep every K-th frame of val and test
  int max_views_per_split = 0;                                 // after test_every; 0 = all
};

struct ExportReport {
  int views_written = 0;
  std::vector<std::string> splits_written;
};

// Source must be a Blender scene folder. Each kept frame's image is read as RGBA, downscaled with
// downscale_box (colour averaged premultiplied, then un-premultiplied), written as an 8-bit RGBA PNG
// <out>/<split>/<name>.png, and its JSON frame copied verbatim except file_path. camera_angle_x is
// resolution-independent and copied unchanged.
ExportReport export_blender_scene(const std::string& source, const ExportOptions& options);

}  // namespace nerfcl
