// The textured test room (see textured_room.h).
#include "textured_room.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace nerfcl::testing {
namespace {

using Vec3 = std::array<float, 3>;

// A 32-bit integer hash (Wang's mix) of a lattice point and a seed, to [0, 1).
float lattice_value(int x, int y, int z, std::uint32_t seed) {
  std::uint32_t h = seed * 0x9E3779B9u ^ static_cast<std::uint32_t>(x) * 0x85EBCA6Bu ^
                    static_cast<std::uint32_t>(y) * 0xC2B2AE35u ^ static_cast<std::uint32_t>(z) * 0x27D4EB2Fu;
  h = (h ^ 61u) ^ (h >> 16);
  h *= 9u;
  h ^= h >> 4;
  h *= 0x27D4EB2Du;
  h ^= h >> 15;
  return static_cast<float>(h >> 8) / 16777216.0f;
}

// Cellular (Worley) mosaic: every lattice cell holds one random point; a position takes the random grey of
// the nearest point (searched in the 27 cells around it), so the surface is tiled with flat patches whose
// sharp edges and junctions give SIFT blobs and corners.
float mosaic(const Vec3& p, std::uint32_t seed) {
  const int x0 = static_cast<int>(std::floor(p[0])), y0 = static_cast<int>(std::floor(p[1])),
            z0 = static_cast<int>(std::floor(p[2]));
  float best = 1e30f, grey = 0;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = x0 + dx, y = y0 + dy, z = z0 + dz;
        const float px = x + lattice_value(x, y, z, seed), py = y + lattice_value(x, y, z, seed + 1),
                    pz = z + lattice_value(x, y, z, seed + 2);
        const float d = (p[0] - px) * (p[0] - px) + (p[1] - py) * (p[1] - py) + (p[2] - pz) * (p[2] - pz);
        if (d < best) {
          best = d;
          grey = lattice_value(x, y, z, seed + 3);
        }
      }
  return grey;
}

// Colour of a surface point: a coarse mosaic (f cells per world unit) with a finer one (3f) over it, times
// a tint from a third at f / 2 (SIFT sees grey: the tint alone would leave it flat).
Vec3 texture(const Vec3& p, float f, std::uint32_t seed) {
  const float grey = 0.1f + 0.55f * mosaic({p[0] * f, p[1] * f, p[2] * f}, seed) +
                     0.3f * mosaic({p[0] * 3 * f, p[1] * 3 * f, p[2] * 3 * f}, seed + 10);
  Vec3 colour{};
  const float g = 0.5f * f;
  for (int channel = 0; channel < 3; ++channel)
    colour[channel] = grey * (0.6f + 0.4f * mosaic({p[0] * g, p[1] * g, p[2] * g}, seed + 20 + 4 * channel));
  return colour;
}

// Ray-box slabs: the entry and exit distances of o + t d through [-h, h]^3 (entry > exit: a miss).
std::array<float, 2> slabs(const Vec3& o, const Vec3& d, float h) {
  float near = -1e30f, far = 1e30f;
  for (int a = 0; a < 3; ++a) {
    const float inv = 1.0f / d[a];
    float t0 = (-h - o[a]) * inv, t1 = (h - o[a]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    near = std::max(near, t0);
    far = std::min(far, t1);
  }
  return {near, far};
}

// The nearest positive t with |o + t d - c| = r (unit d): t = -b - sqrt(b^2 - k), b = d . (o - c),
// k = |o - c|^2 - r^2; a negative value when the ray misses.
float sphere_hit(const Vec3& o, const Vec3& d, const Vec3& c, float r) {
  const Vec3 oc{o[0] - c[0], o[1] - c[1], o[2] - c[2]};
  const float b = d[0] * oc[0] + d[1] * oc[1] + d[2] * oc[2];
  const float k = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - r * r;
  const float disc = b * b - k;
  return disc < 0 ? -1.0f : -b - std::sqrt(disc);
}

// The objects: the cube at the origin and spheres about it at several depths and heights (parallax, and
// no pair of views that one plane explains: COLMAP distrusts planar pairs when it starts a model).
constexpr int kSpheres = 7;
const float kSphereData[kSpheres][4] = {
    {1.6f, 0.3f, 0.2f, 0.4f}, {-0.4f, 1.6f, -0.5f, 0.4f},  {-1.5f, -0.5f, 0.6f, 0.35f}, {0.5f, -1.6f, -0.3f, 0.4f},
    {1.0f, 1.1f, 0.9f, 0.3f}, {-1.0f, -1.2f, -0.8f, 0.3f}, {0.0f, 0.0f, 1.3f, 0.3f}};

Vec3 shade(const TexturedRoom& room, const Vec3& o, const Vec3& d) {
  float nearest = 1e30f;
  std::uint32_t surface = 0;
  const std::array<float, 2> cube = slabs(o, d, room.cube_half_width);
  if (cube[0] <= cube[1] && cube[0] > 0) nearest = cube[0], surface = 1;
  for (int k = 0; k < kSpheres; ++k) {
    const float t = sphere_hit(o, d, {kSphereData[k][0], kSphereData[k][1], kSphereData[k][2]}, kSphereData[k][3]);
    if (t > 0 && t < nearest) nearest = t, surface = 2 + k;
  }
  if (surface == 0) nearest = slabs(o, d, room.room_half_width)[1];  // the wall the ray leaves the room through
  const Vec3 p{o[0] + nearest * d[0], o[1] + nearest * d[1], o[2] + nearest * d[2]};
  return texture(p, surface == 0 ? 0.8f : 2.5f, room.seed * 16 + surface);
}

}  // namespace

