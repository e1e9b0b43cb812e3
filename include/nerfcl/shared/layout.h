/* Structs shared by host C++ and OpenCL C. 4-byte scalars only (OpenCL's float3 is 16 bytes and
 * host alignment rules differ), so each struct has the same size and layout on both sides; the host
 * side static_asserts the sizes. This file compiles as C++17 and as OpenCL C 1.2. */
#ifndef NERFCL_SHARED_LAYOUT_H
#define NERFCL_SHARED_LAYOUT_H

/* A pinhole camera with optional OpenCV lens distortion: camera-to-world rotation (row-major 3x3) and
 * origin, intrinsics in pixels, distortion of normalised coordinates (conventions.h). Without distortion
 * the ray of pixel (row i, column j), OpenGL convention (x right, y up, looking down -z), is
 *   d_cam = ((j + 0.5 - cx) / fx, -(i + 0.5 - cy) / fy, -1),  d_world = R d_cam,  o = t;
 * with it, the normalised point ((j + 0.5 - cx) / fx, (i + 0.5 - cy) / fy) is undistorted first. */
typedef struct {
  float rotation[9]; /* row-major R of the camera-to-world matrix */
  float origin[3];   /* translation column: camera centre in world space */
  float fx, fy;      /* focal lengths in pixels */
  float cx, cy;      /* principal point in pixels (W/2, H/2 for the seed) */
  int width, height; /* image size in pixels */
  float k1, k2;      /* OpenCV radial distortion of normalised coordinates (0 = pinhole) */
  float p1, p2;      /* OpenCV tangential distortion (0 = pinhole) */
} nerfcl_camera;

#ifndef __OPENCL_VERSION__
static_assert(sizeof(nerfcl_camera) == 22 * 4, "nerfcl_camera must be 22 packed 4-byte scalars");
#endif

#endif /* NERFCL_SHARED_LAYOUT_H */
