// transforms.json loader (instant-ngp / nerfstudio): parses the file, resolves each frame's intrinsics and
// lens, maps poses by instant-ngp's scale/offset rule, picks the split and indexes the images.
#include "nerfcl/data/transforms_loader.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <set>

#include "loader_common.h"
#include "nerfcl/data/blender_loader.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string json_path(const std::string& folder) { return (fs::path(folder) / "transforms.json").string(); }

std::optional<double> optional_number(const json& object, const char* key, const std::string& where) {
  const auto it = object.find(key);
  if (it == object.end() || it->is_null()) return std::nullopt;
  return detail::checked_float(*it, where + ": \"" + key + "\"");
}

TransformsCamera read_camera(const json& object, const std::string& where) {
  TransformsCamera camera;
  camera.fl_x = optional_number(object, "fl_x", where);
  camera.fl_y = optional_number(object, "fl_y", where);
  camera.camera_angle_x = optional_number(object, "camera_angle_x", where);
  camera.camera_angle_y = optional_number(object, "camera_angle_y", where);
  camera.cx = optional_number(object, "cx", where);
  camera.cy = optional_number(object, "cy", where);
  camera.w = optional_number(object, "w", where);
  camera.h = optional_number(object, "h", where);
  camera.k1 = optional_number(object, "k1", where);
  camera.k2 = optional_number(object, "k2", where);
  camera.k3 = optional_number(object, "k3", where);
  camera.k4 = optional_number(object, "k4", where);
  camera.p1 = optional_number(object, "p1", where);
  camera.p2 = optional_number(object, "p2", where);
  const auto model = object.find("camera_model");
  if (model != object.end()) {
    if (!model->is_string()) throw Error(where + ": \"camera_model\" is not a string");
    camera.camera_model = model->get<std::string>();
  }
  return camera;
}

std::vector<std::string> read_names(const json& root, const char* key, const std::string& source) {
  std::vector<std::string> names;
  const auto it = root.find(key);
  if (it == root.end()) return names;
  if (!it->is_array()) throw Error(source + ": \"" + key + "\" is not an array of file names");
  for (const json& name : *it) {
    if (!name.is_string()) throw Error(source + ": \"" + key + "\" holds a value that is not a string");
    names.push_back(name.get<std::string>());
  }
  return names;
}

// A frame's key when given, else the file's.
template <typename T>
std::optional<T> either(const std::optional<T>& frame, const std::optional<T>& file) {
  return frame ? frame : file;
}

// file_path normalised for comparison: no leading "./", lexically normal.
std::string normal_file_path(const std::string& file_path) {
  return fs::path(blender_view_name(file_path) + fs::path(file_path).extension().string()).lexically_normal().string();
}

