// nerfcl make-scene: writes an analytic test scene as a Blender folder (how data/thin_100 was made).
#include <cxxopts.hpp>
#include <iomanip>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/data/synthetic_scene.h"
#include "nerfcl/util/error.h"

namespace {
int run_make_scene(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Write the thin-object test scene (a microphone on a tripod: thin dark metal rods and a "
                           "ball, ~4% of the pixels) as a Blender folder");
  options.add_options()("out", "output folder", cxxopts::value<std::string>())(
      "size", "image width = height", cxxopts::value<int>()->default_value("100"))(
      "supersampling", "s x s rays per pixel", cxxopts::value<int>()->default_value("4"))(
      "train-views", "training cameras", cxxopts::value<int>()->default_value("100"))(
      "test-views", "held-out cameras", cxxopts::value<int>()->default_value("25"))("h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("out")) throw nerfcl::Error("--out DIR is required");
  nerfcl::ThinSceneOptions scene;
  scene.out_dir = parsed["out"].as<std::string>();
  scene.size = parsed["size"].as<int>();
  scene.supersampling = parsed["supersampling"].as<int>();
  scene.train_views = parsed["train-views"].as<int>();
  scene.test_views = parsed["test-views"].as<int>();
  const nerfcl::ThinSceneReport report = nerfcl::write_thin_scene(scene);
  std::cout << "wrote " << report.views_written << " views to " << scene.out_dir << "; the object covers " << std::fixed
            << std::setprecision(1) << 100.0 * report.mean_coverage << "% of the pixels\n";
  return 0;
}
const nerfcl::app::CommandRegistrar registrar("make-scene", "write the analytic thin-object test scene",
                                              run_make_scene);
}  // namespace
