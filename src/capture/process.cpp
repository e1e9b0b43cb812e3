// `nerfcl process` end to end (see process.h): inputs checked, then photos or frames, COLMAP's four stages,
// transforms.json and the downscaled copies, all in a staging folder renamed into place at the end.
#include "nerfcl/capture/process.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nerfcl/capture/capture_transforms.h"
#include "nerfcl/capture/child_process.h"
#include "nerfcl/capture/colmap_database.h"
#include "nerfcl/capture/colmap_log.h"
#include "nerfcl/capture/colmap_stages.h"
#include "nerfcl/capture/image_inputs.h"
#include "nerfcl/capture/scene_folder.h"
#include "nerfcl/data/colmap_model.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/progress.h"
#include "nerfcl/util/error.h"
#include "nerfcl/util/stop_signals.h"

namespace nerfcl {
namespace {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr int kMaxDownscaleLevels = 4;  // images_16 at most
constexpr int kMaxFrames = 10000;

std::string read_text(const std::string& path) {
  std::ifstream file(path);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

// 1234567 -> "1 234 567" (the project's way of writing large counts).
std::string grouped(long long value) {
  std::string digits = std::to_string(value < 0 ? -value : value), out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ' ';
    out += digits[i];
  }
  return (value < 0 ? "-" : "") + out;
}

std::string fraction_text(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%g", value);
  return buffer;
}

void check_stop(const char* stage) {
  if (StopSignals::requested()) throw Error(std::string("stopped before ") + stage + "; nothing was written");
}

// The executable of a tool, or an Error naming the Debian package that has it.
std::string require_tool(const std::string& tool, const std::string& package, const std::string& search_path) {
  const std::string found = find_on_path(tool, search_path);
  if (found.empty())
    throw Error(tool + " is not installed (not found on PATH): install Debian's " + package +
                " package (apt-get install " + package + ")");
  return found;
}

// True when inner is folder or lies inside it (both made absolute and normal).
bool inside(const std::string& inner, const std::string& folder) {
  const fs::path a = fs::absolute(inner).lexically_normal(), b = fs::absolute(folder).lexically_normal();
  auto ai = a.begin();
  for (auto bi = b.begin(); bi != b.end(); ++bi, ++ai) {
    if (bi->empty()) continue;  // a trailing separator
    if (ai == a.end() || *ai != *bi) return false;
  }
  return true;
}

void move_folder(const std::string& from, const std::string& to) {
  std::error_code ec;
  fs::remove_all(to, ec);
  fs::create_directories(fs::path(to).parent_path(), ec);
  fs::rename(from, to, ec);
  if (ec) throw Error("cannot move '" + from + "' to '" + to + "': " + ec.message());
}

std::vector<std::string> files_in(const std::string& folder) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(folder, ec))
    if (entry.is_regular_file()) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// The progress line of a stage: "name: " before it runs, the summary and its time when it ends.
class Stage {
 public:
  Stage(ProcessReport& report, std::ostream& progress, const std::string& name)
      : report_(report), progress_(progress), name_(name), start_(Clock::now()) {
    check_stop(name.c_str());
    progress_ << name << ": " << std::flush;
  }
  ~Stage() {
    if (!done_) progress_ << "failed\n" << std::flush;
  }
  void done(const std::string& summary) {
    const double seconds = std::chrono::duration<double>(Clock::now() - start_).count();
    progress_ << summary << " (" << format_duration(seconds) << ")\n" << std::flush;
    report_.stages.push_back({name_, seconds, summary});
    done_ = true;
  }

 private:
  ProcessReport& report_;
  std::ostream& progress_;
  std::string name_;
  Clock::time_point start_;
  bool done_ = false;
};

// The first line `colmap help` prints ("COLMAP 3.8 -- Structure-from-Motion and Multi-View Stereo").
std::string colmap_version(const std::string& colmap, const std::string& log_path) {
  run_child(colmap, {"help"}, log_path, {"QT_QPA_PLATFORM=offscreen"});
  std::istringstream text(read_text(log_path));
  std::string line;
  while (std::getline(text, line))
    if (line.find("COLMAP") != std::string::npos) return line;
  return "unknown";
}

nlohmann::json record_of(const ProcessOptions& options, const ProcessReport& report) {
  nlohmann::json stages = nlohmann::json::array();
  for (const StageRecord& stage : report.stages)
    stages.push_back({{"stage", stage.name}, {"seconds", stage.seconds}, {"summary", stage.summary}});
  nlohmann::json frames = nlohmann::json::array();
  for (const KeptFrame& frame : report.video_frames)
    frames.push_back({{"name", frame.name}, {"source_frame", frame.source}, {"sharpness", frame.sharpness}});
  nlohmann::json record{{"input", options.images.empty() ? options.video : options.images},
                        {"input_kind", options.images.empty() ? "video" : "photos"},
                        {"colmap", report.colmap_version},
                        {"camera_model", options.camera_model},
                        {"transforms_camera_model", report.camera_model},
                        {"inputs", report.inputs},
                        {"registered", report.registered},
                        {"unregistered", report.unregistered},
                        {"model_note", report.model_note},
                        {"stages", stages}};
  if (!frames.empty()) record["video_frames"] = frames;
  return record;
}

}  // namespace

