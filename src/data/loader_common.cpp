// Shared loader machinery: view selection, a small parallel-for for image decoding, View assembly
// (composite -> downscale -> intrinsics -> validate) and whole-file reads with clear errors.
#include "loader_common.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <thread>

#include "nerfcl/data/conventions.h"
#include "nerfcl/data/image_ops.h"
#include "nerfcl/util/error.h"

namespace nerfcl::detail {

bool split_requested(const LoadOptions& options, const std::string& split) {
  return std::find(options.splits.begin(), options.splits.end(), split) != options.splits.end();
}

std::vector<std::size_t> views_kept(const LoadOptions& options, std::size_t available) {
  const std::size_t every = static_cast<std::size_t>(std::max(1, options.view_every));
  std::vector<std::size_t> kept;
  for (std::size_t i = 0; i < available; i += every) kept.push_back(i);
  if (options.max_views_per_split > 0 && kept.size() > static_cast<std::size_t>(options.max_views_per_split))
    kept.resize(static_cast<std::size_t>(options.max_views_per_split));
  return kept;
}

void parallel_for(std::size_t count, int threads, const std::function<void(std::size_t)>& fn) {
  if (count == 0) return;
  std::size_t workers = threads > 0 ? static_cast<std::size_t>(threads)
                                    : std::min<std::size_t>(8, std::max(1u, std::thread::hardware_concurrency()));
  workers = std::min(workers, count);
  std::vector<std::exception_ptr> errors(count);
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  auto work = [&] {
    // After the first failure no new items start (the scene is lost anyway); running ones finish.
    for (std::size_t i = next++; i < count && !failed; i = next++) {
      try {
        fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
        failed = true;
      }
    }
  };
  if (workers <= 1) {
    work();
  } else {
    std::vector<std::thread> pool;
    for (std::size_t t = 0; t < workers; ++t) pool.emplace_back(work);
    for (std::thread& thread : pool) thread.join();
  }
  for (const std::exception_ptr& error : errors)
    if (error) std::rethrow_exception(error);
}

Intrinsics centered_intrinsics(int width, int height, double focal) {
  Intrinsics intrinsics;
  intrinsics.width = width;
  intrinsics.height = height;
  intrinsics.fx = static_cast<float>(focal);
  intrinsics.fy = static_cast<float>(focal);
  intrinsics.cx = 0.5f * static_cast<float>(width);
  intrinsics.cy = 0.5f * static_cast<float>(height);
  return intrinsics;
}

Intrinsics downscaled_intrinsics(const Intrinsics& full, int factor, const std::string& what) {
  if (factor < 1 || factor > kMaxDownscale)
    throw Error("downscale must be in [1, " + std::to_string(kMaxDownscale) + "], got " + std::to_string(factor));
  if (factor > full.width || factor > full.height)
    throw Error(what + ": downscale " + std::to_string(factor) + " is larger than the image size " +
                std::to_string(full.width) + "x" + std::to_string(full.height));
  if (full.width % factor != 0 || full.height % factor != 0)
    throw Error(what + ": downscale " + std::to_string(factor) + " does not divide the image size " +
                std::to_string(full.width) + "x" + std::to_string(full.height));
  // With pixel centres (conventions.h) continuous coordinates simply divide by the factor.
  Intrinsics out = full;
  out.width = full.width / factor;
  out.height = full.height / factor;
  out.fx = full.fx / static_cast<float>(factor);
  out.fy = full.fy / static_cast<float>(factor);
  out.cx = full.cx / static_cast<float>(factor);
  out.cy = full.cy / static_cast<float>(factor);
  return out;
}

void require_same_size(const std::string& name, int width, int height, const std::string& reference_name,
                       int reference_width, int reference_height) {
  if (width != reference_width || height != reference_height)
    throw Error("frames with different image sizes: '" + name + "' is " + std::to_string(width) + "x" +
                std::to_string(height) + " but '" + reference_name + "' is " + std::to_string(reference_width) + "x" +
                std::to_string(reference_height));
}

View make_view(const std::string& name, const std::array<float, 16>& camera_to_world, const Intrinsics& full,
               const Image& image, const std::array<float, 3>& background, int downscale,
               const std::string& reference_name) {
  require_same_size(name, image.width, image.height, reference_name, full.width, full.height);
  View view;
  view.name = name;
  view.camera_to_world = camera_to_world;
  view.intrinsics = downscaled_intrinsics(full, downscale, "view '" + name + "'");
  Image rgb;
  rgb.width = image.width;
  rgb.height = image.height;
  rgb.channels = 3;
  rgb.data = composite_to_rgb(image, background);
  // Compositing first and averaging RGB equals averaging premultiplied RGBA and compositing after.
  view.rgb = downscale_box(rgb, downscale, "view '" + name + "'").data;
  if (image.channels == 2 || image.channels == 4) {
    Image alpha;  // one channel without alpha of its own: the box filter averages it plainly
    alpha.width = image.width;
    alpha.height = image.height;
    alpha.channels = 1;
    alpha.data.resize(static_cast<std::size_t>(image.width) * image.height);
    for (std::size_t p = 0; p < alpha.data.size(); ++p)
      alpha.data[p] = image.data[p * static_cast<std::size_t>(image.channels) + image.channels - 1];
    view.alpha = downscale_box(alpha, downscale, "view '" + name + "'").data;
  }
  validate_view(view);
  return view;
}

Aabb bounds_of_centers(const std::vector<std::array<float, 16>>& poses) {
  require(!poses.empty(), "camera bounds of a scene without views");
  Aabb box;
  box.lo.fill(std::numeric_limits<float>::infinity());
  box.hi.fill(-std::numeric_limits<float>::infinity());
  for (const auto& pose : poses) {
    const std::array<float, 3> c = camera_center(pose);
    for (int k = 0; k < 3; ++k) {
      box.lo[k] = std::min(box.lo[k], c[k]);
      box.hi[k] = std::max(box.hi[k], c[k]);
    }
  }
  return box;
}

std::array<float, 3> resolve_background(const LoadOptions& options, SceneFormat format) {
  return options.background ? *options.background : default_background(format);
}

std::vector<std::uint8_t> read_file_bytes(const std::string& path, const std::string& what) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error(what + " '" + path + "' does not exist");
  if (std::filesystem::is_directory(path, ec)) throw Error(what + " '" + path + "' is a folder, not a file");
  std::ifstream file(path, std::ios::binary);
  if (!file) throw Error("cannot open " + what + " '" + path + "': " + std::strerror(errno));
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  if (file.bad()) throw Error("cannot read " + what + " '" + path + "'");
  return bytes;
}

