// Internal helpers shared by the loaders: view selection, parallel decoding, turning a decoded image
// into a validated View (composite, downscale, scale intrinsics), JSON checks, and the indexed scene
// that the transforms.json and COLMAP loaders fill and then load or summarise the same way.
#pragma once

#include <array>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "nerfcl/data/image_io.h"
#include "nerfcl/data/scene.h"

namespace nerfcl::detail {

// True when `split` is listed in options.splits.
bool split_requested(const LoadOptions& options, const std::string& split);
// The indices of the views of a split of `available` views that options keep, in order: every
// view_every-th (0, K, 2K, ...), then the first max_views_per_split of those.
std::vector<std::size_t> views_kept(const LoadOptions& options, std::size_t available);

// Runs fn(i) for i in [0, count) on up to `threads` threads (0 = hardware concurrency, at most 8).
// If any call throws, no new calls start and the exception of the lowest failed index is rethrown
// after all threads have joined.
void parallel_for(std::size_t count, int threads, const std::function<void(std::size_t)>& fn);

// Full-resolution intrinsics with the principal point at the image centre and fx = fy = focal.
Intrinsics centered_intrinsics(int width, int height, double focal);
// Intrinsics after a box downscale by `factor` (checks divisibility; names `what` in errors).
Intrinsics downscaled_intrinsics(const Intrinsics& full, int factor, const std::string& what);

// Builds a View from a decoded image: checks the image size equals full.width x full.height (else
// "different image sizes" error naming `reference_name`), composites over background, box-downscales,
// sets intrinsics and runs validate_view.
View make_view(const std::string& name, const std::array<float, 16>& camera_to_world, const Intrinsics& full,
               const Image& image, const std::array<float, 3>& background, int downscale,
               const std::string& reference_name);

// Throws the "different image sizes" error when header does not match width x height.
void require_same_size(const std::string& name, int width, int height, const std::string& reference_name,
                       int reference_width, int reference_height);

// Fills the summary's camera_bounds from camera-to-world matrices (throws when there are none).
Aabb bounds_of_centers(const std::vector<std::array<float, 16>>& poses);

// The background used for a format, checked: options.background or default_background(format).
std::array<float, 3> resolve_background(const LoadOptions& options, SceneFormat format);

// Whole file as bytes / text; throws Error "cannot read <what> '<path>': <reason>".
std::vector<std::uint8_t> read_file_bytes(const std::string& path, const std::string& what);
std::string read_file_text(const std::string& path, const std::string& what);
// Writes text to path + ".tmp" and renames it over path (a reader never sees a partial file).
void write_text_file(const std::string& path, const std::string& text);

// Rejects JSON text nested deeper than 64 levels before nlohmann sees it (its recursive destructor could
// overflow the stack); `source` prefixes the error.
void check_json_nesting(const std::string& text, const std::string& source);
// Parses JSON text after check_json_nesting; throws "<source>: invalid JSON (...)" or a non-object root.
nlohmann::json parse_json_object(const std::string& text, const std::string& source);
// A JSON number that fits a finite float; throws "<what> is not a number / not a finite float".
float checked_float(const nlohmann::json& value, const std::string& what);

// The "frames" array of a transforms JSON (Blender's or instant-ngp's): present, an array, not empty
// (`empty_hint` is added to that error).
const nlohmann::json& json_frames(const nlohmann::json& root, const std::string& source, const std::string& empty_hint);
// A frame object's "file_path" (a non-empty string) and "transform_matrix" (4x4 finite floats, row-major);
// errors start with `where`. The pose is checked by the caller (its view name differs by format).
void read_frame_pose(const nlohmann::json& frame, const std::string& where, std::string* file_path,
                     std::array<float, 16>* transform_matrix);

// True when the file name ends in an image extension nerfcl decodes (.png .jpg .jpeg .exr .tif .tiff).
bool has_image_extension(const std::string& path);

// One view of a scene before its image is decoded.
struct IndexedView {
  std::string name;                         // view name (errors, metrics, renders)
  std::string image_path;                   // the file to decode
  std::array<float, 16> camera_to_world{};  // nerfcl convention (conventions.h)
  Intrinsics full;                          // in pixels of the image file, with its distortion
  std::string split;                        // train | val | test
};
// A scene whose poses, intrinsics and files are known: what load_indexed_scene decodes.
struct SceneIndex {
  SceneFormat format = SceneFormat::Blender;
  std::vector<IndexedView> views;  // in split order as the loader chose it
  float near_plane = 0, far_plane = 0;
  std::optional<Aabb> bounds;
  std::vector<std::string> notes;  // how the loader read the files (Scene::notes)
};
// Decodes the requested splits of an index (parallel, max_views_per_split applied per split) into a Scene.
// Every image must have the size of the first view's intrinsics.
Scene load_indexed_scene(const std::string& path, const SceneIndex& index, const LoadOptions& options);
// The summary of an index: every image header read (none decoded), sizes checked, intrinsics downscaled.
SceneSummary summarize_indexed_scene(const std::string& path, const SceneIndex& index, const LoadOptions& options);

}  // namespace nerfcl::detail
