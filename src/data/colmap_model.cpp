// COLMAP sparse-model parsers (text and binary) and the camera models nerfcl's ray kernel supports.
#include "nerfcl/data/colmap_model.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include "loader_common.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;

// COLMAP's camera models in the order of their ids (colmap/src/colmap/sensor/models.h), with their
// parameter counts.
struct ModelInfo {
  const char* name;
  int parameters;
};
constexpr ModelInfo kModels[] = {{"SIMPLE_PINHOLE", 3},
                                 {"PINHOLE", 4},
                                 {"SIMPLE_RADIAL", 4},
                                 {"RADIAL", 5},
                                 {"OPENCV", 8},
                                 {"OPENCV_FISHEYE", 8},
                                 {"FULL_OPENCV", 12},
                                 {"FOV", 5},
                                 {"SIMPLE_RADIAL_FISHEYE", 4},
                                 {"RADIAL_FISHEYE", 5},
                                 {"THIN_PRISM_FISHEYE", 12}};

// Lines of a text model without comments and blank lines, each with its 1-based line number.
std::vector<std::pair<int, std::string>> content_lines(const std::string& text) {
  std::vector<std::pair<int, std::string>> lines;
  std::istringstream stream(text);
  std::string line;
  int number = 0;
  while (std::getline(stream, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    lines.emplace_back(number, line);
  }
  return lines;
}

// Whitespace-separated fields of a line, read as numbers with the line named in errors.
class Fields {
 public:
  Fields(const std::string& line, std::string where) : stream_(line), where_(std::move(where)) {}
  double number(const char* what) {
    std::string token = next(what);
    char* end = nullptr;
    const double v = std::strtod(token.c_str(), &end);
    if (end != token.c_str() + token.size() || !std::isfinite(v))
      throw Error(where_ + ": " + what + " '" + token + "' is not a finite number");
    return v;
  }
  std::int64_t integer(const char* what) {
    const double v = number(what);
    if (v != std::floor(v) || std::fabs(v) > 9.0e15) throw Error(where_ + ": " + what + " is not an integer");
    return static_cast<std::int64_t>(v);
  }
  std::string next(const char* what) {
    std::string token;
    if (!(stream_ >> token)) throw Error(where_ + ": missing " + what);
    return token;
  }
  bool done() {
    std::string rest;
    return !(stream_ >> rest);
  }
  // The next token when there is one.
  bool maybe_next(std::string* token) { return static_cast<bool>(stream_ >> *token); }
  // The rest of the line after the current position, without surrounding blanks (names may hold spaces).
  std::string rest(const char* what) {
    std::string rest;
    std::getline(stream_ >> std::ws, rest);
    while (!rest.empty() && (rest.back() == ' ' || rest.back() == '\t')) rest.pop_back();
    if (rest.empty()) throw Error(where_ + ": missing " + what);
    return rest;
  }

 private:
  std::istringstream stream_;
  std::string where_;
};

void check_camera(const ColmapCamera& camera, const std::string& where) {
  const int expected = colmap_model_parameter_count(camera.model);
  if (expected < 0) throw Error(where + ": unknown camera model '" + camera.model + "'");
  if (static_cast<int>(camera.params.size()) != expected)
    throw Error(where + ": camera model " + camera.model + " has " + std::to_string(expected) + " parameters, got " +
                std::to_string(camera.params.size()));
  if (camera.width < 1 || camera.height < 1 || static_cast<long long>(camera.width) * camera.height > kMaxImagePixels)
    throw Error(where + ": image size " + std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                " is out of range");
}

void check_quaternion(const ColmapImage& image, const std::string& where) {
  const auto& q = image.rotation;
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(std::fabs(norm - 1.0) < 1e-3))
    throw Error(where + ": rotation quaternion has norm " + std::to_string(norm) + ", expected 1");
  if (image.name.empty()) throw Error(where + ": image has no name");
}

