// Software z-buffer rendering of a triangle mesh for `nerfcl mesh --preview`.
#include "nerfcl/mesh/mesh_preview.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "nerfcl/data/conventions.h"

namespace nerfcl {

Image render_mesh_preview(const TriangleMesh& mesh, const std::array<float, 16>& c2w, const Intrinsics& k) {
  Image image;
  image.width = k.width;
  image.height = k.height;
  image.channels = 3;
  const std::size_t pixels = static_cast<std::size_t>(k.width) * k.height;
  image.data.assign(pixels * 3, 1.0f);
  std::vector<float> depth(pixels, std::numeric_limits<float>::infinity());
  // Camera-space vertices (OpenGL: looking down -z) and their image points.
  const std::array<float, 3> centre = camera_center(c2w);
  std::vector<std::array<float, 3>> cam(mesh.vertices.size());
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    const std::array<float, 3> rel{mesh.vertices[v][0] - centre[0], mesh.vertices[v][1] - centre[1],
                                   mesh.vertices[v][2] - centre[2]};
    cam[v] = world_to_camera_direction(c2w, rel);
  }
  for (const auto& t : mesh.triangles) {
    const auto &a = cam[t[0]], &b = cam[t[1]], &c = cam[t[2]];
    if (a[2] >= -1e-4f || b[2] >= -1e-4f || c[2] >= -1e-4f) continue;  // behind or at the camera
    std::array<std::array<float, 2>, 3> uv;
    const std::array<const std::array<float, 3>*, 3> corners{&a, &b, &c};
    for (int q = 0; q < 3; ++q) uv[q] = camera_to_image_point(*corners[q], k.fx, k.fy, k.cx, k.cy);
    // Face normal in camera space and the shade of the face: |cos| to the ray through its centroid.
    const std::array<float, 3> e1{b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2{c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const std::array<float, 3> n{e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                                 e1[0] * e2[1] - e1[1] * e2[0]};
    const std::array<float, 3> mid{(a[0] + b[0] + c[0]) / 3, (a[1] + b[1] + c[1]) / 3, (a[2] + b[2] + c[2]) / 3};
    const float nn = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    const float mm = std::sqrt(mid[0] * mid[0] + mid[1] * mid[1] + mid[2] * mid[2]);
    if (!(nn > 0 && mm > 0)) continue;
    const float shade = 0.25f + 0.75f * std::fabs(n[0] * mid[0] + n[1] * mid[1] + n[2] * mid[2]) / (nn * mm);
    const float area = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1]) - (uv[2][0] - uv[0][0]) * (uv[1][1] - uv[0][1]);
    if (std::fabs(area) < 1e-12f) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({uv[0][0], uv[1][0], uv[2][0]}))));
    const int x1 = std::min(k.width - 1, static_cast<int>(std::ceil(std::max({uv[0][0], uv[1][0], uv[2][0]}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({uv[0][1], uv[1][1], uv[2][1]}))));
    const int y1 = std::min(k.height - 1, static_cast<int>(std::ceil(std::max({uv[0][1], uv[1][1], uv[2][1]}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        // Barycentric weights of the pixel centre in image space; depth interpolated as 1/z (perspective).
        const float px = pixel_center(x), py = pixel_center(y);
        const float w0 = ((uv[1][0] - px) * (uv[2][1] - py) - (uv[2][0] - px) * (uv[1][1] - py)) / area;
        const float w1 = ((uv[2][0] - px) * (uv[0][1] - py) - (uv[0][0] - px) * (uv[2][1] - py)) / area;
        const float w2 = 1.0f - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const float inv_z = w0 / -a[2] + w1 / -b[2] + w2 / -c[2];
        const float z = 1.0f / inv_z;
        const std::size_t p = static_cast<std::size_t>(y) * k.width + x;
        if (z >= depth[p]) continue;
        depth[p] = z;
        for (int ch = 0; ch < 3; ++ch) {
          float color = 0.8f;
          if (!mesh.colors.empty())
            color = (w0 / -a[2] * mesh.colors[t[0]][ch] + w1 / -b[2] * mesh.colors[t[1]][ch] +
                     w2 / -c[2] * mesh.colors[t[2]][ch]) *
                    z;
          image.data[p * 3 + ch] = std::clamp(color * shade, 0.0f, 1.0f);
        }
      }
  }
  return image;
}

}  // namespace nerfcl
