// Results must not depend on batching: each kernel run on all rays at once and on chunks of them
// (with the chunk's own buffers, layouts rebased) gives bitwise identical outputs. Guaranteed by design on every
// device: each work-item runs the same compiled operations on the same inputs, randomness is keyed by ray key and
// sample index (not by global id), and no kernel here reduces across work-items.
#include <catch2/catch.hpp>
#include <random>

#include "nerfcl/render/composite.h"
#include "nerfcl/render/importance.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// Chunk boundaries: 1 ray, a prime-sized chunk, then the rest.
std::vector<std::size_t> chunk_starts(std::size_t rays) { return {0, 1, 38, rays}; }

template <typename T>
std::vector<T> slice(const std::vector<T>& v, std::size_t first, std::size_t count) {
  return std::vector<T>(v.begin() + first, v.begin() + first + count);
}

}  // namespace

TEST_CASE("rays, stratified depths and points are identical in one batch or several", "[render][batching]") {
  Context& ctx = test_context();
  const std::size_t rays = 301, n = 64;
  std::vector<nerfcl_camera> cameras(3);
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    ref::random_rotation(static_cast<std::uint32_t>(c), cameras[c].rotation);
    cameras[c].origin[0] = 1.0f + c;
    cameras[c].fx = cameras[c].fy = 300.0f;
    cameras[c].cx = cameras[c].cy = 20.0f;
    cameras[c].width = cameras[c].height = 40;
  }
  DeviceBuffer<nerfcl_camera> cameras_dev(ctx, cameras, "test.cameras");
  std::mt19937 gen(4);
  std::uniform_int_distribution<cl_uint> pick(0, 3 * 1600 - 1);
  std::vector<cl_uint> ids(rays);
  for (cl_uint& p : ids) p = pick(gen);

  // Runs the three stages on ray range [first, first + count) and returns (origins|dirs, t, points|dirs|delta).
  auto run = [&](std::size_t first, std::size_t count) {
    DeviceBuffer<cl_uint> ids_dev(ctx, slice(ids, first, count), "test.ids");
    RayBuffers rr(ctx, count, "test.rays");
    rays_generate(ctx, cameras_dev, ids_dev, count, rr);
    DeviceBuffer<float> t(ctx, count * n, "test.t");
    samples_stratified(ctx, rr, count, n, 2.0f, 6.0f, true, RandomKey{9, 3}, t);
    SampleLayout layout(ctx, count);
    layout_dense(ctx, count, n, layout);
    DeviceBuffer<float> points(ctx, 3 * count * n, "p"), dirs(ctx, 3 * count * n, "v"), delta(ctx, count * n, "d");
    samples_points(ctx, rr, layout, count, t, points, dirs, delta);
    std::vector<float> all = rr.origins.download();
    for (auto* b : {&rr.directions, &t, &points, &dirs, &delta}) {
      const std::vector<float> h = b->download();
      all.insert(all.end(), h.begin(), h.end());
    }
    return all;
  };
  const std::vector<float> whole = run(0, rays);
  const std::vector<std::size_t> starts = chunk_starts(rays);
  std::vector<std::vector<float>> parts;
  for (std::size_t c = 0; c + 1 < starts.size(); ++c) parts.push_back(run(starts[c], starts[c + 1] - starts[c]));
  // Reassemble each section of the whole result from the chunks' sections (sizes per ray: 3, 3, n, 3n, 3n, n).
  const std::size_t per_ray[] = {3, 3, n, 3 * n, 3 * n, n};
  std::size_t whole_base = 0;
  std::vector<std::size_t> part_base(parts.size(), 0);
  for (std::size_t section = 0; section < 6; ++section) {
    for (std::size_t c = 0; c < parts.size(); ++c) {
      const std::size_t count = starts[c + 1] - starts[c];
      INFO("section " << section << " chunk " << c);
      CHECK(same_bits(whole.data() + whole_base + starts[c] * per_ray[section], parts[c].data() + part_base[c],
                      count * per_ray[section]));
      part_base[c] += count * per_ray[section];
    }
    whole_base += rays * per_ray[section];
  }
}

