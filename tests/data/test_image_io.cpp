// Image I/O through OpenImageIO: exact 8-bit PNG levels, straight alpha kept on read and write, float
// EXR, animated GIF frames and rate, temp-file-and-rename, and the error paths.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "data_test_util.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

// The folder holds no temporary of a write: nothing named NAME.tmp.<pid> (the writers' temporaries).
bool no_temporaries(const std::string& folder) {
  for (const auto& entry : fs::directory_iterator(folder))
    if (entry.path().filename().string().find(".tmp") != std::string::npos) return false;
  return true;
}

TEST_CASE("PNG stores 8-bit levels exactly and reads them as value / 255", "[data][image_io]") {
  TempDir dir;
  for (int channels : {1, 2, 3, 4}) {
    std::vector<int> levels;
    const Image image =
        testing::random_8bit_image(7, 5, channels, 300u + static_cast<std::uint32_t>(channels), &levels);
    const std::string path = dir.str("c" + std::to_string(channels) + ".png");
    write_image(path, image);
    CHECK(no_temporaries(dir.str("")));
    const Image back = read_image(path);
    REQUIRE(back.width == 7);
    REQUIRE(back.height == 5);
    REQUIRE(back.channels == channels);
    for (std::size_t i = 0; i < back.data.size(); ++i) {
      // Exactly the stored level divided by 255: colour is NOT premultiplied by alpha.
      REQUIRE(back.data[i] == static_cast<float>(levels[i]) / 255.0f);
    }
    const ImageHeader header = read_image_header(path);
    CHECK(header.width == 7);
    CHECK(header.height == 5);
    CHECK(header.channels == channels);
  }
}

TEST_CASE("PNG writing clamps and rounds; straight RGBA survives a round trip", "[data][image_io]") {
  TempDir dir;
  const std::string path = dir.str("round.png");
  // Values: above 1, below 0, just above and just below a half level.
  write_image(path, Image{4, 1, 1, {1.7f, -0.3f, 127.6f / 255.0f, 127.4f / 255.0f}});
  CHECK(read_image(path).data == std::vector<float>{1.0f, 0.0f, 128.0f / 255.0f, 127.0f / 255.0f});
  // Half-transparent colour brighter than its alpha: only possible with straight alpha.
  write_image(path, Image{1, 1, 4, {0.8f, 0.4f, 0.2f, 0.5f}});
  const Image back = read_image(path);
  CHECK(back.data[0] == Approx(0.8f).margin(0.5 / 255 + 1e-6));
  CHECK(back.data[1] == Approx(0.4f).margin(0.5 / 255 + 1e-6));
  CHECK(back.data[3] == Approx(0.5f).margin(0.5 / 255 + 1e-6));
  // Overwriting an existing file works (rename over it).
  write_image(path, Image{1, 1, 3, {0, 1, 0}});
  CHECK(read_image(path).data == std::vector<float>{0, 1, 0});
}

TEST_CASE("the Blender PNGs read with straight alpha", "[data][image_io]") {
  if (!testing::have_shared("nerf_synthetic/lego/train/r_0.png")) return;
  const std::string path = testing::shared_data_dir() + "/nerf_synthetic/lego/train/r_0.png";
  const Image image = read_image(path);
  REQUIRE(image.channels == 4);
  REQUIRE(image.width == 800);
  // Premultiplied data would satisfy rgb <= alpha everywhere; the stored straight values do not.
  int brighter_than_alpha = 0, transparent = 0;
  for (std::size_t p = 0; p < image.data.size() / 4; ++p) {
    const float* px = &image.data[p * 4];
    if (px[3] == 0.0f) ++transparent;
    if (px[3] > 0.0f && px[3] < 0.5f && std::max({px[0], px[1], px[2]}) > px[3] + 2.0f / 255.0f) ++brighter_than_alpha;
  }
  CHECK(transparent > 100000);
  CHECK(brighter_than_alpha > 10);
}

