// The implicit pixel shuffle of large splits: a bijection of [0, count) for small counts checked whole,
// and for counts past 2^31 checked through its inverse on sampled indices; and a virtual split of more
// than 2^31 pixels (1 100 views of 1920 x 1080, cameras only, no images) whose batches are that
// permutation's slices and whose rays, for ids past 2^31, match a double reference of the pinhole ray.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <set>
#include <vector>

#include "nerfcl/render/rays.h"
#include "nerfcl/train/pixel_permutation.h"
#include "nerfcl/train/train_step.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

TEST_CASE("PixelPermutation is a bijection of [0, count), the same for the same key", "[train][shuffle]") {
  for (std::uint64_t count : {1ull, 2ull, 3ull, 7ull, 1000ull, 65536ull, 65537ull}) {
    INFO("count " << count);
    const PixelPermutation p(count, 5, 2);
    std::vector<bool> hit(count, false);
    for (std::uint64_t i = 0; i < count; ++i) {
      const std::uint64_t j = p(i);
      REQUIRE(j < count);
      REQUIRE_FALSE(hit[j]);
      hit[j] = true;
      REQUIRE(p.inverse(j) == i);
    }
  }
  // Another epoch or seed is another permutation; the same key, the same one.
  const PixelPermutation a(100000, 5, 2), b(100000, 5, 3), c(100000, 6, 2), again(100000, 5, 2);
  std::size_t same_b = 0, same_c = 0;
  for (std::uint64_t i = 0; i < 100000; ++i) {
    same_b += a(i) == b(i);
    same_c += a(i) == c(i);
    REQUIRE(a(i) == again(i));
  }
  CHECK(same_b < 100);  // ~1 expected of a random pair
  CHECK(same_c < 100);
  CHECK_THROWS_WITH(PixelPermutation(0, 1, 1), Catch::Contains("count must lie in [1, 2^32]"));
  CHECK_THROWS_WITH(PixelPermutation((1ull << 32) + 1, 1, 1), Catch::Contains("count must lie in [1, 2^32]"));
  CHECK_THROWS_WITH(a(100000), Catch::Contains("not below"));
}

TEST_CASE("PixelPermutation past 2^31: inverse, range and distinct images on sampled indices", "[train][shuffle]") {
  for (std::uint64_t count : {(1ull << 31) + 12345ull, (1ull << 32) - 5ull, 1ull << 32}) {
    INFO("count " << count);
    const PixelPermutation p(count, 9, 0);
    CHECK(p.half_bits() == 16);
    std::mt19937_64 gen(count);
    std::uniform_int_distribution<std::uint64_t> pick(0, count - 1);
    std::set<std::uint64_t> indices, images;
    std::size_t above_31 = 0;
    const std::size_t samples = lane_size(100000, 2000);
    for (std::size_t s = 0; s < samples; ++s) {
      const std::uint64_t i = s < 4 ? count - 1 - s : pick(gen);  // the last indices first
      const std::uint64_t j = p(i);
      REQUIRE(j < count);
      REQUIRE(p.inverse(j) == i);
      indices.insert(i);
      images.insert(j);
      above_31 += j >= (1ull << 31);
    }
    // Distinct indices have distinct images (a random map of this range would collide about twice here).
    CHECK(images.size() == indices.size());
    CHECK(indices.size() > samples - 10);
    // The images spread over the whole range, not only its low half.
    CHECK(double(above_31) / double(samples) == Approx(1.0 - double(1ull << 31) / double(count)).margin(0.02));
  }
}

TEST_CASE("a virtual split past 2^31 pixels: batches from the permutation, rays for ids past 2^31",
          "[train][shuffle]") {
  Context& ctx = test_context();
  // 1 100 views of 1920 x 1080: 2 280 960 000 pixels, cameras only (no images are allocated).
  const int width = 1920, height = 1080, views = 1100;
  std::vector<View> split(views);
  for (int v = 0; v < views; ++v) {
    split[v].name = "virtual/" + std::to_string(v);
    const float a = 0.01f * float(v);
    split[v].camera_to_world = {std::cos(a),  0, std::sin(a), float(v), 0, 1, 0, 0.5f,
                                -std::sin(a), 0, std::cos(a), 3,        0, 0, 0, 1};
    split[v].intrinsics = Intrinsics{1500.0f, 1400.0f, 960.5f, 540.25f, width, height};
  }
  const DeviceSplit device(ctx, split, "virtual", /*upload_images=*/false, {1, 1, 1});
  REQUIRE(device.total_pixels() > (std::size_t(1) << 31));
  TrainConfig config;
  config.batch_rays = 4096;
  config.seed = 3;
  BatchSource batches(ctx, device, config);
  // The last batch of epoch 1 reaches the top of the id range.
  const std::int64_t step = 2 * static_cast<std::int64_t>(batches.batches_per_epoch()) - 1;
  DeviceBuffer<cl_uint> ids(ctx, config.batch_rays, "test.ids");
  batches.draw(step, ids);
  const std::vector<cl_uint> got = ids.download();
  const PixelPermutation p(device.total_pixels(), config.seed, 1);
  const std::size_t slice = (batches.batches_per_epoch() - 1) * std::size_t(config.batch_rays);
  std::size_t past_31 = 0;
  for (std::size_t r = 0; r < got.size(); ++r) {
    REQUIRE(got[r] == p(slice + r));
    past_31 += got[r] >= (1u << 31);
  }
  REQUIRE(past_31 > 100);
  // Rays of those ids against the pinhole ray in double: image = p / (W H), row, col from the rest.
  RayBuffers rays(ctx, got.size(), "test.rays");
  rays_generate(ctx, device.cameras, ids, got.size(), rays);
  const std::vector<float> o = rays.origins.download(), d = rays.directions.download();
  for (std::size_t r = 0; r < got.size(); ++r) {
    const std::uint64_t id = got[r], per_image = std::uint64_t(width) * height;
    const std::uint64_t image = id / per_image, row = (id % per_image) / width, col = id % width;
    const View& v = split[image];
    const double x = (double(col) + 0.5 - v.intrinsics.cx) / v.intrinsics.fx;
    const double y = -(double(row) + 0.5 - v.intrinsics.cy) / v.intrinsics.fy;
    for (int a = 0; a < 3; ++a) {
      const auto& m = v.camera_to_world;
      const double want = double(m[a * 4]) * x + double(m[a * 4 + 1]) * y - double(m[a * 4 + 2]);
      // float pixel coordinates (exact below 2^24), two roundings of the division and a 3-term dot product of
      // unit-size terms: a few ulp of 1.
      REQUIRE(std::fabs(d[3 * r + a] - want) <= 1e-6);
      REQUIRE(o[3 * r + a] == m[a * 4 + 3]);
    }
  }
}