TEST_CASE("compositing and importance sampling are identical in one batch or several", "[render][batching]") {
  Context& ctx = test_context();
  ref::RandomPackedSpec spec;
  spec.rays = 203;
  spec.max_count = 64;
  spec.last_delta = 1e10;
  const ref::PackedRays p = ref::random_packed(spec, 21);
  ref::CompositeSettings s;
  s.noise_std = 1.0;
  s.seed = 5;
  s.step = 17;
  const CompositeParams params = composite_params(s);
  const std::vector<float> grad_colour = random_floats(3 * p.rays(), -1.0f, 1.0f, 1);
  const std::vector<float> grad_depth = random_floats(p.rays(), -1.0f, 1.0f, 2);

  // Composites rays [first, first + count) with their samples moved to the start of fresh buffers.
  struct Result {
    std::vector<float> rgb, depth, acc, weights, grad_raw, grad_rgb;
  };
  auto run = [&](std::size_t first, std::size_t count) {
    ref::PackedRays q;
    const std::size_t s0 = p.offset[first];
    const std::size_t s1 = first + count < p.rays() ? p.offset[first + count] : p.samples;
    for (std::size_t r = first; r < first + count; ++r) {
      q.offset.push_back(static_cast<cl_uint>(p.offset[r] - s0));
      q.count.push_back(p.count[r]);
      q.keys.push_back(p.keys[r]);
    }
    q.samples = s1 - s0;
    q.raw_sigma = slice(p.raw_sigma, s0, q.samples);
    q.delta = slice(p.delta, s0, q.samples);
    q.t = slice(p.t, s0, q.samples);
    q.rgb = slice(p.rgb, 3 * s0, 3 * q.samples);
    DevicePacked d = upload_packed(ctx, q);
    CompositeOutputs out(ctx, count, q.samples, "test.out");
    out.weights.fill(0.0f);  // gap samples are not written
    composite_forward(ctx, d.layout, d.rays, count, d.raw_sigma, d.rgb, d.delta, d.t, params, out);
    DeviceBuffer<float> gc(ctx, slice(grad_colour, 3 * first, 3 * count), "gc");
    DeviceBuffer<float> gd(ctx, slice(grad_depth, first, count), "gd");
    DeviceBuffer<float> grad_raw(ctx, q.samples, "gr"), grad_rgb(ctx, 3 * q.samples, "gs");
    grad_raw.fill(0.0f);
    grad_rgb.fill(0.0f);
    composite_backward(ctx, d.layout, d.rays, count, d.raw_sigma, d.rgb, d.delta, d.t, params, gc, &gd, nullptr,
                       grad_raw, grad_rgb);
    return Result{out.rgb.download(),     out.depth.download(), out.acc.download(),
                  out.weights.download(), grad_raw.download(),  grad_rgb.download()};
  };
  const Result whole = run(0, p.rays());
  const std::vector<std::size_t> starts = chunk_starts(p.rays());
  for (std::size_t c = 0; c + 1 < starts.size(); ++c) {
    const std::size_t first = starts[c], count = starts[c + 1] - first;
    const Result part = run(first, count);
    const std::size_t s0 = p.offset[first];
    INFO("chunk " << c);
    CHECK(same_bits(whole.rgb.data() + 3 * first, part.rgb.data(), 3 * count));
    CHECK(same_bits(whole.depth.data() + first, part.depth.data(), count));
    CHECK(same_bits(whole.acc.data() + first, part.acc.data(), count));
    const std::size_t samples = (first + count < p.rays() ? p.offset[first + count] : p.samples) - s0;
    CHECK(same_bits(whole.weights.data() + s0, part.weights.data(), samples));
    CHECK(same_bits(whole.grad_raw.data() + s0, part.grad_raw.data(), samples));
    CHECK(same_bits(whole.grad_rgb.data() + 3 * s0, part.grad_rgb.data(), 3 * samples));
  }

  // Importance sampling on dense coarse rays.
  const std::size_t rays = 203, nc = 64, nf = 128;
  std::vector<float> t(rays * nc);
  for (std::size_t r = 0; r < rays; ++r)
    for (std::size_t j = 0; j < nc; ++j) t[r * nc + j] = 2.0f + 4.0f * float(j) / nc;
  const std::vector<float> w = random_floats(rays * nc, 0.0f, 1.0f, 8);
  std::vector<cl_uint> keys(rays);
  for (std::size_t r = 0; r < rays; ++r) keys[r] = static_cast<cl_uint>(r * 13);
  auto importance = [&](std::size_t first, std::size_t count) {
    RayBuffers rr;
    rr.keys = DeviceBuffer<cl_uint>(ctx, slice(keys, first, count), "keys");
    DeviceBuffer<float> td(ctx, slice(t, first * nc, count * nc), "t"), wd(ctx, slice(w, first * nc, count * nc), "w");
    DeviceBuffer<float> merged(ctx, count * (nc + nf), "merged");
    samples_importance(ctx, rr, count, td, wd, nc, nf, false, RandomKey{3, 4}, merged);
    return merged.download();
  };
  const std::vector<float> all = importance(0, rays);
  const std::vector<std::size_t> istarts = chunk_starts(rays);
  for (std::size_t c = 0; c + 1 < istarts.size(); ++c) {
    const std::size_t first = istarts[c], count = istarts[c + 1] - first;
    const std::vector<float> part = importance(first, count);
    CHECK(same_bits(all.data() + first * (nc + nf), part.data(), count * (nc + nf)));
  }
}