TEST_CASE("EXR stores float values exactly", "[data][image_io]") {
  TempDir dir;
  const std::string path = dir.str("f.exr");
  const Image image{3,
                    2,
                    3,
                    {0.1f, -2.5f, 100.0f, 1e-7f, 0.5f, 1.0f, 0.3f, 0.7f, 0.9f, 0.0f, 65504.5f, 2.0f / 3.0f, 0.25f,
                     0.125f, 3.0f, 0.6f, 0.2f, 0.4f}};
  write_image(path, image);
  const Image back = read_image(path);
  CHECK(back.width == 3);
  CHECK(back.height == 2);
  CHECK(back.data == image.data);
}

TEST_CASE("animated GIF has one subimage per frame and the frame rate", "[data][image_io]") {
  TempDir dir;
  const std::string path = dir.str("orbit.gif");
  std::vector<Image> frames;
  const std::array<std::array<float, 3>, 3> colours = {{{1, 0, 0}, {0, 1, 0}, {0.2f, 0.4f, 1.0f}}};
  for (const auto& colour : colours) {
    Image frame{16, 8, 3, {}};
    for (int p = 0; p < 16 * 8; ++p) frame.data.insert(frame.data.end(), colour.begin(), colour.end());
    frames.push_back(frame);
  }
  write_animated_gif(path, frames, 10.0f);
  CHECK(no_temporaries(dir.str("")));
  const ImageFileInfo info = read_image_file_info(path);
  CHECK(info.subimages == 3);
  CHECK(info.frames_per_second == Approx(10.0f));
  for (int f = 0; f < 3; ++f) {
    const Image back = read_image_subimage(path, f);
    REQUIRE(back.width == 16);
    REQUIRE(back.height == 8);
    double mean[3] = {0, 0, 0};
    for (int p = 0; p < 16 * 8; ++p)
      for (int k = 0; k < 3; ++k) mean[k] += back.data[p * back.channels + k] / (16.0 * 8.0);
    // A 256-colour palette with dithering: each frame's mean colour stays within a few levels.
    for (int k = 0; k < 3; ++k) CHECK(mean[k] == Approx(colours[f][k]).margin(0.03));
  }
  CHECK_THROWS_WITH(write_animated_gif(path, {}, 10.0f), Catch::Contains("no frames"));
  CHECK_THROWS_WITH(write_animated_gif(path, frames, 0.0f), Catch::Contains("frames per second"));
  std::vector<Image> mixed = frames;
  mixed[1] = Image{8, 8, 3, std::vector<float>(192, 0.5f)};
  CHECK_THROWS_WITH(write_animated_gif(path, mixed, 10.0f), Catch::Contains("frame 1 is 8x8, frame 0 is 16x8"));
  CHECK_THROWS_WITH(write_animated_gif(path, {Image{1, 1, 4, {0, 0, 0, 1}}}, 10.0f), Catch::Contains("RGB frames"));
}