void write_text_file(const std::string& path, const std::string& text) {
  const std::string temporary = path + ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    if (!file) throw Error("cannot create '" + temporary + "': " + std::strerror(errno));
    file << text;
    if (!file) throw Error("cannot write '" + temporary + "'");
  }
  std::error_code ec;
  std::filesystem::rename(temporary, path, ec);
  if (ec) throw Error("cannot rename '" + temporary + "' to '" + path + "': " + ec.message());
}

std::string read_file_text(const std::string& path, const std::string& what) {
  const std::vector<std::uint8_t> bytes = read_file_bytes(path, what);
  return std::string(bytes.begin(), bytes.end());
}

void check_json_nesting(const std::string& text, const std::string& source) {
  constexpr int kMaxJsonDepth = 64;
  int depth = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') {
        ++i;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) throw Error(source + ": JSON nested deeper than " + std::to_string(kMaxJsonDepth));
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
}

nlohmann::json parse_json_object(const std::string& text, const std::string& source) {
  check_json_nesting(text, source);
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& error) {
    throw Error(source + ": invalid JSON (" + error.what() + ")");
  }
  if (!root.is_object()) throw Error(source + ": the JSON root is not an object");
  return root;
}

float checked_float(const nlohmann::json& value, const std::string& what) {
  if (!value.is_number()) throw Error(what + " is not a number");
  const double v = value.get<double>();
  if (!std::isfinite(v) || std::fabs(v) > std::numeric_limits<float>::max())
    throw Error(what + " is not a finite float");
  return static_cast<float>(v);
}

const nlohmann::json& json_frames(const nlohmann::json& root, const std::string& source,
                                  const std::string& empty_hint) {
  const auto frames = root.find("frames");
  if (frames == root.end()) throw Error(source + ": missing \"frames\"");
  if (!frames->is_array()) throw Error(source + ": \"frames\" is not an array");
  if (frames->empty()) throw Error(source + ": \"frames\" is empty" + empty_hint);
  return *frames;
}

