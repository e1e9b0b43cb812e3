// nerfcl process: a folder of photos or a video -> a scene folder `nerfcl train --data` reads (COLMAP and
// ffmpeg underneath; docs/capture.md).
#include <cxxopts.hpp>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/capture/colmap_stages.h"
#include "nerfcl/capture/process.h"
#include "nerfcl/util/error.h"
#include "nerfcl/util/stop_signals.h"

namespace {

int run_process(int argc, char** argv) {
  nerfcl::ProcessOptions defaults;
  std::string models;
  for (const std::string& m : nerfcl::offered_camera_models()) models += (models.empty() ? "" : ", ") + m;
  cxxopts::Options options(argv[0],
                           "Make a scene from photos or a video: COLMAP finds the cameras, and the scene folder gets "
                           "nerfstudio's layout (images/, images_2/4/8, sparse/0, transforms.json)");
  options.add_options()("h,help", "show this help")("images", "folder of photos (.jpg, .jpeg, .png; one camera)",
                                                    cxxopts::value<std::string>())(
      "video", "video file (any format ffmpeg reads)", cxxopts::value<std::string>())(
      "out", "scene folder to write (must be empty or absent, unless --overwrite)", cxxopts::value<std::string>())(
      "overwrite", "replace a non-empty --out folder (only once the new scene is complete)")(
      "matcher", "exhaustive (default for photos) or sequential (default for a video)", cxxopts::value<std::string>())(
      "vocab-tree",
      "sequential matching: a COLMAP vocabulary tree file, which turns loop "
      "detection on (off without one)",
      cxxopts::value<std::string>())("camera-model",
                                     "COLMAP camera model: " + models + " (the last four are undistorted to PINHOLE)",
                                     cxxopts::value<std::string>()->default_value(defaults.camera_model))(
      "frames", "video: frames to keep, the sharpest of each window",
      cxxopts::value<int>()->default_value(std::to_string(defaults.frames)))(
      "downscales", "write images_2 ... images_(2^N) (0 = none)",
      cxxopts::value<int>()->default_value(std::to_string(defaults.downscales)))(
      "max-size", "box-downscale images/ so its largest side is at most this many pixels (0 = as shot)",
      cxxopts::value<int>()->default_value("0"))("min-registered",
                                                 "fail unless COLMAP registers at least this fraction of the images",
                                                 cxxopts::value<double>()->default_value("0.8"));
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  nerfcl::ProcessOptions process;
  if (parsed.count("images")) process.images = parsed["images"].as<std::string>();
  if (parsed.count("video")) process.video = parsed["video"].as<std::string>();
  if (parsed.count("out")) process.out = parsed["out"].as<std::string>();
  if (parsed.count("matcher")) process.matcher = parsed["matcher"].as<std::string>();
  if (parsed.count("vocab-tree")) process.vocab_tree = parsed["vocab-tree"].as<std::string>();
  process.camera_model = parsed["camera-model"].as<std::string>();
  process.frames = parsed["frames"].as<int>();
  process.downscales = parsed["downscales"].as<int>();
  process.max_size = parsed["max-size"].as<int>();
  process.min_registered = parsed["min-registered"].as<double>();
  process.overwrite = parsed.count("overwrite") > 0;
  if (parsed.count("frames") && process.video.empty()) throw nerfcl::Error("--frames applies to --video only");
  // Ctrl-C ends the running tool and removes the half-made scene (process_capture checks the request).
  const nerfcl::StopSignals stop_signals;
  const nerfcl::ProcessReport report = nerfcl::process_capture(process, std::cout);
  std::cout << "wrote " << process.out << ": " << report.registered << " of " << report.inputs
            << " images registered; train it with `nerfcl train --data " << process.out << "`\n";
  return 0;
}

const nerfcl::app::CommandRegistrar registrar("process",
                                              "make a scene from photos or a video (COLMAP finds the cameras)",
                                              run_process);
}  // namespace