TEST_CASE("image I/O errors name the file and the problem", "[data][image_io]") {
  TempDir dir;
  CHECK_THROWS_WITH(read_image(dir.str("missing.png")), Catch::Contains("missing.png' does not exist"));
  CHECK_THROWS_WITH(read_image(dir.str()), Catch::Contains("is a folder"));
  testing::write_text(dir.str("garbage.png"), "definitely not a PNG file");
  CHECK_THROWS_WITH(read_image(dir.str("garbage.png")), Catch::Contains("cannot read image"));
  CHECK_THROWS_WITH(read_image_header(dir.str("garbage.png")), Catch::Contains("garbage.png"));
  testing::write_text(dir.str("file.xyz123"), "data");
  CHECK_THROWS_WITH(read_image(dir.str("file.xyz123")), Catch::Contains("unsupported format"));
  // A valid PNG cut short: the header parses, the pixel data does not.
  const Image big = testing::random_8bit_image(64, 64, 3, 77);
  write_image(dir.str("full.png"), big);
  const std::vector<std::uint8_t> bytes = testing::read_bytes(dir.str("full.png"));
  testing::write_bytes(dir.str("cut.png"), std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + bytes.size() / 2));
  CHECK_THROWS_WITH(read_image(dir.str("cut.png")), Catch::Contains("cut.png"));
  testing::write_bytes(dir.str("cut8.png"), std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + 8));
  CHECK_THROWS_WITH(read_image(dir.str("cut8.png")), Catch::Contains("cut8.png"));

  CHECK_THROWS_WITH(write_image(dir.str("x.bmp"), big), Catch::Contains("only .png and .exr"));
  CHECK_THROWS_WITH(write_image(dir.str("x.png"), Image{2, 2, 3, std::vector<float>(5)}),
                    Catch::Contains("holds 5 values, 12 expected"));
  CHECK_THROWS_WITH(write_image(dir.str("x.png"), Image{1, 1, 5, std::vector<float>(5)}),
                    Catch::Contains("invalid shape"));
  CHECK_THROWS_WITH(write_image(dir.str("x.png"), Image{1, 1, 1, {std::numeric_limits<float>::quiet_NaN()}}),
                    Catch::Contains("NaN"));
  CHECK_FALSE(fs::exists(dir.str("x.png")));
  CHECK(no_temporaries(dir.str("")));
  CHECK_THROWS_WITH(write_image(dir.str("no/such/folder/x.png"), big),
                    Catch::Contains("cannot write image") && Catch::Contains("No such file or directory"));
}

TEST_CASE("in-memory PNG and JPEG frames decode to what was encoded", "[data][image_io]") {
  TempDir dir;
  for (int channels : {1, 3, 4}) {
    std::vector<int> levels;
    const Image image =
        testing::random_8bit_image(9, 6, channels, 700u + static_cast<std::uint32_t>(channels), &levels);
    // PNG: lossless, the same levels as write_image's file (which read_image gives back).
    const std::string png = encode_image(image, "png");
    CHECK(png.compare(1, 3, "PNG") == 0);
    const Image back = decode_image(png, "frame");
    write_image(dir.str("same.png"), image);
    const Image file = read_image(dir.str("same.png"));
    REQUIRE(back.channels == channels);
    REQUIRE(back.data.size() == file.data.size());
    for (std::size_t i = 0; i < back.data.size(); ++i) REQUIRE(back.data[i] == file.data[i]);
  }
  // JPEG is lossy: a smooth gradient at quality 95 comes back within 3 levels everywhere.
  Image smooth;
  smooth.width = 32;
  smooth.height = 16;
  smooth.channels = 3;
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 32; ++x)
      for (int c = 0; c < 3; ++c) smooth.data.push_back(float(x + 2 * y + 10 * c) / 100.0f);
  const std::string jpeg = encode_image(smooth, "jpg", 95);
  CHECK(static_cast<unsigned char>(jpeg[0]) == 0xFF);
  const Image lossy = decode_image(jpeg, "frame");
  REQUIRE(lossy.data.size() == smooth.data.size());
  for (std::size_t i = 0; i < lossy.data.size(); ++i) CHECK(std::fabs(lossy.data[i] - smooth.data[i]) <= 3.0f / 255);
  CHECK_THROWS_WITH(encode_image(smooth, "exr"), Catch::Contains("only png and jpg"));
  CHECK_THROWS_WITH(encode_image(smooth, "jpg", 0), Catch::Contains("JPEG quality"));
  CHECK_THROWS_WITH(decode_image("", "the frame"), Catch::Contains("no bytes"));
  CHECK_THROWS_WITH(decode_image("GIF89a....", "the frame"), Catch::Contains("neither PNG nor JPEG"));
  CHECK_THROWS_WITH(decode_image(jpeg.substr(0, 40), "the frame"), Catch::Contains("cannot decode the frame"));
  Image nan_image = smooth;
  nan_image.data[5] = std::nanf("");
  CHECK_THROWS_WITH(encode_image(nan_image, "png"), Catch::Contains("NaN"));
}
