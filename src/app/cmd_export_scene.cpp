// nerfcl export-scene: writes a downscaled Blender-format copy of a Blender scene (how the bundled
// data/lego_100 was made; see data/README.md), or the scene as transforms.json or a COLMAP text model.
#include <cxxopts.hpp>
#include <iostream>
#include <sstream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/data/scene_convert.h"
#include "nerfcl/data/scene_export.h"
#include "nerfcl/util/error.h"

namespace {
std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> items;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ','))
    if (!item.empty()) items.push_back(item);
  return items;
}

int run_export_scene(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Export a Blender scene: box-downscaled (premultiplied RGBA average) as a Blender folder, "
                           "or unchanged as transforms.json or a COLMAP text model (the Blender output's options "
                           "are refused with those)");
  options.add_options()("data", "source Blender scene folder", cxxopts::value<std::string>())(
      "out", "output folder", cxxopts::value<std::string>())(
      "format",
      "blender (a Blender copy), transforms (instant-ngp / nerfstudio transforms.json) or colmap (a COLMAP "
      "text model); the last two copy the images unchanged",
      cxxopts::value<std::string>()->default_value("blender"))("h,help", "show this help");
  // Refused with --format transforms or colmap, which write the scene as it is (convert an exported copy).
  options.add_options("Blender output")("downscale", "box-filter factor", cxxopts::value<int>()->default_value("1"))(
      "splits", "comma-separated splits to write", cxxopts::value<std::string>()->default_value("train,val,test"))(
      "canvas", "zoom out: centre each image on a transparent canvas S times its size, same focal",
      cxxopts::value<int>()->default_value("1"))("test-every", "keep every K-th frame of val and test",
                                                 cxxopts::value<int>()->default_value("1"))(
      "max-per-split", "keep at most N frames per split (0 = all)", cxxopts::value<int>()->default_value("0"));
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("data") || !parsed.count("out")) throw nerfcl::Error("--data SRC and --out DIR are required");
  const std::string format = parsed["format"].as<std::string>();
  if (format == "transforms" || format == "colmap") {
    for (const char* option : {"downscale", "canvas", "test-every", "max-per-split", "splits"})
      if (parsed.count(option))
        throw nerfcl::Error(std::string("--") + option +
                            " applies to --format blender only (convert an exported copy)");
    const std::string out = parsed["out"].as<std::string>();
    const nerfcl::ConvertReport report = nerfcl::convert_blender_scene(
        parsed["data"].as<std::string>(), out,
        format == "transforms" ? nerfcl::ConvertFormat::Transforms : nerfcl::ConvertFormat::ColmapText);
    std::cout << "wrote " << report.views_written << " views as " << format << " to " << out << "\n";
    return 0;
  }
  if (format != "blender") throw nerfcl::Error("--format must be blender, transforms or colmap, got '" + format + "'");
  nerfcl::ExportOptions export_options;
  export_options.out_dir = parsed["out"].as<std::string>();
  export_options.downscale = parsed["downscale"].as<int>();
  export_options.splits = split_list(parsed["splits"].as<std::string>());
  export_options.test_every = parsed["test-every"].as<int>();
  export_options.canvas = parsed["canvas"].as<int>();
  export_options.max_views_per_split = parsed["max-per-split"].as<int>();
  const nerfcl::ExportReport report = nerfcl::export_blender_scene(parsed["data"].as<std::string>(), export_options);
  std::cout << "wrote " << report.views_written << " views (";
  for (std::size_t i = 0; i < report.splits_written.size(); ++i)
    std::cout << (i ? ", " : "") << report.splits_written[i];
  std::cout << ") to " << export_options.out_dir << "\n";
  return 0;
}
const nerfcl::app::CommandRegistrar registrar(
    "export-scene", "write a scene as a (downscaled) Blender copy, transforms.json or COLMAP text", run_export_scene);
}  // namespace
