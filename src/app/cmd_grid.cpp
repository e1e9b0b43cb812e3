// nerfcl grid: exports the occupancy grid a skip_empty model was trained with, for inspection — a PNG
// mosaic of its z slices and/or an ASCII PLY of the occupied cell centres.
#include <cxxopts.hpp>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/train/model_io.h"
#include "session.h"

namespace {
int run_grid(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Export the occupancy grid of a model trained with --skip-empty");
  options.add_options()("h,help", "show this help")("model", "model folder written by `nerfcl train`",
                                                    cxxopts::value<std::string>())(
      "png", "slice mosaic to write (default: MODEL/occupancy.png)", cxxopts::value<std::string>())(
      "ply", "also write the occupied cell centres as a PLY point list", cxxopts::value<std::string>())(
      "device", "OpenCL device: index or name substring", cxxopts::value<std::string>());
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("model")) throw nerfcl::Error("--model DIR is required");
  const std::string model_dir = parsed["model"].as<std::string>();
  const nerfcl::TrainConfig config = nerfcl::read_model_config(model_dir);
  if (!config.skip_empty)
    throw nerfcl::Error("model '" + model_dir + "' was trained without --skip-empty: it has no occupancy grid");
  auto ctx = nerfcl::app::open_device(parsed.count("device") ? parsed["device"].as<std::string>() : config.device);
  nerfcl::LoadedModel model = nerfcl::load_model(*ctx, model_dir, {1, 1, 1}, 1);
  const nerfcl::OccupancyGrid& grid = model.pipeline->march_pass()->grid();
  const std::string png = parsed.count("png") ? parsed["png"].as<std::string>() : model_dir + "/occupancy.png";
  grid.export_slices_png(png);
  std::cout << "occupancy grid " << grid.resolution() << "^3, " << 100.0 * grid.occupied_fraction()
            << "% occupied: slices -> " << png << "\n";
  if (parsed.count("ply")) {
    grid.export_ply(parsed["ply"].as<std::string>());
    std::cout << "occupied cell centres -> " << parsed["ply"].as<std::string>() << "\n";
  }
  return 0;
}
const nerfcl::app::CommandRegistrar registrar("grid", "export a skip-empty model's occupancy grid (PNG slices, PLY)",
                                              run_grid);
}  // namespace
