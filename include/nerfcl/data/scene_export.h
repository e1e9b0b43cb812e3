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
  int canvas = 1;  // zoom out: each image is centred on a transparent canvas this many times its width and
                   // height at the same focal length (camera_angle_x widened to match), before the downscale
};

struct ExportReport {
  int views_written = 0;
  std::vector<std::string> splits_written;
};

// Source must be a Blender scene folder. Each kept frame's image is read as RGBA, downscaled with
// downscale_box (colour averaged premultiplied, then un-premultiplied), written as an 8-bit RGBA PNG
// <out>/<split>/<name>.png, and its JSON frame copied verbatim except file_path. camera_angle_x is
// resolution-independent and copied unchanged, except with canvas = s > 1: the image W x H becomes
// sW x sH (original pixels centred, the border transparent) at the same focal f = W / (2 tan(a/2)),
// so a' = 2 atan(s tan(a/2)) and every original pixel keeps its ray. The object then covers 1/s^2
// of the view: a synthetic scene zoomed out (nothing else in it would have been visible there).
// The downscale applies to the canvas (sW must be divisible by it).
ExportReport export_blender_scene(const std::string& source, const ExportOptions& options);

}  // namespace nerfcl
