// nerfcl info: prints what a scene holds (format, views per split, image size, focal, near/far,
// bounds, background) from its metadata and image headers, without decoding any image.
#include <cxxopts.hpp>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/util/error.h"

namespace {
int run_info(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Describe a scene: Blender, transforms.json, COLMAP or LLFF folder, or Tiny NeRF .npz");
  options.add_options()("data", "scene path", cxxopts::value<std::string>())(
      "downscale", "box-filter factor applied at load", cxxopts::value<int>()->default_value("1"))(
      "llff-factor", "LLFF: read images_<K>/ (1 = images/)", cxxopts::value<int>()->default_value("8"))(
      "background", "auto | white | black, as `nerfcl train --background` (auto: white for Blender, else black)",
      cxxopts::value<std::string>()->default_value("auto"))("h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("data")) throw nerfcl::Error("--data PATH is required");
  nerfcl::LoadOptions load;
  load.downscale = parsed["downscale"].as<int>();
  load.llff_factor = parsed["llff-factor"].as<int>();
  // The choices training accepts, so that info describes the scene as `train` will load it.
  const std::string background = parsed["background"].as<std::string>();
  if (background != "auto" && background != "white" && background != "black")
    throw nerfcl::Error("--background must be auto, white or black, got '" + background + "'");
  if (background != "auto") load.background = nerfcl::parse_background(background);
  std::cout << nerfcl::format_scene_summary(nerfcl::inspect_scene(parsed["data"].as<std::string>(), load));
  return 0;
}
const nerfcl::app::CommandRegistrar registrar("info", "describe a scene (views, sizes, focal, bounds)", run_info);
}  // namespace