// folder / file_path; without an image extension the first of .png, .jpg, .jpeg that exists (else .png).
std::string frame_image_path(const std::string& folder, const std::string& file_path) {
  const std::string base = (fs::path(folder) / file_path).lexically_normal().string();
  if (detail::has_image_extension(file_path)) return base;
  std::error_code ec;
  for (const char* ext : {".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".JPEG"})
    if (fs::is_regular_file(base + ext, ec)) return base + ext;
  return base + ".png";
}

// Distance from point c to the box (0 inside) and to its farthest corner.
std::array<double, 2> box_distances(const std::array<float, 3>& c, const Aabb& box) {
  double inside = 0, farthest = 0;
  for (int a = 0; a < 3; ++a) {
    const double below = box.lo[a] - c[a], above = c[a] - box.hi[a];
    const double gap = std::max({below, above, 0.0});
    inside += gap * gap;
    const double reach = std::max(std::fabs(c[a] - box.lo[a]), std::fabs(c[a] - box.hi[a]));
    farthest += reach * reach;
  }
  return {std::sqrt(inside), std::sqrt(farthest)};
}

detail::SceneIndex index_transforms(const std::string& folder) {
  const std::string source = json_path(folder);
  const TransformsFile file = parse_transforms_json(detail::read_file_text(source, "transforms file"), source);
  detail::SceneIndex index;
  index.format = SceneFormat::Transforms;
  std::vector<const TransformsFrame*> frames;
  std::vector<std::string> missing;
  std::error_code ec;
  for (const TransformsFrame& frame : file.frames) {
    if (fs::is_regular_file(frame_image_path(folder, frame.file_path), ec))
      frames.push_back(&frame);
    else
      missing.push_back(frame.file_path);
  }
  if (frames.empty())
    throw Error(source + ": none of its " + std::to_string(file.frames.size()) + " frames has an image file (first: '" +
                frame_image_path(folder, file.frames[0].file_path) + "')");
  if (!missing.empty()) {
    std::string list;
    for (std::size_t i = 0; i < missing.size() && i < 5; ++i) list += (i ? ", " : "") + missing[i];
    index.notes.push_back("skipped " + std::to_string(missing.size()) + " of " + std::to_string(file.frames.size()) +
                          " frames whose image file is missing: " + list + (missing.size() > 5 ? ", ..." : ""));
  }
  // nerfstudio orders frames by file name before it splits them; so do we, for every rule.
  std::sort(frames.begin(), frames.end(), [](const TransformsFrame* a, const TransformsFrame* b) {
    return normal_file_path(a->file_path) < normal_file_path(b->file_path);
  });
  const ImageHeader first = read_image_header(frame_image_path(folder, frames[0]->file_path));

  std::map<std::string, std::string> listed;  // normal file path -> split
  for (const auto& [names, split] : {std::pair{&file.train_filenames, "train"}, std::pair{&file.val_filenames, "val"},
                                     std::pair{&file.test_filenames, "test"}})
    for (const std::string& name : *names) listed[normal_file_path(name)] = split;
  std::vector<std::string> splits(frames.size());
  if (!listed.empty()) {
    std::size_t unlisted = 0;
    for (std::size_t i = 0; i < frames.size(); ++i) {
      const auto it = listed.find(normal_file_path(frames[i]->file_path));
      splits[i] = it == listed.end() ? "" : it->second;
      unlisted += it == listed.end();
    }
    index.notes.push_back(
        "split: the file's train_filenames / val_filenames / test_filenames" +
        (unlisted ? "; " + std::to_string(unlisted) + " frames in none of them left out" : std::string()));
  } else {
    // nerfstudio's fraction rule: ceil(0.9 N) train frames at floor(linspace(0, N - 1, n_train)), the rest test.
    const std::size_t n = frames.size();
    const std::size_t n_train = static_cast<std::size_t>(std::ceil(kNerfstudioTrainFraction * static_cast<double>(n)));
    std::fill(splits.begin(), splits.end(), std::string("test"));
    for (std::size_t k = 0; k < n_train; ++k) splits[n_train > 1 ? k * (n - 1) / (n_train - 1) : 0] = "train";
    index.notes.push_back(
        "split: nerfstudio's rule for a file without one (frames by file name, ceil(0.9 N) train at "
        "floor(linspace(0, N - 1)), the other " +
        std::to_string(std::count(splits.begin(), splits.end(), "test")) + " test)");
  }

  const double half = transforms_box_half_extent(file);
  index.bounds = Aabb{{static_cast<float>(-half), static_cast<float>(-half), static_cast<float>(-half)},
                      {static_cast<float>(half), static_cast<float>(half), static_cast<float>(half)}};
  double near = std::numeric_limits<double>::infinity(), far = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (splits[i].empty()) continue;
    const TransformsFrame& frame = *frames[i];
    detail::IndexedView view;
    view.name = blender_view_name(frame.file_path);
    view.image_path = frame_image_path(folder, frame.file_path);
    view.camera_to_world = transforms_pose_to_world(frame.transform_matrix, file);
    validate_camera_to_world(view.camera_to_world, view.name + "' of '" + source);
    view.full = transforms_intrinsics(file.camera, frame.camera, first.width, first.height,
                                      source + ": frame '" + frame.file_path + "'");
    validate_distortion(view.full, view.name);
    view.split = splits[i];
    const std::array<double, 2> reach = box_distances(camera_center(view.camera_to_world), *index.bounds);
    near = std::min(near, reach[0]);
    far = std::max(far, reach[1]);
    index.views.push_back(std::move(view));
  }
  if (index.views.empty()) throw Error(source + ": no frame is in any split");
  // Rays start where the nearest camera meets the box, but no nearer than instant-ngp's near distance;
  // they end at the farthest box corner any camera sees.
  index.near_plane = static_cast<float>(std::max(near, kNgpNearDistance / kNgpDefaultScale));
  index.far_plane = static_cast<float>(far);
  index.notes.push_back("poses: instant-ngp's scale " + std::to_string(file.scale) + " and offset mapped back by " +
                        "its defaults, world = (scale p + offset - 0.5) / 0.33; box [-" + std::to_string(half) + ", " +
                        std::to_string(half) + "]^3 from aabb_scale " + std::to_string(file.aabb_scale) +
                        "; near/far where the cameras meet and leave the box");
  return index;
}

}  // namespace

TransformsFile parse_transforms_json(const std::string& text, const std::string& source) {
  const json root = detail::parse_json_object(text, source);
  TransformsFile file;
  file.camera = read_camera(root, source);
  if (const auto scale = optional_number(root, "scale", source)) file.scale = *scale;
  if (!(file.scale > 0)) throw Error(source + ": \"scale\" must be positive, got " + std::to_string(file.scale));
  const auto offset = root.find("offset");
  if (offset != root.end()) {
    if (!offset->is_array() || offset->size() != 3) throw Error(source + ": \"offset\" is not an array of 3 numbers");
    for (std::size_t a = 0; a < 3; ++a)
      file.offset[a] = detail::checked_float((*offset)[a], source + ": offset[" + std::to_string(a) + "]");
  }
  if (const auto aabb = optional_number(root, "aabb_scale", source)) file.aabb_scale = *aabb;
  if (!(file.aabb_scale >= 1 && file.aabb_scale <= 128))
    throw Error(source + ": \"aabb_scale\" must be in [1, 128], got " + std::to_string(file.aabb_scale));
  file.train_filenames = read_names(root, "train_filenames", source);
  file.val_filenames = read_names(root, "val_filenames", source);
  file.test_filenames = read_names(root, "test_filenames", source);
  const json& frames = detail::json_frames(root, source, "");
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::string where = source + ": frame " + std::to_string(i);
    TransformsFrame out;
    detail::read_frame_pose(frames[i], where, &out.file_path, &out.transform_matrix);
    validate_camera_to_world(out.transform_matrix, out.file_path + "' of '" + source);
    out.camera = read_camera(frames[i], where);
    file.frames.push_back(std::move(out));
  }
  return file;
}

