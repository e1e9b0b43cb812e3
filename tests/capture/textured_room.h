// A scene with known cameras for the capture tests: a cube and spheres with a cellular texture inside a
// room whose walls carry a coarser one, seen by pinhole cameras orbiting the cube and looking at its centre.
// Ray-cast analytically on the CPU, 2 x 2 samples per pixel; every pixel is textured, so SIFT finds
// features everywhere, as in a phone capture of a textured room.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "nerfcl/data/image_io.h"

namespace nerfcl::testing {

struct TexturedRoom {
  std::uint32_t seed = 1;        // the textures' hash seed: rooms of different seeds share no features
  float cube_half_width = 0.8f;  // the cube [-h, h]^3 at the origin
  float room_half_width = 6.0f;  // the walls of [-r, r]^3
};

struct RoomCamera {
  std::array<float, 16> camera_to_world{};  // OpenGL convention (data/conventions.h), z is up
  float fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
};

// count cameras on a circle of the given radius about the z axis (angles from first_angle, step apart, in
// radians), heights alternating between height_low and height_high, each looking at the origin.
std::vector<RoomCamera> orbit_cameras(int count, float radius, float first_angle, float step, float height_low,
                                      float height_high, int width, int height, float focal);

// The RGB image (3 channels, [0, 1]) the camera sees.
Image render_room(const TexturedRoom& room, const RoomCamera& camera);

// Per-pixel uniform noise (seeded): an image that matches nothing.
Image noise_image(int width, int height, std::uint32_t seed);

}  // namespace nerfcl::testing
