// The lean build's image back-end (stb, src/data/image_io_stb.cpp): the shipped PNGs decode to the levels
// OpenImageIO gives (hashes recorded from the full build), 16-bit PNGs read as value / 65535, readers follow
// the extension and the signature, and the formats only the full build has are refused, naming it, with
// nothing written. (The PNG/JPEG cases of test_image_io.cpp run here too: ctest entry image_io.)
#include <algorithm>
#include <catch2/catch.hpp>
#include <cstdint>

#include "data_test_util.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

namespace {

// FNV-1a over the 8-bit levels (value * 255, exact for 8-bit files) in file order, continuing from hash.
std::uint64_t level_hash(const Image& image, std::uint64_t hash = 1469598103934665603ull) {
  for (float v : image.data) {
    hash ^= static_cast<std::uint64_t>(v * 255.0f + 0.5f);
    hash *= 1099511628211ull;
  }
  return hash;
}

std::uint32_t crc32(const std::vector<std::uint8_t>& bytes, std::size_t begin) {
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::size_t i = begin; i < bytes.size(); ++i) {
    crc ^= bytes[i];
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

void put32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<std::uint8_t>(v >> shift));
}

void put_chunk(std::vector<std::uint8_t>& png, const char* type, const std::vector<std::uint8_t>& data) {
  put32(png, static_cast<std::uint32_t>(data.size()));
  const std::size_t start = png.size();
  png.insert(png.end(), type, type + 4);
  png.insert(png.end(), data.begin(), data.end());
  put32(png, crc32(png, start));  // over type and data
}

// A 16-bit PNG (colour type 2 = RGB, 6 = RGBA, 0 = grey) written by hand: filter 0 rows in one stored
// (uncompressed) deflate block inside a zlib stream, so the file does not come from the codec under test.
std::vector<std::uint8_t> png16(int width, int height, int channels, const std::vector<std::uint16_t>& values) {
  std::vector<std::uint8_t> raw;
  for (int y = 0; y < height; ++y) {
    raw.push_back(0);
    for (int i = 0; i < width * channels; ++i) {
      const std::uint16_t v = values[static_cast<std::size_t>(y * width * channels + i)];
      raw.push_back(static_cast<std::uint8_t>(v >> 8));
      raw.push_back(static_cast<std::uint8_t>(v & 0xFF));
    }
  }
  std::vector<std::uint8_t> z = {0x78, 0x01, 0x01};  // zlib header; final stored block
  const auto n = static_cast<std::uint16_t>(raw.size());
  z.insert(z.end(), {static_cast<std::uint8_t>(n & 0xFF), static_cast<std::uint8_t>(n >> 8),
                     static_cast<std::uint8_t>(~n & 0xFF), static_cast<std::uint8_t>((~n >> 8) & 0xFF)});
  z.insert(z.end(), raw.begin(), raw.end());
  std::uint32_t a = 1, b = 0;  // Adler-32 of the uncompressed data
  for (std::uint8_t v : raw) {
    a = (a + v) % 65521;
    b = (b + a) % 65521;
  }
  put32(z, (b << 16) | a);
  std::vector<std::uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  std::vector<std::uint8_t> header;
  put32(header, static_cast<std::uint32_t>(width));
  put32(header, static_cast<std::uint32_t>(height));
  const std::uint8_t colour_type = channels == 4 ? 6 : channels == 3 ? 2 : 0;
  header.insert(header.end(), {16, colour_type, 0, 0, 0});
  put_chunk(png, "IHDR", header);
  put_chunk(png, "IDAT", z);
  put_chunk(png, "IEND", {});
  return png;
}

}  // namespace