Intrinsics transforms_intrinsics(const TransformsCamera& file, const TransformsCamera& frame, int image_width,
                                 int image_height, const std::string& where) {
  const double w = either(frame.w, file.w).value_or(image_width);
  const double h = either(frame.h, file.h).value_or(image_height);
  if (std::lround(w) != image_width || std::lround(h) != image_height)
    throw Error(where + ": w x h = " + std::to_string(w) + " x " + std::to_string(h) + " but the images are " +
                std::to_string(image_width) + "x" + std::to_string(image_height));
  const auto focal_from_angle = [&](double size, const std::optional<double>& angle, const char* key) {
    if (!(*angle > 0 && *angle < M_PI))
      throw Error(where + ": \"" + key + "\" must be in (0, pi) radians, got " + std::to_string(*angle));
    return 0.5 * size / std::tan(0.5 * *angle);
  };
  const std::optional<double> fl_x = either(frame.fl_x, file.fl_x), fl_y = either(frame.fl_y, file.fl_y);
  const std::optional<double> angle_x = either(frame.camera_angle_x, file.camera_angle_x);
  const std::optional<double> angle_y = either(frame.camera_angle_y, file.camera_angle_y);
  if (!fl_x && !angle_x) throw Error(where + ": no focal length (fl_x or camera_angle_x)");
  Intrinsics k;
  k.width = image_width;
  k.height = image_height;
  k.fx = static_cast<float>(fl_x ? *fl_x : focal_from_angle(w, angle_x, "camera_angle_x"));
  k.fy = static_cast<float>(fl_y ? *fl_y : angle_y ? focal_from_angle(h, angle_y, "camera_angle_y") : k.fx);
  k.cx = static_cast<float>(either(frame.cx, file.cx).value_or(0.5 * w));
  k.cy = static_cast<float>(either(frame.cy, file.cy).value_or(0.5 * h));
  if (!(k.fx > 0 && k.fy > 0))
    throw Error(where + ": focal lengths must be positive (fx " + std::to_string(k.fx) + ", fy " +
                std::to_string(k.fy) + ")");
  const std::string model = either(frame.camera_model, file.camera_model).value_or("OPENCV");
  if (model == "PINHOLE") return k;
  if (model != "OPENCV")
    throw Error(where + ": camera_model '" + model + "' is not supported (PINHOLE or OPENCV; fisheye and " +
                "equirectangular lenses are not)");
  for (const auto& [value, name] :
       {std::pair{either(frame.k3, file.k3), "k3"}, std::pair{either(frame.k4, file.k4), "k4"}})
    if (value && *value != 0.0)
      throw Error(where + ": distortion " + name + " = " + std::to_string(*value) +
                  " is not supported (OPENCV k1 k2 p1 p2 only)");
  k.k1 = static_cast<float>(either(frame.k1, file.k1).value_or(0));
  k.k2 = static_cast<float>(either(frame.k2, file.k2).value_or(0));
  k.p1 = static_cast<float>(either(frame.p1, file.p1).value_or(0));
  k.p2 = static_cast<float>(either(frame.p2, file.p2).value_or(0));
  return k;
}

std::array<float, 16> transforms_pose_to_world(const std::array<float, 16>& pose, const TransformsFile& file) {
  std::array<float, 16> out = pose;
  for (int r = 0; r < 3; ++r)
    out[static_cast<std::size_t>(r * 4 + 3)] = static_cast<float>(
        (file.scale * pose[static_cast<std::size_t>(r * 4 + 3)] + file.offset[static_cast<std::size_t>(r)] - 0.5) /
        kNgpDefaultScale);
  return out;
}

double transforms_box_half_extent(const TransformsFile& file) { return 0.5 * file.aabb_scale / kNgpDefaultScale; }

bool is_transforms_scene(const std::string& folder) {
  std::error_code ec;
  return fs::is_regular_file(json_path(folder), ec);
}

Scene load_transforms_scene(const std::string& folder, const LoadOptions& options) {
  return detail::load_indexed_scene(folder, index_transforms(folder), options);
}

SceneSummary inspect_transforms_scene(const std::string& folder, const LoadOptions& options) {
  return detail::summarize_indexed_scene(folder, index_transforms(folder), options);
}

}  // namespace nerfcl
