// COLMAP's stages and the model choice (see colmap_stages.h).
#include "nerfcl/capture/colmap_stages.h"

#include <algorithm>
#include <filesystem>
#include <set>

#include "nerfcl/capture/child_process.h"
#include "nerfcl/data/colmap_model.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

// value in the shortest form printf gives (0.8, not 0.800000).
std::string shortest_text(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%g", value);
  return buffer;
}

namespace fs = std::filesystem;

// Lines of a failed stage's log quoted in its error.
constexpr int kLogLinesQuoted = 15;
}  // namespace

Matcher parse_matcher(const std::string& name) {
  if (name == "exhaustive") return Matcher::Exhaustive;
  if (name == "sequential") return Matcher::Sequential;
  throw Error("--matcher must be exhaustive or sequential, got '" + name + "'");
}

const char* matcher_name(Matcher matcher) { return matcher == Matcher::Exhaustive ? "exhaustive" : "sequential"; }

const std::vector<std::string>& offered_camera_models() {
  static const std::vector<std::string> models{
      "SIMPLE_PINHOLE", "PINHOLE",        "SIMPLE_RADIAL",         "RADIAL",        "OPENCV",
      "FULL_OPENCV",    "OPENCV_FISHEYE", "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE"};
  return models;
}

bool camera_model_needs_undistortion(const std::string& model) {
  return model != "SIMPLE_PINHOLE" && model != "PINHOLE" && model != "SIMPLE_RADIAL" && model != "RADIAL" &&
         model != "OPENCV";
}

void check_camera_model(const std::string& model) {
  const auto& models = offered_camera_models();
  if (std::find(models.begin(), models.end(), model) != models.end()) return;
  std::string list;
  for (const std::string& m : models) list += (list.empty() ? "" : ", ") + m;
  throw Error("--camera-model must be one of " + list + "; got '" + model + "'");
}

std::vector<std::string> extractor_arguments(const std::string& database, const std::string& images,
                                             const std::string& camera_model) {
  return {"feature_extractor",
          "--database_path",
          database,
          "--image_path",
          images,
          "--ImageReader.single_camera",
          "1",
          "--ImageReader.camera_model",
          camera_model,
          "--SiftExtraction.use_gpu",
          "0"};
}

std::vector<std::string> matcher_arguments(Matcher matcher, const std::string& database,
                                           const std::string& vocab_tree) {
  if (matcher == Matcher::Exhaustive)
    return {"exhaustive_matcher", "--database_path", database, "--SiftMatching.use_gpu", "0"};
  std::vector<std::string> args{"sequential_matcher",
                                "--database_path",
                                database,
                                "--SiftMatching.use_gpu",
                                "0",
                                "--SequentialMatching.loop_detection",
                                vocab_tree.empty() ? "0" : "1"};
  if (!vocab_tree.empty()) args.insert(args.end(), {"--SequentialMatching.vocab_tree_path", vocab_tree});
  return args;
}

std::vector<std::string> mapper_arguments(const std::string& database, const std::string& images,
                                          const std::string& output) {
  // COLMAP drops models of fewer than 10 images by default; a small capture (3 images and up) keeps its own.
  return {"mapper", "--database_path",         database, "--image_path", images, "--output_path",
          output,   "--Mapper.min_model_size", "3"};
}

std::vector<std::string> undistorter_arguments(const std::string& images, const std::string& model,
                                               const std::string& output) {
  return {"image_undistorter", "--image_path", images,          "--input_path", model,
          "--output_path",     output,         "--output_type", "COLMAP"};
}

void run_colmap(const std::string& colmap, const std::string& stage, const std::vector<std::string>& arguments,
                const std::string& log_path) {
  const ChildOutcome outcome = run_child(colmap, arguments, log_path, {"QT_QPA_PLATFORM=offscreen"});
  if (outcome.stopped) throw Error("stopped during COLMAP's " + stage);
  if (!outcome.succeeded())
    throw Error("COLMAP's " + stage + " (colmap " + arguments.front() + ") " + describe_outcome(outcome) +
                "; the end of its log:\n" + file_tail(log_path, kLogLinesQuoted));
}

std::vector<MapperModel> read_mapper_models(const std::string& output) {
  std::vector<std::pair<int, fs::path>> numbered;
  std::error_code ec;
  if (!fs::is_directory(output, ec)) return {};
  for (const fs::directory_entry& entry : fs::directory_iterator(output, ec)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_directory() || name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    numbered.emplace_back(std::stoi(name), entry.path());
  }
  std::sort(numbered.begin(), numbered.end());
  std::vector<MapperModel> models;
  for (const auto& [number, folder] : numbered) {
    if (find_colmap_model_folder(folder.string()).empty()) continue;
    const ColmapModel model = read_colmap_model(folder.string());
    MapperModel out;
    out.folder = folder.string();
    for (const ColmapImage& image : model.images) out.image_names.push_back(image.name);
    out.points = model.points.size();
    models.push_back(std::move(out));
  }
  return models;
}

std::string list_names(const std::vector<std::string>& names, std::size_t shown) {
  std::string out;
  for (std::size_t i = 0; i < names.size() && i < shown; ++i) out += (i ? ", " : "") + names[i];
  if (names.size() > shown) out += ", ... (" + std::to_string(names.size() - shown) + " more)";
  return out;
}

ModelChoice choose_model(const std::vector<MapperModel>& models, const std::vector<std::string>& input_names,
                         double min_fraction) {
  const std::size_t inputs = input_names.size();
  const std::string advice =
      "; photos need to overlap (each part of the subject in 3 or more of them, neighbours sharing most of "
      "the view), be sharp and show texture";
  if (models.empty())
    throw Error("COLMAP registered none of the " + std::to_string(inputs) + " images (the mapper made no model)" +
                advice);
  ModelChoice choice;
  for (std::size_t m = 1; m < models.size(); ++m)
    if (models[m].image_names.size() > models[choice.kept].image_names.size()) choice.kept = m;
  const std::set<std::string> kept(models[choice.kept].image_names.begin(), models[choice.kept].image_names.end());
  for (const std::string& name : input_names)
    if (!kept.count(name)) choice.unregistered.push_back(name);
  const std::size_t registered = inputs - choice.unregistered.size();
  if (models.size() > 1) {
    std::string sizes;
    for (std::size_t m = 0; m < models.size(); ++m)
      sizes += (m ? ", " : "") + std::to_string(models[m].image_names.size());
    choice.note = "COLMAP made " + std::to_string(models.size()) + " disconnected models (" + sizes +
                  " images); kept the largest (" + std::to_string(registered) + " images)";
  }
  if (static_cast<double>(registered) < min_fraction * static_cast<double>(inputs))
    throw Error("COLMAP registered " + std::to_string(registered) + " of the " + std::to_string(inputs) +
                " images, fewer than --min-registered " + shortest_text(min_fraction) + " of them" +
                (choice.note.empty() ? "" : " (" + choice.note + ")") +
                "; not registered: " + list_names(choice.unregistered) + advice);
  return choice;
}

}  // namespace nerfcl
