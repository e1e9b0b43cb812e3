// COLMAP sparse models as COLMAP writes them, text (cameras.txt, images.txt, points3D.txt) or binary
// (cameras.bin, images.bin, points3D.bin): parsed as stored, in COLMAP's conventions (world-to-camera
// poses, OpenCV camera axes x right, y down, z forward, pixel centres at +0.5 like nerfcl's).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "nerfcl/data/scene.h"

namespace nerfcl {

struct ColmapCamera {
  std::int64_t id = 0;
  std::string model;  // SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, ... (COLMAP's names)
  int width = 0, height = 0;
  std::vector<double> params;  // in the model's order
};
struct ColmapImage {
  std::int64_t id = 0;
  std::array<double, 4> rotation{};     // world-to-camera unit quaternion (w, x, y, z)
  std::array<double, 3> translation{};  // world-to-camera translation
  std::int64_t camera_id = 0;
  std::string name;  // path relative to the images folder
};
struct ColmapPoint {
  std::array<double, 3> position{};
  std::vector<std::int64_t> image_ids;  // the images that observe it (its track)
};
struct ColmapModel {
  std::vector<ColmapCamera> cameras;
  std::vector<ColmapImage> images;
  std::vector<ColmapPoint> points;
  bool has_points = false;  // points3D.* was present
  std::string folder;       // the model folder read
  bool binary = false;
};

// Parsers of one file each; `source` prefixes every error. Text: '#' comment lines, blank lines skipped;
// images.txt has two lines per image (the second, its 2-D points, is not used). Binary: little-endian
// as COLMAP writes it; every count is checked against the bytes left before anything is allocated.
std::vector<ColmapCamera> parse_colmap_cameras_text(const std::string& text, const std::string& source);
std::vector<ColmapImage> parse_colmap_images_text(const std::string& text, const std::string& source);
std::vector<ColmapPoint> parse_colmap_points_text(const std::string& text, const std::string& source);
std::vector<ColmapCamera> parse_colmap_cameras_binary(const std::vector<std::uint8_t>& bytes,
                                                      const std::string& source);
std::vector<ColmapImage> parse_colmap_images_binary(const std::vector<std::uint8_t>& bytes, const std::string& source);
std::vector<ColmapPoint> parse_colmap_points_binary(const std::vector<std::uint8_t>& bytes, const std::string& source);

// The number of parameters of a COLMAP camera model, or -1 for a name COLMAP does not have.
int colmap_model_parameter_count(const std::string& model);
// COLMAP's model id (cameras.bin) -> name; throws Error for an unknown id.
std::string colmap_model_name(int model_id);

// Pinhole intrinsics and OpenCV lens of a camera: SIMPLE_PINHOLE (f cx cy), PINHOLE (fx fy cx cy),
// SIMPLE_RADIAL (f cx cy k), RADIAL (f cx cy k1 k2), OPENCV (fx fy cx cy k1 k2 p1 p2). Other models (the
// fisheyes, FULL_OPENCV, FOV, THIN_PRISM) throw an Error naming the model and the supported ones.
Intrinsics colmap_intrinsics(const ColmapCamera& camera, const std::string& source);

// The model folder of a scene folder: <folder>/sparse/0, <folder>/sparse or <folder> itself, the first that
// holds cameras.bin or cameras.txt; empty when none does.
std::string find_colmap_model_folder(const std::string& scene_folder);
// Reads cameras, images and (when present) points3D from a model folder, binary when cameras.bin exists.
// Checks that every image's camera exists.
ColmapModel read_colmap_model(const std::string& model_folder);

}  // namespace nerfcl