void read_frame_pose(const nlohmann::json& frame, const std::string& where, std::string* file_path,
                     std::array<float, 16>* transform_matrix) {
  if (!frame.is_object()) throw Error(where + " is not an object");
  const auto path = frame.find("file_path");
  if (path == frame.end() || !path->is_string() || path->get<std::string>().empty())
    throw Error(where + " has no \"file_path\" string");
  const auto matrix = frame.find("transform_matrix");
  if (matrix == frame.end()) throw Error(where + " has no \"transform_matrix\"");
  if (!matrix->is_array() || matrix->size() != 4) throw Error(where + ": \"transform_matrix\" is not 4x4");
  *file_path = path->get<std::string>();
  for (std::size_t r = 0; r < 4; ++r) {
    const nlohmann::json& row = (*matrix)[r];
    if (!row.is_array() || row.size() != 4) throw Error(where + ": \"transform_matrix\" is not 4x4");
    for (std::size_t c = 0; c < 4; ++c)
      (*transform_matrix)[r * 4 + c] =
          checked_float(row[c], where + ": transform_matrix[" + std::to_string(r) + "][" + std::to_string(c) + "]");
  }
}

bool has_image_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".exr" || ext == ".tif" || ext == ".tiff";
}

Scene load_indexed_scene(const std::string& path, const SceneIndex& index, const LoadOptions& options) {
  require(!index.views.empty(), "indexed scene without views");
  Scene scene;
  scene.path = path;
  scene.format = index.format;
  scene.near_plane = index.near_plane;
  scene.far_plane = index.far_plane;
  scene.bounds = index.bounds;
  scene.notes = index.notes;
  scene.background = resolve_background(options, index.format);
  const IndexedView& reference = index.views.front();
  downscaled_intrinsics(reference.full, options.downscale, "scene '" + path + "'");  // fail before decoding
  for (const char* split : {"train", "val", "test"}) {
    if (!split_requested(options, split)) continue;
    std::vector<const IndexedView*> members;
    for (const IndexedView& view : index.views)
      if (view.split == split) members.push_back(&view);
    std::vector<const IndexedView*> all = std::move(members);
    members.clear();
    for (std::size_t k : views_kept(options, all.size())) members.push_back(all[k]);
    std::vector<View>& views = scene.split(split);
    views.resize(members.size());
    parallel_for(members.size(), options.threads, [&](std::size_t k) {
      const IndexedView& view = *members[k];
      const Image image = read_image(view.image_path);
      require_same_size(view.name, image.width, image.height, reference.name, reference.full.width,
                        reference.full.height);
      views[k] = make_view(view.name, view.camera_to_world, view.full, image, scene.background, options.downscale,
                           reference.name);
    });
  }
  return scene;
}

SceneSummary summarize_indexed_scene(const std::string& path, const SceneIndex& index, const LoadOptions& options) {
  require(!index.views.empty(), "indexed scene without views");
  SceneSummary summary;
  summary.path = path;
  summary.format = index.format;
  summary.downscale = options.downscale;
  summary.near_plane = index.near_plane;
  summary.far_plane = index.far_plane;
  summary.bounds = index.bounds;
  summary.notes = index.notes;
  summary.background = resolve_background(options, index.format);
  const IndexedView& reference = index.views.front();
  std::vector<std::array<float, 16>> poses;
  for (const IndexedView& view : index.views) {
    const ImageHeader header = read_image_header(view.image_path);
    if (&view == &reference) summary.image_channels = header.channels;
    require_same_size(view.name, header.width, header.height, reference.name, reference.full.width,
                      reference.full.height);
    poses.push_back(view.camera_to_world);
  }
  for (const char* split : {"train", "val", "test"}) {
    SplitSummary out;
    out.name = split;
    for (const IndexedView& view : index.views) {
      if (view.split != split) continue;
      if (out.views == 0) out.intrinsics = downscaled_intrinsics(view.full, options.downscale, "scene '" + path + "'");
      ++out.views;
    }
    out.present = out.views > 0;
    summary.splits.push_back(out);
  }
  summary.camera_bounds = bounds_of_centers(poses);
  return summary;
}

}  // namespace nerfcl::detail
