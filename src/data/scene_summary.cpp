// Text rendering of a SceneSummary: what `nerfcl info` prints.
#include <cstdio>
#include <sstream>

#include "nerfcl/data/scene.h"

namespace nerfcl {
namespace {

std::string fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

std::string vec3(const std::array<float, 3>& v) {
  return "(" + fixed(v[0], 3) + ", " + fixed(v[1], 3) + ", " + fixed(v[2], 3) + ")";
}

std::string background_name(const std::array<float, 3>& bg) {
  if (bg[0] == 1.0f && bg[1] == 1.0f && bg[2] == 1.0f) return "white " + vec3(bg);
  if (bg[0] == 0.0f && bg[1] == 0.0f && bg[2] == 0.0f) return "black " + vec3(bg);
  return vec3(bg);
}

}  // namespace

std::string format_scene_summary(const SceneSummary& summary) {
  std::ostringstream out;
  out << "scene       " << summary.path << "\n";
  out << "format      " << scene_format_name(summary.format);
  if (!summary.image_folder.empty()) out << " (" << summary.image_folder << "/)";
  out << "\n";
  out << "splits     ";
  for (const SplitSummary& split : summary.splits)
    out << " " << split.name << " " << (split.present ? std::to_string(split.views) : std::string("absent"));
  out << "\n";
  for (const SplitSummary& split : summary.splits) {
    if (!split.present) continue;
    const Intrinsics& k = split.intrinsics;
    out << "camera      " << split.name << ": " << k.width << "x" << k.height << ", fx " << fixed(k.fx, 3) << " fy "
        << fixed(k.fy, 3) << ", cx " << fixed(k.cx, 3) << " cy " << fixed(k.cy, 3);
    if (k.k1 != 0 || k.k2 != 0 || k.p1 != 0 || k.p2 != 0)
      out << ", OpenCV lens k1 " << fixed(k.k1, 6) << " k2 " << fixed(k.k2, 6) << " p1 " << fixed(k.p1, 6) << " p2 "
          << fixed(k.p2, 6) << " (undistorted in the ray kernel)";
    out << "\n";
  }
  out << "channels    " << summary.image_channels
      << (summary.image_channels == 4 || summary.image_channels == 2 ? " (alpha composited at load)" : "") << "\n";
  out << "downscale   " << summary.downscale << "\n";
  out << "near/far    " << fixed(summary.near_plane, 3) << " / " << fixed(summary.far_plane, 3) << "\n";
  if (summary.bounds)
    out << "bounds      " << vec3(summary.bounds->lo) << " .. " << vec3(summary.bounds->hi) << " (from the dataset)\n";
  else
    out << "bounds      none stated by the dataset\n";
  out << "cameras     " << vec3(summary.camera_bounds.lo) << " .. " << vec3(summary.camera_bounds.hi)
      << " (box around the camera centres)\n";
  const bool has_alpha = summary.image_channels == 2 || summary.image_channels == 4;
  out << "background  " << background_name(summary.background)
      << (has_alpha ? "" : " (unused: the images have no alpha)") << "\n";
  for (const std::string& note : summary.notes) out << "note        " << note << "\n";
  return out.str();
}

}  // namespace nerfcl
