// Blender -> transforms.json / COLMAP text conversion (for the three-formats round trip and users who want
// the bundled scenes in another tool's format).
#include "nerfcl/data/scene_convert.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "loader_common.h"
#include "nerfcl/data/blender_loader.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct Frame {
  std::string split, name, image;  // name: "train/r_0"; image: the source file
  std::array<float, 16> camera_to_world;
};

// A unit quaternion (w, x, y, z) of a rotation matrix (row-major), by the largest-diagonal branch so the
// division is never by a small number.
std::array<double, 4> quaternion_of(const std::array<double, 9>& r) {
  const double trace = r[0] + r[4] + r[8];
  std::array<double, 4> q{};
  if (trace > 0) {
    const double s = 2 * std::sqrt(1 + trace);
    q = {0.25 * s, (r[7] - r[5]) / s, (r[2] - r[6]) / s, (r[3] - r[1]) / s};
  } else if (r[0] > r[4] && r[0] > r[8]) {
    const double s = 2 * std::sqrt(1 + r[0] - r[4] - r[8]);
    q = {(r[7] - r[5]) / s, 0.25 * s, (r[1] + r[3]) / s, (r[2] + r[6]) / s};
  } else if (r[4] > r[8]) {
    const double s = 2 * std::sqrt(1 + r[4] - r[0] - r[8]);
    q = {(r[2] - r[6]) / s, (r[1] + r[3]) / s, 0.25 * s, (r[5] + r[7]) / s};
  } else {
    const double s = 2 * std::sqrt(1 + r[8] - r[0] - r[4]);
    q = {(r[3] - r[1]) / s, (r[2] + r[6]) / s, (r[5] + r[7]) / s, 0.25 * s};
  }
  return q;
}

std::string number(double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.17g", v);
  return buffer;
}

void copy_image(const std::string& from, const fs::path& to) {
  std::error_code ec;
  fs::create_directories(to.parent_path(), ec);
  const fs::path temporary = to.string() + ".tmp";
  fs::copy_file(from, temporary, fs::copy_options::overwrite_existing, ec);
  if (!ec) fs::rename(temporary, to, ec);
  if (ec) throw Error("convert: cannot copy '" + from + "' to '" + to.string() + "': " + ec.message());
}

// The camera keys of a TransformsCamera that are set, into object.
void put_camera(const TransformsCamera& camera, json& object) {
  const auto put = [&](const char* key, const std::optional<double>& value) {
    if (value) object[key] = *value;
  };
  put("fl_x", camera.fl_x);
  put("fl_y", camera.fl_y);
  put("camera_angle_x", camera.camera_angle_x);
  put("camera_angle_y", camera.camera_angle_y);
  put("cx", camera.cx);
  put("cy", camera.cy);
  put("w", camera.w);
  put("h", camera.h);
  put("k1", camera.k1);
  put("k2", camera.k2);
  put("k3", camera.k3);
  put("k4", camera.k4);
  put("p1", camera.p1);
  put("p2", camera.p2);
  if (camera.camera_model) object["camera_model"] = *camera.camera_model;
}

}  // namespace

std::string transforms_json_text(const TransformsCamera& camera, const std::vector<TransformsFrame>& frames,
                                 const json& extra) {
  json root = json::object();
  put_camera(camera, root);
  for (const auto& [key, value] : extra.items()) root[key] = value;
  root["frames"] = json::array();
  for (const TransformsFrame& frame : frames) {
    json matrix = json::array();
    for (int r = 0; r < 4; ++r) {
      json row = json::array();
      for (int c = 0; c < 4; ++c) row.push_back(frame.transform_matrix[static_cast<std::size_t>(r * 4 + c)]);
      matrix.push_back(row);
    }
    json out{{"file_path", frame.file_path}, {"transform_matrix", matrix}};
    put_camera(frame.camera, out);
    root["frames"].push_back(out);
  }
  return root.dump(2) + "\n";
}

