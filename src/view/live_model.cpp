// Loading, reloading and rendering the model a viewer shows.
#include "nerfcl/view/live_model.h"

#include <sys/stat.h>

#include <filesystem>
#include <iostream>

#include "nerfcl/train/depth_colormap.h"
#include "nerfcl/train/scene_device.h"

namespace nerfcl {
namespace fs = std::filesystem;

const char* camera_source_name(CameraSource source) {
  switch (source) {
    case CameraSource::ModelFolder:
      return kCamerasFile;
    case CameraSource::Dataset:
      return "dataset";
    case CameraSource::Default:
      return "default";
  }
  return "?";
}

LiveModel::LiveModel(Context& ctx, std::string model_dir, std::size_t chunk_rays, RenderSettings render)
    : ctx_(ctx), model_dir_(std::move(model_dir)), chunk_rays_(chunk_rays), render_(render) {
  require(fs::is_directory(model_dir_), "model folder '" + model_dir_ + "' does not exist");
}

std::string LiveModel::model_type() const { return ready() ? model_->pipeline->coarse_field().type() : ""; }

std::optional<LiveModel::FileIdentity> LiveModel::identify(const std::string& path) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0 || !S_ISREG(info.st_mode)) return std::nullopt;
  FileIdentity identity;
  identity.path = path;
  identity.inode = static_cast<std::uint64_t>(info.st_ino);
  identity.size = static_cast<std::uint64_t>(info.st_size);
  identity.mtime_ns = static_cast<std::int64_t>(info.st_mtim.tv_sec) * 1000000000 + info.st_mtim.tv_nsec;
  return identity;
}

std::pair<ModelCameras, CameraSource> LiveModel::find_cameras(const TrainConfig& config) const {
  if (std::optional<ModelCameras> cameras = read_model_cameras(model_dir_))
    return {std::move(*cameras), CameraSource::ModelFolder};
  // A model folder from before cameras.json: the training dataset's cameras, when it is still there.
  if (!config.data.empty() && fs::exists(config.data)) {
    const Scene scene = load_scene(config.data, scene_load_options(config, {"train", "test"}));
    return {model_cameras_from_scene(scene, config.near_plane, config.far_plane), CameraSource::Dataset};
  }
  // Neither: the Tiny NeRF orbit (radius 4 about the origin, z up) over the config's background.
  ModelCameras cameras;
  cameras.background = config.background == "black" ? std::array<float, 3>{0, 0, 0} : std::array<float, 3>{1, 1, 1};
  cameras.near_plane = config.near_plane;
  cameras.far_plane = config.far_plane;
  return {cameras, CameraSource::Default};
}

void LiveModel::refresh() {
  const std::string config_path = (fs::path(model_dir_) / kConfigFile).string();
  const std::string checkpoint_path = (fs::path(model_dir_) / kCheckpointFile).string();
  const std::optional<FileIdentity> config = identify(config_path);
  if (!config) {
    if (!ready()) status_ = "waiting for " + std::string(kConfigFile) + " (the run has not started)";
    return;
  }
  // Between a save's two renames only the previous copy exists (checkpoint.h).
  std::optional<FileIdentity> checkpoint = identify(checkpoint_path);
  if (!checkpoint) checkpoint = identify(previous_checkpoint_path(checkpoint_path));
  if (!checkpoint) {
    if (!ready()) status_ = "waiting for the first checkpoint";
    return;
  }
  // Each pair of files is tried once: a checkpoint that failed to load fails again until the folder changes.
  if (checkpoint == loaded_checkpoint_ && config == loaded_config_) return;
  const bool new_checkpoint = !(checkpoint == loaded_checkpoint_);
  loaded_checkpoint_ = checkpoint;
  loaded_config_ = config;
  try {
    const TrainConfig on_disk = render_.applied_to(read_model_config(model_dir_));  // as load_model holds it
    // The same model rendered alike (a resumed run rewrites config.json with another length: result_differences
    // is empty): the pipeline stays and only a new checkpoint's weights are loaded into it.
    const auto renders_alike = [&] {
      return on_disk.render_supersample == model_->config.render_supersample &&
             on_disk.render_march_samples == model_->config.render_march_samples &&
             on_disk.render_early_termination == model_->config.render_early_termination;
    };
    if (ready() && on_disk.result_differences(model_->config).empty() && renders_alike()) {
      if (!new_checkpoint) return;
      const Checkpoint latest = read_model_checkpoint(model_dir_);
      try {
        model_->progress = restore_checkpoint(latest, *model_->pipeline, false);
      } catch (const Error&) {
        model_.reset();  // the weights may be partly overwritten: show nothing rather than a mix
        throw;
      }
    } else {
      // Another model (or the first): cameras and pipeline from its config, kept only once both load.
      auto [cameras, source] = find_cameras(on_disk);
      auto fresh =
          std::make_unique<LoadedModel>(load_model(ctx_, model_dir_, cameras.background, chunk_rays_, render_));
      model_ = std::move(fresh);
      cameras_ = std::move(cameras);
      camera_source_ = source;
    }
    ++reloads_;
    status_ = "step " + std::to_string(model_->progress.step);
  } catch (const Error& error) {
    status_ = std::string(ready() ? "kept step " + std::to_string(step()) : "no model") +
              ": the checkpoint did not load (" + error.what() + ")";
  }
}

RenderedView LiveModel::render(const FrameRequest& request) {
  require(ready(), "LiveModel::render: no model is loaded (" + status_ + ")");
  const int width = request.intrinsics.width, height = request.intrinsics.height;
  const DeviceBuffer<nerfcl_camera> camera(
      ctx_, std::vector<nerfcl_camera>{camera_from_view(request.camera_to_world, request.intrinsics)}, "view.camera");
  return render_view(ctx_, *model_->pipeline, camera, 0, width, height);
}

Image LiveModel::picture(const RenderedView& view, FrameMode mode) const {
  require(ready(), "LiveModel::picture: no model is loaded");
  Image image;
  image.width = view.width;
  image.height = view.height;
  switch (mode) {
    case FrameMode::Color:
      image.channels = 3;
      image.data = view.rgb;
      break;
    case FrameMode::Depth:
      image.channels = 3;
      image.data = colorize_depth(view.depth, view.acc, model_->config.near_plane, model_->config.far_plane);
      break;
    case FrameMode::Opacity:
      image.channels = 1;
      image.data = view.acc;
      break;
  }
  return image;
}

}  // namespace nerfcl