void ProcessOptions::validate() const {
  if (images.empty() == video.empty()) throw Error("give exactly one of --images DIR and --video FILE");
  if (out.empty()) throw Error("--out SCENE is required");
  if (!matcher.empty()) parse_matcher(matcher);
  check_camera_model(camera_model);
  if (frames < kMinCaptureImages || frames > kMaxFrames)
    throw Error("--frames must be in [" + std::to_string(kMinCaptureImages) + ", " + std::to_string(kMaxFrames) +
                "], got " + std::to_string(frames));
  if (downscales < 0 || downscales > kMaxDownscaleLevels)
    throw Error("--downscales must be in [0, " + std::to_string(kMaxDownscaleLevels) + "], got " +
                std::to_string(downscales));
  if (max_size != 0 && max_size < 64) throw Error("--max-size must be 0 (as shot) or at least 64 pixels");
  if (!(min_registered > 0 && min_registered <= 1))
    throw Error("--min-registered must be in (0, 1], got " + fraction_text(min_registered));
  if (!vocab_tree.empty()) {
    std::error_code ec;
    if (!fs::is_regular_file(vocab_tree, ec)) throw Error("--vocab-tree file '" + vocab_tree + "' does not exist");
  }
}

ProcessReport process_capture(const ProcessOptions& options, std::ostream& progress) {
  options.validate();
  const bool from_video = !options.video.empty();
  const Matcher matcher = options.matcher.empty() ? (from_video ? Matcher::Sequential : Matcher::Exhaustive)
                                                  : parse_matcher(options.matcher);
  const std::string search_path = options.search_path.empty() ? current_search_path() : options.search_path;
  const std::string colmap = require_tool("colmap", "colmap", search_path);
  std::string ffmpeg, ffprobe;
  if (from_video) {
    ffmpeg = require_tool("ffmpeg", "ffmpeg", search_path);
    ffprobe = require_tool("ffprobe", "ffmpeg", search_path);
  }
  const std::string input = from_video ? options.video : options.images;
  if (inside(input, options.out) || (!from_video && inside(options.out, options.images)))
    throw Error("the output folder '" + options.out + "' and the input '" + input + "' overlap; write elsewhere");
  // Photos are checked before anything is written: a capture that cannot be processed costs no time.
  std::vector<std::string> photo_names;
  ImageHeader size;
  if (!from_video) {
    photo_names = list_capture_images(options.images);
    size = check_capture_images(options.images, photo_names, options.threads);
  }

  StagingFolder staging(options.out, options.overwrite, "--overwrite");
  const fs::path root(staging.path());
  const fs::path work = root / "colmap";
  fs::create_directories(work);
  const std::string images_folder = (root / "images").string();
  ProcessReport report;
  report.colmap_version = colmap_version(colmap, (work / "version.log").string());

  // ---- photos or frames -> images/
  if (from_video) {
    Stage stage(report, progress, "frames");
    const std::string log = (work / "ffmpeg.log").string();
    const VideoInfo info = probe_video(ffprobe, options.video, log);
    const std::string kept_folder = (work / "frames").string();
    report.video_frames = extract_sharpest_frames(ffmpeg, options.video, info, options.frames,
                                                  (work / "candidates").string(), kept_folder, log, options.threads);
    photo_names = files_in(kept_folder);
    size = check_capture_images(kept_folder, photo_names, options.threads);
    const int factor = factor_for_max_size(size.width, size.height, options.max_size);
    stage_capture_images(kept_folder, photo_names, images_folder, factor, options.threads);
    fs::remove_all(kept_folder);
    fs::remove_all(work / "candidates");
    char fps[32];
    std::snprintf(fps, sizeof(fps), "%.3g", info.frames_per_second);
    stage.done(std::to_string(photo_names.size()) + " of " + grouped(info.frames) + " frames (" + fps + " fps, " +
               std::to_string(info.width) + "x" + std::to_string(info.height) +
               "), the sharpest of each window by variance of the Laplacian" +
               (factor > 1 ? ", downscaled " + std::to_string(factor) + "x" : std::string()));
  } else {
    Stage stage(report, progress, "photos");
    const int factor = factor_for_max_size(size.width, size.height, options.max_size);
    stage_capture_images(options.images, photo_names, images_folder, factor, options.threads);
    stage.done(std::to_string(photo_names.size()) + " photos, " + std::to_string(size.width) + "x" +
               std::to_string(size.height) +
               (factor > 1 ? ", box-downscaled " + std::to_string(factor) + "x to fit --max-size " +
                                 std::to_string(options.max_size)
                           : ", copied"));
  }
  report.inputs = static_cast<int>(photo_names.size());
  const std::string database = (work / "database.db").string();

  // ---- features
  {
    Stage stage(report, progress, "features");
    const std::string log = (work / "feature_extractor.log").string();
    run_colmap(colmap, "feature extraction", extractor_arguments(database, images_folder, options.camera_model), log);
    std::vector<std::string> unreadable;
    for (const ExtractedImage& image : parse_extraction_log(read_text(log)))
      if (!image.error.empty()) unreadable.push_back(image.name + " (" + image.error + ")");
    if (!unreadable.empty())
      throw Error("COLMAP could not read " + std::to_string(unreadable.size()) +
                  " of the images: " + list_names(unreadable));
    const ColmapDatabaseCounts counts = read_colmap_database_counts(database);
    const long long per_image = counts.images > 0 ? counts.features / counts.images : 0;
    stage.done(std::to_string(counts.images) + " images, " + grouped(counts.features) + " SIFT features (" +
               grouped(per_image) + " per image" +
               (counts.images_without_features.empty() ? std::string()
                                                       : "; none in " + list_names(counts.images_without_features)) +
               "), camera model " + options.camera_model);
  }

  // ---- matching
  {
    Stage stage(report, progress, "matching");
    const std::string log = (work / "matcher.log").string();
    run_colmap(colmap, "matching", matcher_arguments(matcher, database, options.vocab_tree), log);
    const ColmapDatabaseCounts counts = read_colmap_database_counts(database);
    std::string how = matcher_name(matcher);
    if (matcher == Matcher::Exhaustive)
      how += ", " + grouped(counts.images * (counts.images - 1) / 2) + " pairs tried";
    else
      how += options.vocab_tree.empty() ? ", loop detection off (no --vocab-tree file)"
                                        : ", loop detection with " + options.vocab_tree;
    stage.done(how + ": " + grouped(counts.matched_pairs) + " pairs matched (" + grouped(counts.matches) +
               " matches), " + grouped(counts.verified_pairs) + " verified (" + grouped(counts.inlier_matches) +
               " inlier matches)");
  }

  // ---- mapping
  const fs::path mapped = work / "sparse";
  std::string kept_model;
  {
    Stage stage(report, progress, "mapping");
    fs::create_directories(mapped);
    run_colmap(colmap, "mapping", mapper_arguments(database, images_folder, mapped.string()),
               (work / "mapper.log").string());
    const std::vector<MapperModel> models = read_mapper_models(mapped.string());
    const ModelChoice choice = choose_model(models, photo_names, options.min_registered);
    report.unregistered = choice.unregistered;
    report.model_note = choice.note;
    report.registered = static_cast<int>(models[choice.kept].image_names.size());
    kept_model = models[choice.kept].folder;
    std::string summary = std::to_string(report.registered) + " of " + std::to_string(report.inputs) +
                          " images registered, " + grouped(static_cast<long long>(models[choice.kept].points)) +
                          " points";
    if (!choice.note.empty()) summary += "; " + choice.note;
    if (!choice.unregistered.empty()) summary += "; not registered: " + list_names(choice.unregistered);
    stage.done(summary);
  }

  // ---- undistortion (only for a lens nerfcl's rays cannot undo)
  const fs::path model_folder = root / "sparse" / "0";
  {
    Stage stage(report, progress, "undistortion");
    if (camera_model_needs_undistortion(options.camera_model)) {
      const fs::path undistorted = work / "undistorted";
      run_colmap(colmap, "undistortion", undistorter_arguments(images_folder, kept_model, undistorted.string()),
                 (work / "image_undistorter.log").string());
      move_folder((undistorted / "images").string(), images_folder);
      move_folder((undistorted / "sparse").string(), model_folder.string());
      fs::remove_all(undistorted);
      stage.done(options.camera_model + " images undistorted to PINHOLE (" +
                 std::to_string(files_in(images_folder).size()) + " images)");
    } else {
      move_folder(kept_model, model_folder.string());
      stage.done("not needed (" + options.camera_model + ": nerfcl's rays undo its lens)");
    }
  }

  // ---- transforms.json and the downscaled copies
  {
    Stage stage(report, progress, "scene");
    const ColmapModel model = read_colmap_model(model_folder.string());
    const CaptureTransforms transforms = capture_transforms(model, "images");
    report.camera_model = transforms.camera_model;
    write_file_atomic((root / "transforms.json").string(), transforms.text);
    const std::vector<std::string> names = files_in(images_folder);
    const std::vector<std::string> folders =
        write_downscaled_copies(root.string(), names, options.downscales, options.threads);
    std::string written = "transforms.json (" + std::to_string(transforms.frames) + " frames, " +
                          transforms.camera_model + ", aabb_scale " + std::to_string(transforms.aabb_scale) +
                          "), sparse/0, images/";
    for (const std::string& folder : folders) written += ", " + folder + "/";
    stage.done(written);
  }

  // The database (descriptors and matches, the bulk of the work files) goes; the logs stay.
  for (const char* file : {"database.db", "database.db-shm", "database.db-wal"}) fs::remove(work / file);
  fs::remove_all(mapped);
  check_stop("the final rename");
  write_file_atomic((work / "process.json").string(), record_of(options, report).dump(2) + "\n");
  staging.commit();
  return report;
}

}  // namespace nerfcl
