// nerfcl mesh: the isosurface of a trained model's density as a coloured PLY or OBJ, and a preview picture.
#include <chrono>
#include <cmath>
#include <cxxopts.hpp>
#include <iostream>
#include <optional>

#include "command.h"
#include "command_line.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/mesh/field_sampling.h"
#include "nerfcl/mesh/isosurface.h"
#include "nerfcl/mesh/mesh_preview.h"
#include "nerfcl/train/march_pass.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/util/error.h"
#include "session.h"
#include "train_options.h"

namespace {

// The default threshold: instant-ngp's marching-cubes level 2.5 in its unit-cube world, which is 0.33 of
// nerfcl's (data/transforms_loader.h): densities scale inversely with length, so 2.5 / 0.33 per world unit
// would be the same optical depth per ngp unit; that is 7.6 here, rounded to 8 (the Blender world).
constexpr float kDefaultThreshold = 8.0f;

int run_mesh(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Extract a trained model's surface (density isosurface) as a coloured mesh");
  options.add_options()("h,help", "show this help")("model", "model folder written by `nerfcl train`",
                                                    cxxopts::value<std::string>())(
      "out", "mesh file to write: .ply (binary) or .obj", cxxopts::value<std::string>())(
      "resolution", "lattice points per axis over the scene box", cxxopts::value<int>()->default_value("256"))(
      "threshold", "density of the surface (per world unit)",
      cxxopts::value<float>()->default_value(std::to_string(kDefaultThreshold)))(
      "no-colors", "leave the vertex colours out")("preview",
                                                   "also write a picture of the mesh (PNG), seen from the "
                                                   "first test view",
                                                   cxxopts::value<std::string>())(
      "preview-width", "width of the preview in pixels", cxxopts::value<int>()->default_value("400"))(
      "device", "OpenCL device: index or name substring", cxxopts::value<std::string>());
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("model") || !parsed.count("out")) throw nerfcl::Error("--model DIR and --out FILE are required");
  const std::string out = parsed["out"].as<std::string>();
  const std::string ext = std::filesystem::path(out).extension().string();
  if (ext != ".ply" && ext != ".obj") throw nerfcl::Error("--out must end in .ply or .obj, got '" + out + "'");
  const int resolution = parsed["resolution"].as<int>();
  const float threshold = parsed["threshold"].as<float>();
  if (!(threshold > 0 && std::isfinite(threshold))) throw nerfcl::Error("--threshold must be positive");
  const int preview_width = parsed["preview-width"].as<int>();
  if (preview_width < 16 || preview_width > 4096) throw nerfcl::Error("--preview-width must be in [16, 4096]");

  const std::string model_dir = parsed["model"].as<std::string>();
  const nerfcl::TrainConfig config = nerfcl::read_model_config(model_dir);
  if (config.scene_box.size() != 6) throw nerfcl::Error("model '" + model_dir + "' has no resolved scene box");
  if (config.scene_space == "ndc")
    throw nerfcl::Error(
        "model '" + model_dir + "' was trained in NDC (a forward-facing capture): its density lives " +
        "in the NDC volume, not in world space, so it has no world mesh; train with --scene-space world");
  auto ctx = nerfcl::app::open_device(parsed.count("device") ? parsed["device"].as<std::string>() : config.device);
  nerfcl::LoadedModel model = nerfcl::load_model(*ctx, model_dir, {1, 1, 1});
  nerfcl::NerfPipeline& pipeline = *model.pipeline;
  // The fine network when there is one: it is the one trained on the samples near surfaces.
  nerfcl::RadianceField& field = pipeline.fine_field() ? *pipeline.fine_field() : pipeline.coarse_field();
  const nerfcl::DensityActivation activation = nerfcl::density_activation_named(config.density_activation);
  nerfcl::Aabb box{{config.scene_box[0], config.scene_box[1], config.scene_box[2]},
                   {config.scene_box[3], config.scene_box[4], config.scene_box[5]}};
  // A contracted model's surface is meshed over its inner cube, where contracted space is world space
  // normalised (render/contraction.h); the vertices go back to world units below. The shell beyond is
  // squeezed towards infinity: no mesh there.
  const std::optional<nerfcl::ContractionFrame> contraction = nerfcl::config_contraction(config);
  if (contraction) box = {{-1, -1, -1}, {1, 1, 1}};
  nerfcl::OccupancyMask mask;
  if (nerfcl::MarchPass* march = pipeline.march_pass()) {
    const nerfcl::OccupancyGrid& grid = march->grid();
    mask.box = grid.box();
    mask.resolution = grid.resolution();
    mask.occupied = grid.occupancy().download();
  }
  const auto start = std::chrono::steady_clock::now();
  nerfcl::LatticeStats stats;
  const nerfcl::DensityLattice lattice = nerfcl::sample_density(*ctx, field, activation, box, resolution, mask, &stats);
  nerfcl::TriangleMesh mesh = nerfcl::extract_isosurface(lattice, threshold);
  if (mesh.triangles.empty())
    throw nerfcl::Error("no surface at density " + std::to_string(threshold) + ": try a lower --threshold");
  if (!parsed.count("no-colors"))
    mesh.colors = nerfcl::sample_colors(*ctx, field, mesh.vertices, nerfcl::vertex_normals(mesh));
  if (contraction)  // x = centre + y / unit: a translation and a uniform scale keep the normals and winding
    for (std::array<float, 3>& v : mesh.vertices)
      for (int a = 0; a < 3; ++a) v[a] = contraction->centre[a] + v[a] / contraction->unit;
  nerfcl::write_mesh(out, mesh);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cout << "wrote " << out << ": " << mesh.vertices.size() << " vertices, " << mesh.triangles.size()
            << " triangles (" << resolution << "^3 lattice, " << stats.evaluated << " points evaluated, "
            << stats.skipped << " skipped as empty by the occupancy grid, " << seconds << " s)\n";

  if (parsed.count("preview")) {
    nerfcl::LoadOptions load = nerfcl::scene_load_options(config, {"test"});
    load.max_views_per_split = 1;
    nerfcl::Scene scene = nerfcl::load_scene(nerfcl::app::resolve_project_path(config.data), load);
    if (scene.test.empty()) {
      load.splits = {"train"};
      scene = nerfcl::load_scene(nerfcl::app::resolve_project_path(config.data), load);
    }
    const nerfcl::View& view = scene.test.empty() ? scene.train.front() : scene.test.front();
    nerfcl::Intrinsics k = view.intrinsics;
    const float scale = static_cast<float>(preview_width) / k.width;
    k.width = preview_width;
    k.height = static_cast<int>(std::lround(k.height * scale));
    k.fx *= scale, k.fy *= scale, k.cx *= scale, k.cy *= scale;
    const std::string preview = parsed["preview"].as<std::string>();
    nerfcl::write_image(preview, nerfcl::render_mesh_preview(mesh, view.camera_to_world, k));
    std::cout << "wrote " << preview << " (seen from view " << view.name << ")\n";
  }
  return 0;
}

const nerfcl::app::CommandRegistrar registrar("mesh", "extract a trained model's surface as a coloured PLY/OBJ mesh",
                                              run_mesh);
}  // namespace