// Little-endian reader over a byte vector; every read checks the bytes left.
class ByteReader {
 public:
  ByteReader(const std::vector<std::uint8_t>& bytes, std::string source) : bytes_(bytes), source_(std::move(source)) {}
  template <typename T>
  T read(const char* what) {
    if (bytes_.size() - offset_ < sizeof(T))
      throw Error(source_ + ": truncated at byte " + std::to_string(offset_) + " (reading " + what + ")");
    T value;
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));  // the hosts nerfcl builds on are little-endian
    offset_ += sizeof(T);
    return value;
  }
  double finite(const char* what) {
    const double v = read<double>(what);
    if (!std::isfinite(v)) throw Error(source_ + ": " + what + " is not finite (byte " + std::to_string(offset_) + ")");
    return v;
  }
  // A count of records of at least `record_bytes` each: larger than what is left is an error, not an allocation.
  std::uint64_t count(const char* what, std::size_t record_bytes) {
    const std::uint64_t n = read<std::uint64_t>(what);
    if (n > (bytes_.size() - offset_) / record_bytes)
      throw Error(source_ + ": " + what + " " + std::to_string(n) + " does not fit the " +
                  std::to_string(bytes_.size() - offset_) + " bytes left");
    return n;
  }
  std::string string(const char* what) {
    const auto* begin = bytes_.data() + offset_;
    const void* end = std::memchr(begin, '\0', bytes_.size() - offset_);
    if (!end) throw Error(source_ + ": unterminated " + what);
    std::string s(reinterpret_cast<const char*>(begin), static_cast<const std::uint8_t*>(end) - begin);
    offset_ += s.size() + 1;
    return s;
  }
  void skip(std::uint64_t bytes, const char* what) {
    if (bytes > bytes_.size() - offset_) throw Error(source_ + ": truncated (skipping " + what + ")");
    offset_ += bytes;
  }
  void expect_end() const {
    if (offset_ != bytes_.size())
      throw Error(source_ + ": " + std::to_string(bytes_.size() - offset_) + " bytes after the last record");
  }
  std::size_t offset() const { return offset_; }

 private:
  const std::vector<std::uint8_t>& bytes_;
  std::string source_;
  std::size_t offset_ = 0;
};

std::string file_in(const std::string& folder, const std::string& name) { return (fs::path(folder) / name).string(); }

}  // namespace

int colmap_model_parameter_count(const std::string& model) {
  for (const ModelInfo& info : kModels)
    if (model == info.name) return info.parameters;
  return -1;
}

std::string colmap_model_name(int model_id) {
  if (model_id < 0 || model_id >= static_cast<int>(std::size(kModels)))
    throw Error("unknown COLMAP camera model id " + std::to_string(model_id));
  return kModels[model_id].name;
}

std::vector<ColmapCamera> parse_colmap_cameras_text(const std::string& text, const std::string& source) {
  std::vector<ColmapCamera> cameras;
  for (const auto& [number, line] : content_lines(text)) {
    const std::string where = source + ":" + std::to_string(number);
    Fields fields(line, where);
    ColmapCamera camera;
    camera.id = fields.integer("CAMERA_ID");
    camera.model = fields.next("MODEL");
    const std::int64_t width = fields.integer("WIDTH"), height = fields.integer("HEIGHT");
    if (width < 1 || height < 1 || width > (1 << 20) || height > (1 << 20))
      throw Error(where + ": image size " + std::to_string(width) + "x" + std::to_string(height) + " is out of range");
    camera.width = static_cast<int>(width);
    camera.height = static_cast<int>(height);
    const int count = colmap_model_parameter_count(camera.model);
    if (count < 0) throw Error(where + ": unknown camera model '" + camera.model + "'");
    for (int p = 0; p < count; ++p) camera.params.push_back(fields.number("PARAMS"));
    if (!fields.done()) throw Error(where + ": more parameters than " + camera.model + " has");
    check_camera(camera, where);
    cameras.push_back(std::move(camera));
  }
  return cameras;
}

