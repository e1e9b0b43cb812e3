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

// ---- Lens distortion (OpenCV / COLMAP "OPENCV", applied to normalised coordinates) ---------------
// In OpenCV camera axes (x right, y DOWN, z forward) a camera-space point projects to the normalised
// point (x, y) = (X / Z, Y / Z); the lens moves it to
//   r2 = x^2 + y^2,  g = 1 + k1 r2 + k2 r2^2,
//   x_d = x g + 2 p1 x y + p2 (r2 + 2 x^2),   y_d = y g + p1 (r2 + 2 y^2) + 2 p2 x y,
// and the pixel is (u, v) = (fx x_d + cx, fy y_d + cy). COLMAP's SIMPLE_RADIAL (k) and RADIAL (k1, k2)
// are this model with the other terms 0. A ray needs the inverse, (x_d, y_d) -> (x, y), which has no
// closed form: Newton's method on the 2x2 system (the ray kernel and undistort_normalized below). The
// nerfcl (OpenGL) camera direction of the undistorted point is then (x, -y, -1).
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  bool none() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0; }
};

inline std::array<double, 2> distort_normalized(double x, double y, const Distortion& k) {
  const double r2 = x * x + y * y;
  const double g = 1.0 + k.k1 * r2 + k.k2 * r2 * r2;
  return {x * g + 2.0 * k.p1 * x * y + k.p2 * (r2 + 2.0 * x * x),
          y * g + k.p1 * (r2 + 2.0 * y * y) + 2.0 * k.p2 * x * y};
}

// Inverse of distort_normalized by Newton's method from (x_d, y_d). Jacobian of the forward map, with
// g_x = dg/dx = (2 k1 + 4 k2 r2) x and g_y likewise:
//   [g + x g_x + 2 p1 y + 6 p2 x,   x g_y + 2 p1 x + 2 p2 y]
//   [y g_x + 2 p1 x + 2 p2 y,       g + y g_y + 6 p1 y + 2 p2 x].
// Returns false when it does not converge to |residual| < tolerance within max_steps steps or the Jacobian's
// determinant is not positive on the way (the lens model folds over there: no unique ray).
inline bool undistort_normalized(double x_d, double y_d, const Distortion& k, double* x_out, double* y_out,
                                 int max_steps = 50, double tolerance = 1e-12) {
  double x = x_d, y = y_d;
  for (int iteration = 0; iteration <= max_steps; ++iteration) {
    const std::array<double, 2> f = distort_normalized(x, y, k);
    const double ex = f[0] - x_d, ey = f[1] - y_d;
    if (std::fabs(ex) < tolerance && std::fabs(ey) < tolerance) {
      *x_out = x;
      *y_out = y;
      return true;
    }
    const double r2 = x * x + y * y;
    const double g = 1.0 + k.k1 * r2 + k.k2 * r2 * r2;
    const double gx = (2.0 * k.k1 + 4.0 * k.k2 * r2) * x, gy = (2.0 * k.k1 + 4.0 * k.k2 * r2) * y;
    const double a = g + x * gx + 2.0 * k.p1 * y + 6.0 * k.p2 * x, b = x * gy + 2.0 * k.p1 * x + 2.0 * k.p2 * y;
    const double c = y * gx + 2.0 * k.p1 * x + 2.0 * k.p2 * y, d = g + y * gy + 6.0 * k.p1 * y + 2.0 * k.p2 * x;
    const double det = a * d - b * c;
    if (!(det > 0.0) || iteration == max_steps) return false;
    x -= (d * ex - b * ey) / det;
    y -= (a * ey - c * ex) / det;
  }
  return false;
}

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
