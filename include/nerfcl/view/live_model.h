// A trained model a viewer renders from, kept current with the folder it was loaded from: when a
// training run there saves a new checkpoint, the next refresh() loads it. Checkpoints are only ever read
// whole (checkpoint.h: each is renamed into place after an fsync and carries a checksum), and nothing
// in the folder is written or locked, so the trainer is never blocked.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "nerfcl/data/image_io.h"
#include "nerfcl/train/evaluate.h"
#include "nerfcl/train/model_cameras.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/view/frame_request.h"

namespace nerfcl {

// Where the viewer's cameras came from: the model folder's cameras.json, the training dataset (a
// model written before cameras.json existed), or a default orbit (neither is there).
enum class CameraSource { ModelFolder, Dataset, Default };
const char* camera_source_name(CameraSource source);  // "cameras.json", "dataset", "default"

class LiveModel {
 public:
  // model_dir must exist; its config and checkpoint may appear later (a run that is starting).
  // chunk_rays: rays per render pass (0: the training batch, as `nerfcl render`, so frames match its
  // files exactly; a bigger chunk amortises per-pass costs where the device has the memory). render replaces
  // the model's rendering settings (faster or finer frames than `nerfcl render` gives by default).
  LiveModel(Context& ctx, std::string model_dir, std::size_t chunk_rays = 0, RenderSettings render = {});

  // Loads the newest durable checkpoint when checkpoint.bin (or, between a save's two renames, its
  // previous copy) is another file than the one loaded. A checkpoint that fails to load leaves the
  // current weights in place and its reason in status(). Not thread-safe: callers serialise.
  void refresh();

  bool ready() const { return model_ != nullptr; }
  std::int64_t step() const { return ready() ? model_->progress.step : -1; }
  double elapsed_seconds() const { return ready() ? model_->progress.elapsed_seconds : 0.0; }
  std::string model_type() const;
  std::uint64_t reloads() const { return reloads_; }  // checkpoints loaded so far
  const std::string& status() const { return status_; }
  const std::string& model_dir() const { return model_dir_; }
  // The cameras (presets, orbit frame, background); available once config.json is.
  const std::optional<ModelCameras>& cameras() const { return cameras_; }
  CameraSource camera_source() const { return camera_source_; }

  // Renders one frame (deterministic: no jitter, no noise); requires ready().
  RenderedView render(const FrameRequest& request);
  // The picture of a rendered view a request's mode asks for: colour (3 channels), depth through
  // train/depth_colormap.h between the model's near and far (3), or opacity (1): the same pixels as
  // `nerfcl render` writes to NAME.png, NAME_depth.png and NAME_acc.png.
  Image picture(const RenderedView& view, FrameMode mode) const;

 private:
  struct FileIdentity {
    std::string path;
    std::uint64_t inode = 0, size = 0;
    std::int64_t mtime_ns = 0;
    bool operator==(const FileIdentity& other) const {
      return path == other.path && inode == other.inode && size == other.size && mtime_ns == other.mtime_ns;
    }
  };
  static std::optional<FileIdentity> identify(const std::string& path);
  // The cameras of a model with this config: cameras.json, else its dataset's, else a default orbit.
  std::pair<ModelCameras, CameraSource> find_cameras(const TrainConfig& config) const;

  Context& ctx_;
  std::string model_dir_;
  std::size_t chunk_rays_;
  RenderSettings render_;
  std::unique_ptr<LoadedModel> model_;
  std::optional<FileIdentity> loaded_checkpoint_, loaded_config_;
  std::optional<ModelCameras> cameras_;
  CameraSource camera_source_ = CameraSource::Default;
  std::uint64_t reloads_ = 0;
  std::string status_ = "waiting for a checkpoint";
};

}  // namespace nerfcl
