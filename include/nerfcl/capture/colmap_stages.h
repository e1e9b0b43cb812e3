// The COLMAP command lines of `nerfcl process` (feature extraction, matching, mapping, undistortion), run
// headless on the CPU, and the choice among the models the mapper writes.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace nerfcl {

enum class Matcher { Exhaustive, Sequential };
Matcher parse_matcher(const std::string& name);  // "exhaustive" | "sequential"; throws Error otherwise
const char* matcher_name(Matcher matcher);

// The camera models `nerfcl process` offers (COLMAP's names). Those nerfcl's loaders read with their lens
// (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV) keep the images as shot; the others (FULL_OPENCV
// and the fisheyes) are undistorted by COLMAP into PINHOLE images.
const std::vector<std::string>& offered_camera_models();
bool camera_model_needs_undistortion(const std::string& model);
// Throws Error naming the offered models when model is not one of them.
void check_camera_model(const std::string& model);

// Arguments (after the executable) of each stage. One camera for all images (a capture from one lens),
// SIFT and matching on the CPU; the sequential matcher detects loops only with a vocabulary tree file.
std::vector<std::string> extractor_arguments(const std::string& database, const std::string& images,
                                             const std::string& camera_model);
std::vector<std::string> matcher_arguments(Matcher matcher, const std::string& database, const std::string& vocab_tree);
std::vector<std::string> mapper_arguments(const std::string& database, const std::string& images,
                                          const std::string& output);
std::vector<std::string> undistorter_arguments(const std::string& images, const std::string& model,
                                               const std::string& output);

// Runs `colmap <arguments>` with Qt's offscreen platform, its output appended to log_path. Throws Error
// naming the stage, how it ended and the end of its log when it does not exit 0.
void run_colmap(const std::string& colmap, const std::string& stage, const std::vector<std::string>& arguments,
                const std::string& log_path);

// One model written by the mapper (<output>/0, /1, ...).
struct MapperModel {
  std::string folder;
  std::vector<std::string> image_names;  // its registered images
  std::size_t points = 0;
};
// The models under a mapper output folder, in folder-number order (none when it holds no model).
std::vector<MapperModel> read_mapper_models(const std::string& output);

// The model to keep: the one with the most registered images (the first on ties). Throws Error when there
// is none, or when it registers fewer than min_fraction of the inputs: the message counts the registered
// images, names those left out and, with several models, says how the images split among them.
struct ModelChoice {
  std::size_t kept = 0;
  std::vector<std::string> unregistered;  // inputs the kept model lacks, in input order
  std::string note;                       // "", or what was done about several models
};
ModelChoice choose_model(const std::vector<MapperModel>& models, const std::vector<std::string>& input_names,
                         double min_fraction);

// "a.jpg, b.jpg, ... (12 more)": at most `shown` names.
std::string list_names(const std::vector<std::string>& names, std::size_t shown = 20);

}  // namespace nerfcl
