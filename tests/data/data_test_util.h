// Helpers for the data tests: a self-deleting temp folder, small file writers, synthetic Blender /
// LLFF / npz scenes with known 8-bit pixels, and running the nerfcl binary.
#pragma once

#include <sys/wait.h>

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "nerfcl/data/image_io.h"
#include "nerfcl/data/npy.h"
#include "nerfcl/data/npz.h"
#include "support/shared_data.h"
#include "support/test_context.h"

namespace nerfcl::testing {

namespace fs = std::filesystem;

// A fresh folder under the system temp dir, removed with everything in it at scope exit.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "nerfcl-data-test-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  std::string str(const std::string& relative = "") const {
    return relative.empty() ? path_.string() : (path_ / relative).string();
  }

 private:
  fs::path path_;
};

inline void write_bytes(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}
inline void write_text(const std::string& path, const std::string& text) {
  write_bytes(path, std::vector<std::uint8_t>(text.begin(), text.end()));
}
inline std::vector<std::uint8_t> read_bytes(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  return std::vector<std::uint8_t>((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
}

// An image whose values are exact 8-bit levels k / 255 (so a PNG round trip is lossless); the levels
// come from a seeded generator and are returned in `levels`.
inline Image random_8bit_image(int width, int height, int channels, std::uint32_t seed,
                               std::vector<int>* levels = nullptr) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> dist(0, 255);
  Image image{width, height, channels, {}};
  image.data.resize(static_cast<std::size_t>(width) * height * channels);
  if (levels) levels->resize(image.data.size());
  for (std::size_t i = 0; i < image.data.size(); ++i) {
    int k = dist(rng);
    if (channels == 4 && i % 4 == 3 && i % 7 == 0) k = 0;     // some fully transparent pixels
    if (channels == 4 && i % 4 == 3 && i % 11 == 0) k = 255;  // and some opaque ones
    image.data[i] = static_cast<float>(k) / 255.0f;
    if (levels) (*levels)[i] = k;
  }
  return image;
}

// Row-major 4x4 camera-to-world: rotation about the y axis by `angle`, camera centre (tx, ty, tz).
inline std::array<float, 16> test_pose(double angle, float tx, float ty, float tz) {
  const float c = static_cast<float>(std::cos(angle)), s = static_cast<float>(std::sin(angle));
  return {c, 0, s, tx, 0, 1, 0, ty, -s, 0, c, tz, 0, 0, 0, 1};
}

// Enough digits that float -> text -> double -> float is exact.
inline std::string number_text(double value) {
  char buffer[40];
  std::snprintf(buffer, sizeof(buffer), "%.17g", value);
  return buffer;
}

inline std::string matrix_json(const std::array<float, 16>& m) {
  std::string text = "[";
  for (int r = 0; r < 4; ++r) {
    text += r ? ", [" : "[";
    for (int c = 0; c < 4; ++c) text += (c ? ", " : "") + number_text(m[r * 4 + c]);
    text += "]";
  }
  return text + "]";
}

// transforms JSON text for frames "./<split>/r_<i>" with the given poses.
inline std::string transforms_json(double camera_angle_x, const std::string& split,
                                   const std::vector<std::array<float, 16>>& poses) {
  std::string text = "{\"camera_angle_x\": " + number_text(camera_angle_x) + ", \"frames\": [";
  for (std::size_t i = 0; i < poses.size(); ++i) {
    text += (i ? ", " : "") + std::string("{\"file_path\": \"./") + split + "/r_" + std::to_string(i) +
            "\", \"rotation\": 0.1, \"transform_matrix\": " + matrix_json(poses[i]) + "}";
  }
  return text + "]}";
}

// A small Blender scene: `train` and `test` frames of width x height RGBA with random 8-bit levels
// (seed + frame index); no val split. Returns the images written, train first.
inline std::vector<Image> make_blender_scene(const std::string& folder, int train, int test, int width, int height,
                                             double camera_angle_x = 0.69111120700836) {
  std::vector<Image> images;
  for (const auto& [split, count] : {std::pair<std::string, int>{"train", train}, {"test", test}}) {
    if (count == 0) continue;
    std::vector<std::array<float, 16>> poses;
    for (int i = 0; i < count; ++i) {
      poses.push_back(test_pose(0.3 * i + (split == "test" ? 0.05 : 0.0), 0.1f * i, 0.5f, 4.0f));
      Image image = random_8bit_image(width, height, 4, 1000u + static_cast<std::uint32_t>(images.size()));
      fs::create_directories(fs::path(folder) / split);
      write_image((fs::path(folder) / split / ("r_" + std::to_string(i) + ".png")).string(), image);
      images.push_back(image);
    }
    write_text((fs::path(folder) / ("transforms_" + split + ".json")).string(),
               transforms_json(camera_angle_x, split, poses));
  }
  return images;
}

inline std::string shared_data_dir() { return shared_data_root(); }
// support/shared_data.h: true when ../shared/data holds `relative`; a missing one fails in CI, else warns.
inline bool have_shared(const std::string& relative) { return have_shared_data(relative); }
inline std::string source_dir() { return NERFCL_SOURCE_DIR; }

}  // namespace nerfcl::testing
