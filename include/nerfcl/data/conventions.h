// The one place that states nerfcl's camera, pixel and colour conventions. Every convention comes
// with its inverse so tests can check round trips; loaders, ray generation and exporters use these.
#pragma once

#include <array>
#include <cmath>

namespace nerfcl {

// ---- Camera convention (OpenGL / Blender) --------------------------------------------------------
// Camera space: x right, y up, the camera looks down -z. camera_to_world is a row-major 4x4
// [R | t; 0 0 0 1]: the columns of R are the camera's x, y, z axes in world space and t is the
// camera centre. Image space: pixel (i = column, j = row), row 0 is the TOP row, so image y runs
// opposite to camera y.

// ---- Pixel centres ---------------------------------------------------------------------------------
// Pixel (i, j) covers [i, i+1) x [j, j+1) in continuous image coordinates; its ray passes through the
// centre (i + 0.5, j + 0.5). (The original bmild/nerf code uses the corner i; we do not.) With centres,
// a box downscale by K maps continuous coordinates u -> u / K exactly, so cx, cy, fx, fy all divide by K.
constexpr float kPixelCenterOffset = 0.5f;

inline float pixel_center(int index) { return static_cast<float>(index) + kPixelCenterOffset; }
// Inverse: the pixel that contains continuous coordinate u.
inline int pixel_index(float u) { return static_cast<int>(std::floor(u)); }

// Camera-space direction (not normalised, z = -1) of the ray through continuous image point (u, v):
//   d = [(u - cx) / fx, -(v - cy) / fy, -1].
inline std::array<float, 3> image_to_camera_direction(float u, float v, float fx, float fy, float cx, float cy) {
  return {(u - cx) / fx, -(v - cy) / fy, -1.0f};
}
// Inverse: the continuous image point where camera-space point p (in front of the camera, p.z < 0)
// projects: u = cx + fx * p.x / (-p.z), v = cy - fy * p.y / (-p.z).
inline std::array<float, 2> camera_to_image_point(const std::array<float, 3>& p, float fx, float fy, float cx,
                                                  float cy) {
  return {cx + fx * p[0] / -p[2], cy - fy * p[1] / -p[2]};
}

// World direction of a camera-space direction: R d (row-major 4x4, the translation is ignored).
inline std::array<float, 3> camera_to_world_direction(const std::array<float, 16>& c2w, const std::array<float, 3>& d) {
  return {c2w[0] * d[0] + c2w[1] * d[1] + c2w[2] * d[2], c2w[4] * d[0] + c2w[5] * d[1] + c2w[6] * d[2],
          c2w[8] * d[0] + c2w[9] * d[1] + c2w[10] * d[2]};
}
// Inverse for a rotation (orthonormal R): R^T d.
inline std::array<float, 3> world_to_camera_direction(const std::array<float, 16>& c2w, const std::array<float, 3>& d) {
  return {c2w[0] * d[0] + c2w[4] * d[1] + c2w[8] * d[2], c2w[1] * d[0] + c2w[5] * d[1] + c2w[9] * d[2],
          c2w[2] * d[0] + c2w[6] * d[1] + c2w[10] * d[2]};
}
// Ray origin = camera centre = translation column of camera_to_world.
inline std::array<float, 3> camera_center(const std::array<float, 16>& c2w) { return {c2w[3], c2w[7], c2w[11]}; }

// ---- Focal length from the Blender field of view ---------------------------------------------------
// camera_angle_x is the full horizontal field of view in radians: fx = 0.5 * W / tan(0.5 * angle).
inline double focal_from_camera_angle_x(double width, double camera_angle_x) {
  return 0.5 * width / std::tan(0.5 * camera_angle_x);
}
// Inverse: angle = 2 * atan(0.5 * W / fx).
inline double camera_angle_x_from_focal(double width, double focal) { return 2.0 * std::atan(0.5 * width / focal); }

// ---- LLFF rotation columns -------------------------------------------------------------------------
// poses_bounds.npy stores rotation columns as [down, right, backwards]; nerfcl (OpenGL) wants
// [right, up, backwards] = [c1, -c0, c2]. Operates on a row-major 3x3 (r * 3 + c).
inline std::array<double, 9> llff_to_opengl_rotation(const std::array<double, 9>& r) {
  std::array<double, 9> out{};
  for (int row = 0; row < 3; ++row) {
    out[row * 3 + 0] = r[row * 3 + 1];
    out[row * 3 + 1] = -r[row * 3 + 0];
    out[row * 3 + 2] = r[row * 3 + 2];
  }
  return out;
}
// Inverse: [down, right, back] = [-c1', c0', c2'].
inline std::array<double, 9> opengl_to_llff_rotation(const std::array<double, 9>& r) {
  std::array<double, 9> out{};
  for (int row = 0; row < 3; ++row) {
    out[row * 3 + 0] = -r[row * 3 + 1];
    out[row * 3 + 1] = r[row * 3 + 0];
    out[row * 3 + 2] = r[row * 3 + 2];
  }
  return out;
}

// ---- Background compositing of RGBA (straight, i.e. un-premultiplied, alpha) -----------------------
// Loaders composite once, at load time: c = rgb * a + bg * (1 - a). The PNGs of the Blender scenes
// store straight alpha (OpenImageIO must be told so; see image_io.cpp).
inline float composite_over_background(float rgb, float alpha, float background) {
  return rgb * alpha + background * (1.0f - alpha);
}
// Inverse (defined for alpha > 0): rgb = (c - bg * (1 - a)) / a.
inline float uncomposite_from_background(float composite, float alpha, float background) {
  return (composite - background * (1.0f - alpha)) / alpha;
}

// Straight <-> premultiplied colour. Averaging (box filtering) is done on premultiplied colour, so that
// downscale-then-composite equals composite-then-downscale for every background.
inline float premultiply(float rgb, float alpha) { return rgb * alpha; }
// Inverse; fully transparent pixels have no colour and get 0.
inline float unpremultiply(float premultiplied, float alpha) { return alpha > 0.0f ? premultiplied / alpha : 0.0f; }

}  // namespace nerfcl