std::vector<RoomCamera> orbit_cameras(int count, float radius, float first_angle, float step, float height_low,
                                      float height_high, int width, int height, float focal) {
  std::vector<RoomCamera> cameras;
  for (int i = 0; i < count; ++i) {
    const float angle = first_angle + step * static_cast<float>(i);
    const Vec3 c{radius * std::cos(angle), radius * std::sin(angle), i % 2 ? height_high : height_low};
    // Looking at the origin: back axis z = c / |c|, right x = up_world x z normalised, up y = z x x.
    const float n = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    const Vec3 z{c[0] / n, c[1] / n, c[2] / n};
    Vec3 x{-z[1], z[0], 0};  // (0, 0, 1) x z
    const float xn = std::sqrt(x[0] * x[0] + x[1] * x[1]);
    x = {x[0] / xn, x[1] / xn, 0};
    const Vec3 y{z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]};
    RoomCamera camera;
    camera.camera_to_world = {x[0], y[0], z[0], c[0], x[1], y[1], z[1], c[1], x[2], y[2], z[2], c[2], 0, 0, 0, 1};
    camera.fx = camera.fy = focal;
    camera.cx = 0.5f * width;
    camera.cy = 0.5f * height;
    camera.width = width;
    camera.height = height;
    cameras.push_back(camera);
  }
  return cameras;
}

Image render_room(const TexturedRoom& room, const RoomCamera& camera) {
  Image image;
  image.width = camera.width;
  image.height = camera.height;
  image.channels = 3;
  image.data.assign(static_cast<std::size_t>(camera.width) * camera.height * 3, 0.0f);
  const std::array<float, 16>& m = camera.camera_to_world;
  const Vec3 o{m[3], m[7], m[11]};
  for (int j = 0; j < camera.height; ++j)
    for (int i = 0; i < camera.width; ++i) {
      Vec3 sum{};
      for (int s = 0; s < 4; ++s) {
        // Sub-pixel centres at 1/4 and 3/4; camera direction ((u - cx) / fx, -(v - cy) / fy, -1).
        const float u = static_cast<float>(i) + 0.25f + 0.5f * static_cast<float>(s & 1);
        const float v = static_cast<float>(j) + 0.25f + 0.5f * static_cast<float>(s >> 1);
        const Vec3 dc{(u - camera.cx) / camera.fx, -(v - camera.cy) / camera.fy, -1.0f};
        Vec3 d{m[0] * dc[0] + m[1] * dc[1] + m[2] * dc[2], m[4] * dc[0] + m[5] * dc[1] + m[6] * dc[2],
               m[8] * dc[0] + m[9] * dc[1] + m[10] * dc[2]};
        const float n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        for (float& x : d) x /= n;
        const Vec3 c = shade(room, o, d);
        for (int k = 0; k < 3; ++k) sum[k] += 0.25f * c[k];
      }
      for (int k = 0; k < 3; ++k) image.data[(static_cast<std::size_t>(j) * camera.width + i) * 3 + k] = sum[k];
    }
  return image;
}

Image noise_image(int width, int height, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  Image image;
  image.width = width;
  image.height = height;
  image.channels = 3;
  image.data.resize(static_cast<std::size_t>(width) * height * 3);
  for (float& v : image.data) v = uniform(rng);
  return image;
}

}  // namespace nerfcl::testing
