// nerfcl compare-poses: the camera poses of one transforms.json against another's after the best similarity
// (Umeyama), e.g. what `nerfcl process` recovered against a capture's known poses.
#include <cxxopts.hpp>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/capture/similarity.h"
#include "nerfcl/data/transforms_loader.h"
#include "nerfcl/util/error.h"

namespace {
namespace fs = std::filesystem;

// Frames of a transforms.json (a file, or a folder holding one) by normal file path, poses as nerfcl reads them.
std::map<std::string, std::array<float, 16>> frames_of(const std::string& where) {
  const std::string path = fs::is_directory(where) ? (fs::path(where) / "transforms.json").string() : where;
  std::ifstream file(path);
  if (!file) throw nerfcl::Error("cannot read '" + path + "'");
  std::stringstream text;
  text << file.rdbuf();
  const nerfcl::TransformsFile parsed = nerfcl::parse_transforms_json(text.str(), path);
  std::map<std::string, std::array<float, 16>> frames;
  for (const nerfcl::TransformsFrame& frame : parsed.frames)
    frames[fs::path(frame.file_path).lexically_normal().string()] =
        nerfcl::transforms_pose_to_world(frame.transform_matrix, parsed);
  return frames;
}

int run_compare_poses(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Compare the camera poses of a scene's transforms.json with reference poses after the "
                           "best similarity transform (Umeyama): centre and rotation errors");
  options.add_options()("h,help", "show this help")("data", "scene folder or transforms.json to check",
                                                    cxxopts::value<std::string>())(
      "reference", "scene folder or transforms.json with the known poses", cxxopts::value<std::string>())(
      "match",
      "name: frames with the same file_path; order: the k-th frame of each by file_path (a video's frames "
      "against the photos it was made of)",
      cxxopts::value<std::string>()->default_value("name"));
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("data") || !parsed.count("reference"))
    throw nerfcl::Error("--data SCENE and --reference SCENE are required");
  const std::string match = parsed["match"].as<std::string>();
  if (match != "name" && match != "order") throw nerfcl::Error("--match must be name or order, got '" + match + "'");
  const auto estimated = frames_of(parsed["data"].as<std::string>());
  const auto reference = frames_of(parsed["reference"].as<std::string>());
  std::vector<std::array<float, 16>> a, b;
  std::vector<std::string> names;
  if (match == "name") {
    for (const auto& [name, pose] : estimated) {
      const auto it = reference.find(name);
      if (it == reference.end()) continue;
      a.push_back(pose);
      b.push_back(it->second);
      names.push_back(name);
    }
  } else {
    if (estimated.size() != reference.size())
      throw nerfcl::Error("--match order needs as many frames in each (" + std::to_string(estimated.size()) + " and " +
                          std::to_string(reference.size()) + ")");
    auto it = reference.begin();
    for (const auto& [name, pose] : estimated) {
      a.push_back(pose);
      b.push_back((it++)->second);
      names.push_back(name);
    }
  }
  if (a.size() < 3)
    throw nerfcl::Error("only " + std::to_string(a.size()) + " frames are in both (by " + match + "); need 3");
  const nerfcl::PoseComparison c = nerfcl::compare_poses(a, b);
  std::size_t worst = 0;
  for (std::size_t i = 1; i < c.centre_errors.size(); ++i)
    if (c.centre_errors[i] > c.centre_errors[worst]) worst = i;
  std::cout << std::setprecision(4) << a.size() << " frames compared (" << estimated.size() << " in --data, "
            << reference.size() << " in --reference); similarity scale " << c.transform.scale << "\n"
            << "camera centres: median error " << c.median_centre_error << " ("
            << 100 * c.median_centre_error / c.rig_radius << "% of the rig radius " << c.rig_radius << "), max "
            << c.max_centre_error << " (" << 100 * c.max_centre_error / c.rig_radius << "%, " << names[worst] << ")\n"
            << "rotations: median error " << c.median_rotation_error << " deg, max " << c.max_rotation_error
            << " deg\n";
  return 0;
}

const nerfcl::app::CommandRegistrar registrar("compare-poses",
                                              "compare a scene's camera poses with known ones (after a similarity)",
                                              run_compare_poses);
}  // namespace