std::vector<ColmapImage> parse_colmap_images_text(const std::string& text, const std::string& source) {
  // Two lines per image (COLMAP writes the second even when it is empty): the image line, then its 2-D
  // points as (X, Y, POINT3D_ID) triples. The points line is checked to be such triples, so a file that
  // drops it is an error rather than every second image lost.
  std::vector<ColmapImage> images;
  std::istringstream stream(text);
  std::string line;
  int number = 0;
  bool expect_points = false;
  while (std::getline(stream, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::size_t first = line.find_first_not_of(" \t");
    if (first != std::string::npos && line[first] == '#') continue;
    if (expect_points) {  // POINTS2D[] as (X, Y, POINT3D_ID): only checked, not used
      expect_points = false;
      Fields points(line, source + ":" + std::to_string(number));
      std::size_t count = 0;
      for (std::string token; points.maybe_next(&token); ++count) {
        char* end = nullptr;
        std::strtod(token.c_str(), &end);
        if (end != token.c_str() + token.size())
          throw Error(source + ":" + std::to_string(number) + ": the 2-D points line of image '" + images.back().name +
                      "' holds '" + token + "', not a number (is the points line missing?)");
      }
      if (count % 3 != 0)
        throw Error(source + ":" + std::to_string(number) + ": the 2-D points line of image '" + images.back().name +
                    "' is not (X, Y, POINT3D_ID) triples (is the points line missing?)");
      continue;
    }
    if (first == std::string::npos) continue;
    const std::string where = source + ":" + std::to_string(number);
    Fields fields(line, where);
    ColmapImage image;
    image.id = fields.integer("IMAGE_ID");
    for (double& q : image.rotation) q = fields.number("QW QX QY QZ");
    for (double& t : image.translation) t = fields.number("TX TY TZ");
    image.camera_id = fields.integer("CAMERA_ID");
    image.name = fields.rest("NAME");
    check_quaternion(image, where);
    images.push_back(std::move(image));
    expect_points = true;
  }
  return images;
}

std::vector<ColmapPoint> parse_colmap_points_text(const std::string& text, const std::string& source) {
  std::vector<ColmapPoint> points;
  for (const auto& [number, line] : content_lines(text)) {
    const std::string where = source + ":" + std::to_string(number);
    Fields fields(line, where);
    ColmapPoint point;
    fields.integer("POINT3D_ID");
    for (double& x : point.position) x = fields.number("X Y Z");
    for (int c = 0; c < 3; ++c) fields.integer("R G B");
    fields.number("ERROR");
    // TRACK[] as (IMAGE_ID, POINT2D_IDX) pairs up to the end of the line.
    for (std::string id; fields.maybe_next(&id);) {
      Fields pair(id, where);
      point.image_ids.push_back(pair.integer("IMAGE_ID"));
      fields.integer("POINT2D_IDX of a track pair");
    }
    points.push_back(std::move(point));
  }
  return points;
}

std::vector<ColmapCamera> parse_colmap_cameras_binary(const std::vector<std::uint8_t>& bytes,
                                                      const std::string& source) {
  ByteReader reader(bytes, source);
  // A camera record: id (4), model (4), width (8), height (8), then at least 3 doubles.
  const std::uint64_t n = reader.count("camera count", 24 + 3 * 8);
  std::vector<ColmapCamera> cameras;
  for (std::uint64_t i = 0; i < n; ++i) {
    const std::string where = source + ": camera " + std::to_string(i);
    ColmapCamera camera;
    camera.id = reader.read<std::int32_t>("CAMERA_ID");
    const int model_id = reader.read<std::int32_t>("MODEL_ID");
    if (model_id < 0 || model_id >= static_cast<int>(std::size(kModels)))
      throw Error(where + ": unknown camera model id " + std::to_string(model_id));
    camera.model = kModels[model_id].name;
    const std::uint64_t width = reader.read<std::uint64_t>("WIDTH"), height = reader.read<std::uint64_t>("HEIGHT");
    if (width > (1u << 20) || height > (1u << 20))
      throw Error(where + ": image size " + std::to_string(width) + "x" + std::to_string(height) + " is out of range");
    camera.width = static_cast<int>(width);
    camera.height = static_cast<int>(height);
    for (int p = 0; p < kModels[model_id].parameters; ++p) camera.params.push_back(reader.finite("PARAMS"));
    check_camera(camera, where);
    cameras.push_back(std::move(camera));
  }
  reader.expect_end();
  return cameras;
}

std::vector<ColmapImage> parse_colmap_images_binary(const std::vector<std::uint8_t>& bytes, const std::string& source) {
  ByteReader reader(bytes, source);
  // An image record: id (4), 7 doubles, camera id (4), a name of at least 1 byte, a point count (8).
  const std::uint64_t n = reader.count("image count", 4 + 56 + 4 + 1 + 8);
  std::vector<ColmapImage> images;
  for (std::uint64_t i = 0; i < n; ++i) {
    const std::string where = source + ": image " + std::to_string(i);
    ColmapImage image;
    image.id = reader.read<std::int32_t>("IMAGE_ID");
    for (double& q : image.rotation) q = reader.finite("QVEC");
    for (double& t : image.translation) t = reader.finite("TVEC");
    image.camera_id = reader.read<std::int32_t>("CAMERA_ID");
    image.name = reader.string("NAME");
    const std::uint64_t points = reader.count("2-D point count", 24);
    reader.skip(points * 24, "2-D points");  // (x, y, point3D_id): not used
    check_quaternion(image, where);
    images.push_back(std::move(image));
  }
  reader.expect_end();
  return images;
}

std::vector<ColmapPoint> parse_colmap_points_binary(const std::vector<std::uint8_t>& bytes, const std::string& source) {
  ByteReader reader(bytes, source);
  // A point record: id (8), xyz (24), rgb (3), error (8), track length (8).
  const std::uint64_t n = reader.count("point count", 8 + 24 + 3 + 8 + 8);
  std::vector<ColmapPoint> points;
  points.reserve(n);
  for (std::uint64_t i = 0; i < n; ++i) {
    ColmapPoint point;
    reader.read<std::uint64_t>("POINT3D_ID");
    for (double& x : point.position) x = reader.finite("XYZ");
    reader.skip(3, "RGB");
    reader.read<double>("ERROR");
    const std::uint64_t track = reader.count("track length", 8);
    point.image_ids.reserve(track);
    for (std::uint64_t t = 0; t < track; ++t) {
      point.image_ids.push_back(reader.read<std::int32_t>("IMAGE_ID"));
      reader.read<std::int32_t>("POINT2D_IDX");
    }
    points.push_back(std::move(point));
  }
  reader.expect_end();
  return points;
}

Intrinsics colmap_intrinsics(const ColmapCamera& camera, const std::string& source) {
  const std::vector<double>& p = camera.params;
  Intrinsics k;
  k.width = camera.width;
  k.height = camera.height;
  const auto set = [&](double fx, double fy, double cx, double cy) {
    k.fx = static_cast<float>(fx);
    k.fy = static_cast<float>(fy);
    k.cx = static_cast<float>(cx);
    k.cy = static_cast<float>(cy);
  };
  if (camera.model == "SIMPLE_PINHOLE") {
    set(p[0], p[0], p[1], p[2]);
  } else if (camera.model == "PINHOLE") {
    set(p[0], p[1], p[2], p[3]);
  } else if (camera.model == "SIMPLE_RADIAL") {
    set(p[0], p[0], p[1], p[2]);
    k.k1 = static_cast<float>(p[3]);
  } else if (camera.model == "RADIAL") {
    set(p[0], p[0], p[1], p[2]);
    k.k1 = static_cast<float>(p[3]);
    k.k2 = static_cast<float>(p[4]);
  } else if (camera.model == "OPENCV") {
    set(p[0], p[1], p[2], p[3]);
    k.k1 = static_cast<float>(p[4]);
    k.k2 = static_cast<float>(p[5]);
    k.p1 = static_cast<float>(p[6]);
    k.p2 = static_cast<float>(p[7]);
  } else {
    throw Error(source + ": camera " + std::to_string(camera.id) + " uses the " + camera.model +
                " model; supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV");
  }
  if (!(k.fx > 0 && k.fy > 0))
    throw Error(source + ": camera " + std::to_string(camera.id) + " has a non-positive focal length");
  return k;
}

std::string find_colmap_model_folder(const std::string& scene_folder) {
  std::error_code ec;
  for (const fs::path& folder :
       {fs::path(scene_folder) / "sparse" / "0", fs::path(scene_folder) / "sparse", fs::path(scene_folder)})
    if (fs::is_regular_file(folder / "cameras.bin", ec) || fs::is_regular_file(folder / "cameras.txt", ec))
      return folder.string();
  return "";
}

ColmapModel read_colmap_model(const std::string& model_folder) {
  ColmapModel model;
  model.folder = model_folder;
  std::error_code ec;
  model.binary = fs::is_regular_file(file_in(model_folder, "cameras.bin"), ec);
  if (model.binary) {
    const std::string cameras = file_in(model_folder, "cameras.bin"), images = file_in(model_folder, "images.bin");
    model.cameras = parse_colmap_cameras_binary(detail::read_file_bytes(cameras, "COLMAP cameras"), cameras);
    model.images = parse_colmap_images_binary(detail::read_file_bytes(images, "COLMAP images"), images);
    const std::string points = file_in(model_folder, "points3D.bin");
    model.has_points = fs::is_regular_file(points, ec);
    if (model.has_points)
      model.points = parse_colmap_points_binary(detail::read_file_bytes(points, "COLMAP points"), points);
  } else {
    const std::string cameras = file_in(model_folder, "cameras.txt"), images = file_in(model_folder, "images.txt");
    model.cameras = parse_colmap_cameras_text(detail::read_file_text(cameras, "COLMAP cameras"), cameras);
    model.images = parse_colmap_images_text(detail::read_file_text(images, "COLMAP images"), images);
    const std::string points = file_in(model_folder, "points3D.txt");
    model.has_points = fs::is_regular_file(points, ec);
    if (model.has_points)
      model.points = parse_colmap_points_text(detail::read_file_text(points, "COLMAP points"), points);
  }
  if (model.cameras.empty()) throw Error("COLMAP model '" + model_folder + "' has no cameras");
  if (model.images.empty()) throw Error("COLMAP model '" + model_folder + "' has no registered images");
  std::set<std::int64_t> camera_ids, image_ids;
  for (const ColmapCamera& camera : model.cameras)
    if (!camera_ids.insert(camera.id).second)
      throw Error("COLMAP model '" + model_folder + "': camera id " + std::to_string(camera.id) + " appears twice");
  for (const ColmapImage& image : model.images) {
    if (!camera_ids.count(image.camera_id))
      throw Error("COLMAP model '" + model_folder + "': image '" + image.name + "' refers to camera " +
                  std::to_string(image.camera_id) + ", which the model does not have");
    if (!image_ids.insert(image.id).second)
      throw Error("COLMAP model '" + model_folder + "': image id " + std::to_string(image.id) + " appears twice");
  }
  return model;
}

}  // namespace nerfcl
