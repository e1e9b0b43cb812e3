// The scene model every loader fills (views with pose, intrinsics and RGB; near/far; splits;
// background) and the one entry point, load_scene(), that picks the loader from the path.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace nerfcl {

// Pinhole intrinsics in pixels of THIS image (after any downscale) and the lens distortion of
// normalised coordinates (unchanged by a downscale); see conventions.h for how a pixel maps to a ray.
// The Blender, LLFF and npz loaders set cx = width / 2, cy = height / 2, fx = fy and no distortion.
struct Intrinsics {
  float fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
  float k1 = 0, k2 = 0, p1 = 0, p2 = 0;  // OpenCV radial and tangential coefficients (0 = pinhole)
};

struct View {
  std::string name;                         // e.g. "train/r_0" or "images/3"; appears in error messages
  std::array<float, 16> camera_to_world{};  // row-major 4x4, OpenGL convention (conventions.h)
  Intrinsics intrinsics;
  std::vector<float> rgb;  // height * width * 3, row-major, row 0 = top, in [0, 1], background composited
  // height * width opacity in [0, 1] of an RGBA source (box-filtered like rgb); empty for RGB sources.
  // rgb = premultiplied colour + (1 - alpha) Scene::background, so the same pixel over any other
  // background b is rgb + (1 - alpha) (b - Scene::background) (random-background training).
  std::vector<float> alpha;
};

enum class SceneFormat { TinyNpz, Blender, Llff, Transforms, Colmap };
// "tiny-npz", "blender", "llff", "transforms-json" (instant-ngp / nerfstudio), "colmap"
const char* scene_format_name(SceneFormat format);

// Axis-aligned box in world units.
struct Aabb {
  std::array<float, 3> lo{}, hi{};
};

struct Scene {
  std::string path;
  SceneFormat format = SceneFormat::Blender;
  std::vector<View> train, val, test;  // a split that was absent, or not requested, is empty
  float near_plane = 0, far_plane = 0;
  std::array<float, 3> background{};  // composited behind RGBA images at load (RGB images ignore it)
  std::optional<Aabb> bounds;         // scene bounds stated by the dataset (Blender: [-1.5, 1.5]^3)
  std::vector<std::string> notes;     // how the loader read the files (rules applied, frames skipped)

  // "train" | "val" | "test"; throws Error for any other name. The vector may be empty.
  const std::vector<View>& split(const std::string& name) const;
  std::vector<View>& split(const std::string& name);
};

struct LoadOptions {
  int downscale = 1;                               // box filter K x K (W and H must be divisible by K)
  std::optional<std::array<float, 3>> background;  // default: white for Blender, black otherwise
  // Splits to decode; the others stay empty.
  std::vector<std::string> splits = {"train", "val", "test"};
  int max_views_per_split = 0;  // keep the first N views of each split; 0 = all
  int view_every = 1;           // keep views 0, K, 2K, ... of each split (before max_views_per_split); 1 = all
  int llff_factor = 8;          // LLFF: read images_<factor>/ (1 = images/)
  int threads = 0;              // image decoding threads; 0 = hardware concurrency (max 8)
};

// Largest accepted downscale factor: anything above this is a typo, not a request.
constexpr int kMaxDownscale = 256;

// Loads a scene: a `.npz` file (Tiny NeRF), a folder with transforms_train.json (Blender synthetic)
// or a folder with poses_bounds.npy (LLFF). Throws Error with a specific message for anything else.
Scene load_scene(const std::string& path, const LoadOptions& options = {});

// Box around the camera centres of every view of the scene (throws when the scene has no views).
Aabb camera_bounds(const Scene& scene);

// Checks one view: non-empty name, finite positive intrinsics, rgb of width*height*3 finite values in
// [0, 1] and a valid camera_to_world (see validate_camera_to_world). Throws Error naming the view.
void validate_view(const View& view);
// Finite entries, last row [0, 0, 0, 1] and a non-singular 3x3 block (|det| > 1e-6).
void validate_camera_to_world(const std::array<float, 16>& camera_to_world, const std::string& view_name);
// Checks a lens: finite coefficients of magnitude <= kMaxDistortionCoefficient and a map the ray kernel
// can invert at every pixel (conventions.h). Throws Error naming the view; a pinhole always passes.
void validate_distortion(const Intrinsics& intrinsics, const std::string& view_name);
constexpr double kMaxDistortionCoefficient = 10.0;
constexpr int kLensNewtonSteps = 10;  // the ray kernel's fixed Newton steps (kernels/render/rays.cl)
// Checks LoadOptions (downscale range, split names, background range) before any file is read.
void validate_load_options(const LoadOptions& options);
// The default background of a format when LoadOptions::background is unset.
std::array<float, 3> default_background(SceneFormat format);
// "white", "black", a gray level "0.5" or "r,g,b" (each in [0, 1]) -> colour; throws Error otherwise.
std::array<float, 3> parse_background(const std::string& text);

// ---- Metadata without decoding images (for `nerfcl info` and quick tests) ----
struct SplitSummary {
  std::string name;      // train | val | test
  bool present = false;  // the split exists in the dataset
  int views = 0;
  Intrinsics intrinsics;  // of the first view, after downscale (all views of a scene share one size)
};
struct SceneSummary {
  std::string path;
  SceneFormat format = SceneFormat::Blender;
  std::vector<SplitSummary> splits;  // train, val, test in that order
  int downscale = 1;
  float near_plane = 0, far_plane = 0;
  std::array<float, 3> background{};
  std::optional<Aabb> bounds;      // stated by the dataset
  Aabb camera_bounds;              // around the camera centres of all views
  int image_channels = 0;          // channels stored in the files (3 RGB, 4 RGBA)
  std::string image_folder;        // LLFF: the images_K folder used; else empty
  std::vector<std::string> notes;  // as Scene::notes
};
// Reads poses, counts and image headers (every image file is opened, none decoded), applies the
// downscale to the reported intrinsics and checks the same things load_scene checks except pixel values.
SceneSummary inspect_scene(const std::string& path, const LoadOptions& options = {});
// Human-readable multi-line description of a summary (what `nerfcl info` prints).
std::string format_scene_summary(const SceneSummary& summary);

}  // namespace nerfcl