TEST_CASE("stb decodes the shipped PNGs to the levels OpenImageIO gives", "[data][image_io][stb]") {
  // Hashes of OpenImageIO's 8-bit read (UnassociatedAlpha) of the same files, taken with the full build's
  // OpenImageIO 2.4. lego_100 was written by OpenImageIO (libpng), fern's images by another encoder.
  struct Case {
    const char* file;
    int width, height, channels;
    std::uint64_t hash;
  };
  for (const Case& c : {Case{"data/lego_100/train/r_0.png", 100, 100, 4, 0x01941616ca658cd6ull},
                        Case{"data/fern/images_8/image000.png", 504, 378, 3, 0x555940e38b6e2093ull}}) {
    const std::string path = std::string(NERFCL_SOURCE_DIR) + "/" + c.file;
    INFO(path);
    const Image image = read_image(path);
    REQUIRE(image.width == c.width);
    REQUIRE(image.height == c.height);
    REQUIRE(image.channels == c.channels);
    CHECK(level_hash(image) == c.hash);
  }
  // Every view of the main job's scene (125 PNGs), in path order, as one hash.
  std::vector<std::string> files;
  for (const char* split : {"train", "test"})
    for (const auto& entry : fs::directory_iterator(std::string(NERFCL_SOURCE_DIR) + "/data/lego_100/" + split))
      if (entry.path().extension() == ".png") files.push_back(entry.path().string());
  std::sort(files.begin(), files.end());
  REQUIRE(files.size() == 125);
  std::uint64_t hash = 1469598103934665603ull;
  for (const std::string& file : files) hash = level_hash(read_image(file), hash);
  CHECK(hash == 0x98768bcb6d4200efull);
}

TEST_CASE("stb reads 16-bit PNGs as value / 65535", "[data][image_io][stb]") {
  TempDir dir;
  for (int channels : {1, 3, 4}) {
    std::vector<std::uint16_t> values;
    std::uint32_t state = 12345u + static_cast<std::uint32_t>(channels);
    for (int i = 0; i < 5 * 3 * channels; ++i) {
      state = state * 1664525u + 1013904223u;  // LCG: seeded levels over the whole 16-bit range
      values.push_back(static_cast<std::uint16_t>(state >> 16));
    }
    values[0] = 0;
    values[1] = 65535;
    const std::string path = dir.str("deep" + std::to_string(channels) + ".png");
    testing::write_bytes(path, png16(5, 3, channels, values));
    const Image image = read_image(path);
    REQUIRE(image.width == 5);
    REQUIRE(image.height == 3);
    REQUIRE(image.channels == channels);
    for (std::size_t i = 0; i < values.size(); ++i) REQUIRE(image.data[i] == static_cast<float>(values[i]) / 65535.0f);
  }
}

TEST_CASE("stb picks the reader by extension and checks the signature", "[data][image_io][stb]") {
  TempDir dir;
  const Image image = testing::random_8bit_image(4, 4, 3, 99);
  write_image(dir.str("a.png"), image);
  fs::copy_file(dir.str("a.png"), dir.str("a.jpg"));
  CHECK_THROWS_WITH(read_image(dir.str("a.jpg")), Catch::Contains("a.jpg") && Catch::Contains("not a JPEG"));
  CHECK(read_image_file_info(dir.str("a.png")).subimages == 1);
  CHECK_THROWS_WITH(read_image_subimage(dir.str("a.png"), 1), Catch::Contains("has no subimage 1"));
}

TEST_CASE("the lean build refuses EXR, TIFF and GIF, naming the full build, and writes nothing",
          "[data][image_io][stb]") {
  TempDir dir;
  const Image image{2, 1, 3, {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f}};
  CHECK_THROWS_WITH(write_image(dir.str("d.exr"), image),
                    Catch::Contains("exr files are written by the full build") && Catch::Contains("-DNERFCL_LEAN=ON"));
  CHECK_THROWS_WITH(write_animated_gif(dir.str("o.gif"), {image}, 10.0f),
                    Catch::Contains("animated GIFs are written by the full build"));
  CHECK(fs::is_empty(dir.str()));  // neither the files nor their temporaries
  for (const char* name : {"d.exr", "d.tif", "o.gif"}) {
    testing::write_text(dir.str(name), "data");
    CHECK_THROWS_WITH(read_image(dir.str(name)), Catch::Contains("are read by the full build"));
  }
  CHECK_THROWS_WITH(read_image_header(dir.str("d.exr")), Catch::Contains("d.exr"));
}
