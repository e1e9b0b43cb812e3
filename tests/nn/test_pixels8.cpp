// 8-bit training pixels: which views encode as levels (exact ones only), and the level gathers against
// the float gathers bit for bit on real scenes (the bundled RGBA lego and the RGB fern), with poisoned
// guard cells, NaN for ids past the stack, and 4 (RGBA) or 3 (RGB) bytes per pixel on the device.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <random>

#include "nerfcl/data/conventions.h"
#include "nerfcl/nn/loss.h"
#include "nerfcl/nn/pixels8.h"
#include "nerfcl/train/scene_device.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

View view_of(int w, int h, bool alpha) {
  View v;
  v.name = "synthetic";
  v.intrinsics.width = w;
  v.intrinsics.height = h;
  v.rgb.resize(std::size_t(w) * h * 3);
  if (alpha) v.alpha.resize(std::size_t(w) * h);
  return v;
}

// Random pixel ids of a split, the last pixel first, and one id past the stack at the end.
std::vector<cl_uint> pick_ids(std::size_t pixels, std::size_t rays, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_int_distribution<cl_uint> pick(0, static_cast<cl_uint>(pixels - 1));
  std::vector<cl_uint> ids(rays);
  for (cl_uint& p : ids) p = pick(gen);
  ids.front() = static_cast<cl_uint>(pixels - 1);
  ids.back() = static_cast<cl_uint>(pixels);
  return ids;
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("encode_levels keeps exactly the views the kernels rebuild bit for bit", "[nn_io][pixels8]") {
  const std::array<float, 3> white{1, 1, 1};
  std::mt19937 gen(11);
  std::uniform_int_distribution<int> level(0, 255);
  // RGB levels: encoded, and each level decodes back to the stored value.
  View rgb = view_of(7, 5, false);
  std::vector<int> chosen(rgb.rgb.size());
  for (std::size_t i = 0; i < rgb.rgb.size(); ++i) rgb.rgb[i] = level_value(chosen[i] = level(gen));
  const auto rgb_levels = encode_levels(rgb, white);
  REQUIRE(rgb_levels.has_value());
  REQUIRE(rgb_levels->size() == rgb.rgb.size());
  for (std::size_t i = 0; i < rgb.rgb.size(); ++i) CHECK(int((*rgb_levels)[i]) == chosen[i]);
  // RGBA composited over white as a loader does it (straight levels, alpha 0 included).
  View rgba = view_of(9, 4, true);
  for (std::size_t p = 0; p < rgba.alpha.size(); ++p) {
    rgba.alpha[p] = level_value(p % 5 == 0 ? 0 : level(gen));
    for (int k = 0; k < 3; ++k)
      rgba.rgb[3 * p + std::size_t(k)] = composite_over_background(level_value(level(gen)), rgba.alpha[p], 1.0f);
  }
  const auto rgba_levels = encode_levels(rgba, white);
  REQUIRE(rgba_levels.has_value());
  for (std::size_t p = 0; p < rgba.alpha.size(); ++p) {
    const std::uint8_t* px = &(*rgba_levels)[4 * p];
    const float a = level_value(px[3]);
    REQUIRE(a == rgba.alpha[p]);
    for (int k = 0; k < 3; ++k) REQUIRE(composite_over_background(level_value(px[k]), a, 1.0f) == rgba.rgb[3 * p + k]);
  }
  // Not levels: a box-downscaled value (the mean of two levels), an alpha between levels, a value out of range.
  View half = rgb;
  half.rgb[4] = 0.5f * (level_value(10) + level_value(11));
  CHECK_FALSE(encode_levels(half, white).has_value());
  View soft = rgba;
  soft.alpha[3] = 0.5f * (level_value(100) + level_value(101));
  CHECK_FALSE(encode_levels(soft, white).has_value());
  View over = rgb;
  over.rgb[0] = 1.5f;
  CHECK_FALSE(encode_levels(over, white).has_value());
  View nan = rgb;
  nan.rgb[2] = std::nanf("");
  CHECK_FALSE(encode_levels(nan, white).has_value());
}

TEST_CASE("level gathers equal the float gathers bit for bit on the lego (RGBA) and the fern (RGB)",
          "[nn_io][pixels8]") {
  Context& ctx = test_context();
  struct Case {
    const char* scene;
    int channels;
  };
  for (const Case& c : {Case{"data/lego_100", 4}, Case{"data/fern", 3}}) {
    INFO(c.scene);
    LoadOptions options;
    options.splits = {"train"};
    options.max_views_per_split = 4;
    if (std::string(c.scene) == "data/fern") options.llff_factor = 8;
    const Scene scene = load_scene(std::string(NERFCL_SOURCE_DIR) + "/" + c.scene, options);
    const DeviceSplit levels(ctx, scene.train, "levels", true, scene.background);
    const DeviceSplit floats(ctx, scene.train, "floats", true, scene.background, /*allow_levels=*/false);
    REQUIRE(levels.stored_as_levels());
    REQUIRE(levels.level_channels == c.channels);
    REQUIRE_FALSE(floats.stored_as_levels());
    CHECK(levels.image_bytes() == levels.total_pixels() * std::size_t(c.channels));
    CHECK(floats.image_bytes() == floats.total_pixels() * (c.channels == 4 ? 16u : 12u));
    CHECK(levels.has_alpha() == floats.has_alpha());
    const std::size_t rays = lane_size(5000, 300);
    const std::vector<cl_uint> ids = pick_ids(levels.total_pixels(), rays, 21);
    DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.ids");
    DeviceBuffer<float> a(ctx, 3 * rays + 6, "test.target_levels"), b(ctx, 3 * rays + 6, "test.target_floats");
    a.fill(kPoison);
    b.fill(kPoison);
    gather_pixels8(ctx, levels.levels, levels.level_channels, levels.level_values, levels.background, ids_dev, rays, a);
    gather_pixels(ctx, floats.images, ids_dev, rays, b);
    const std::vector<float> got = a.download(), want = b.download();
    CHECK(same_bits(got, want));  // guard cells stay poisoned in both, the last id is NaN in both
    CHECK(std::isnan(got[3 * (rays - 1)]));
    CHECK(got[3 * rays] == kPoison);
    if (c.channels != 4) continue;
    // Random backgrounds: the same targets and backgrounds (the same Philox colours, the same rounding).
    DeviceBuffer<float> ga(ctx, 3 * rays, "test.bg_levels"), gb(ctx, 3 * rays, "test.bg_floats");
    a.fill(kPoison);
    b.fill(kPoison);
    gather_pixels8_random_background(ctx, levels.levels, 4, levels.level_values, ids_dev, rays, levels.background, 7, 3,
                                     a, ga, 5);
    gather_pixels_random_background(ctx, floats.images, floats.alpha, ids_dev, rays, floats.background, 7, 3, b, gb, 5);
    CHECK(same_bits(a.download(), b.download()));
    CHECK(same_bits(ga.download(), gb.download()));
  }
  // A box-downscaled split is not 8-bit: it stays float.
  LoadOptions half;
  half.splits = {"train"};
  half.max_views_per_split = 2;
  half.downscale = 2;
  const Scene small = load_scene(std::string(NERFCL_SOURCE_DIR) + "/data/lego_100", half);
  const DeviceSplit downscaled(ctx, small.train, "downscaled", true, small.background);
  CHECK_FALSE(downscaled.stored_as_levels());
  CHECK(downscaled.images.size() == downscaled.total_pixels() * 3);
}
