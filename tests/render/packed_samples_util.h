// Test helpers for the marcher's packed samples: outputs poisoned before a run, and their host copy.
#pragma once

#include <vector>

#include "nerfcl/render/ray_march.h"
#include "render/reference.h"

namespace nerfcl::testing {

// PackedSamples whose every buffer is poisoned, kGuard elements longer than needed.
inline PackedSamples poisoned_packed(Context& ctx, std::size_t rays, std::size_t capacity) {
  PackedSamples p;
  p.layout.ray_offset = poisoned_uints(ctx, rays, "test.ray_offset");
  p.layout.ray_count = poisoned_uints(ctx, rays, "test.ray_count");
  p.t = poisoned_floats(ctx, capacity, "test.t");
  p.delta = poisoned_floats(ctx, capacity, "test.delta");
  p.points = poisoned_floats(ctx, capacity * 3, "test.points");
  p.view_dirs = poisoned_floats(ctx, capacity * 3, "test.view_dirs");
  p.sample_ray = poisoned_uints(ctx, capacity, "test.sample_ray");
  p.scratch = DeviceBuffer<cl_uint>(ctx, rays + 1, "test.scratch");
  return p;
}

// Host copy of every buffer of a PackedSamples.
struct HostPacked {
  std::vector<cl_uint> offset, count, ray;
  std::vector<float> t, delta, points, dirs;
  explicit HostPacked(const PackedSamples& p)
      : offset(p.layout.ray_offset.download()),
        count(p.layout.ray_count.download()),
        ray(p.sample_ray.download()),
        t(p.t.download()),
        delta(p.delta.download()),
        points(p.points.download()),
        dirs(p.view_dirs.download()) {}
};

}  // namespace nerfcl::testing