ConvertReport convert_blender_scene(const std::string& source, const std::string& out_dir, ConvertFormat format) {
  if (!is_blender_scene(source)) throw Error("convert: '" + source + "' is not a Blender scene folder");
  if (out_dir.empty()) throw Error("convert: no output folder given");
  std::error_code ec;
  if (fs::exists(out_dir, ec) && fs::equivalent(out_dir, source, ec))
    throw Error("convert: the output folder is the source folder");
  // A folder holding an earlier scene would be read by whichever description the loaders find first.
  if (fs::exists(out_dir, ec) && !fs::is_empty(out_dir, ec))
    throw Error("convert: the output folder '" + out_dir + "' is not empty");
  std::vector<Frame> frames;
  double camera_angle_x = 0;
  for (const char* split : {"train", "val", "test"}) {
    const std::string path = (fs::path(source) / ("transforms_" + std::string(split) + ".json")).string();
    if (!fs::exists(path, ec)) continue;
    const BlenderTransforms transforms =
        parse_blender_transforms(detail::read_file_text(path, "transforms file"), path);
    if (camera_angle_x == 0) camera_angle_x = transforms.camera_angle_x;
    if (transforms.camera_angle_x != camera_angle_x)
      throw Error("convert: the splits of '" + source + "' have different fields of view");
    for (const BlenderFrame& frame : transforms.frames) {
      const std::string name = blender_view_name(frame.file_path);
      if (fs::path(name).lexically_normal().begin()->string() != split)
        throw Error("convert: frame '" + frame.file_path + "' of " + path + " is not in a " + split + "/ folder");
      frames.push_back({split, name, blender_image_path(source, frame.file_path), frame.transform_matrix});
    }
  }
  if (frames.empty()) throw Error("convert: '" + source + "' has no frames");
  const ImageHeader header = read_image_header(frames.front().image);
  const double focal = focal_from_camera_angle_x(header.width, camera_angle_x);
  fs::create_directories(out_dir, ec);
  if (ec) throw Error("convert: cannot create '" + out_dir + "': " + ec.message());
  ConvertReport report;
  if (format == ConvertFormat::Transforms) {
    TransformsCamera camera;
    camera.camera_model = "PINHOLE";
    camera.w = header.width;
    camera.h = header.height;
    camera.fl_x = focal;
    camera.fl_y = focal;
    camera.cx = 0.5 * header.width;
    camera.cy = 0.5 * header.height;
    json splits;
    for (const char* split : {"train", "val", "test"}) splits[std::string(split) + "_filenames"] = json::array();
    std::vector<TransformsFrame> out_frames;
    for (const Frame& frame : frames) {
      const std::string file = frame.name + fs::path(frame.image).extension().string();
      out_frames.push_back({file, frame.camera_to_world, {}});
      splits[frame.split + "_filenames"].push_back(file);
      copy_image(frame.image, fs::path(out_dir) / file);
    }
    detail::write_text_file((fs::path(out_dir) / "transforms.json").string(),
                            transforms_json_text(camera, out_frames, splits));
  } else {
    const fs::path model = fs::path(out_dir) / "sparse" / "0";
    fs::create_directories(model, ec);
    if (ec) throw Error("convert: cannot create '" + model.string() + "': " + ec.message());
    std::ostringstream cameras, images;
    cameras << "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
    cameras << "1 PINHOLE " << header.width << " " << header.height << " " << number(focal) << " " << number(focal)
            << " " << number(0.5 * header.width) << " " << number(0.5 * header.height) << "\n";
    images << "# Image list with two lines of data per image:\n"
           << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
    for (std::size_t i = 0; i < frames.size(); ++i) {
      const std::array<float, 16>& m = frames[i].camera_to_world;
      // OpenGL camera-to-world -> OpenCV world-to-camera: R_cv = diag(1, -1, -1) R_gl^T, t = -R_cv c.
      std::array<double, 9> r{};
      for (int row = 0; row < 3; ++row)
        for (int col = 0; col < 3; ++col)
          r[static_cast<std::size_t>(row * 3 + col)] =
              (row == 0 ? 1.0 : -1.0) * m[static_cast<std::size_t>(col * 4 + row)];
      const std::array<float, 3> c = camera_center(m);
      const std::array<double, 4> q = quaternion_of(r);
      images << (i + 1) << " " << number(q[0]) << " " << number(q[1]) << " " << number(q[2]) << " " << number(q[3]);
      for (int row = 0; row < 3; ++row)
        images << " " << number(-(r[row * 3] * c[0] + r[row * 3 + 1] * c[1] + r[row * 3 + 2] * c[2]));
      const std::string file = frames[i].name + fs::path(frames[i].image).extension().string();
      images << " 1 " << file << "\n\n";
      copy_image(frames[i].image, fs::path(out_dir) / "images" / file);
    }
    // cameras.txt last: it is what makes the folder a COLMAP scene, so a failure before it leaves none.
    detail::write_text_file((model / "images.txt").string(), images.str());
    detail::write_text_file((model / "cameras.txt").string(), cameras.str());
  }
  report.views_written = static_cast<int>(frames.size());
  return report;
}

}  // namespace nerfcl
