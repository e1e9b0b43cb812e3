// The scene-space rule end to end: fern (LLFF, forward-facing) trains in NDC by default, its model keeps
// the NDC frame (near plane 0.75 / 0.9 of the scene's near) and evaluates; --scene-space world keeps world
// space; a world box with "auto" on fern is refused; the mesh command refuses an NDC model. A 360-degree
// capture (beer, COLMAP, no alpha) trains contracted, evaluates, and meshes its inner cube in world units.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "nerfcl/mesh/triangle_mesh.h"
#include "nerfcl/train/scene_device.h"
#include "support/shared_data.h"
#include "support/test_context.h"

using nerfcl::testing::run_nerfcl;
namespace fs = std::filesystem;

namespace {
nlohmann::json model_config(const fs::path& model) {
  std::ifstream file(model / "config.json");
  return nlohmann::json::parse(file);
}
}  // namespace

TEST_CASE("fern trains in NDC by the auto rule, world space on request", "[train][ndc]") {
  const fs::path dir = fs::temp_directory_path() / "nerfcl_scene_space";
  fs::remove_all(dir);
  const std::string fern = std::string(NERFCL_SOURCE_DIR) + "/data/fern";
  const std::string common =
      " --data " + fern + " --downscale 3 --steps 40 --eval-every 0 --max-test-views 1 --no-progress";
  const auto ndc = run_nerfcl("train" + common + " --out " + (dir / "ndc").string());
  INFO(ndc.output);
  REQUIRE(ndc.exit_code == 0);
  const nlohmann::json config = model_config(dir / "ndc");
  CHECK(config["scene_space"] == "ndc");
  CHECK(config["ndc_frame"].size() == 15);
  CHECK(config["near_plane"] == 0.0);
  CHECK(config["far_plane"] == 1.0);
  CHECK(config["scene_box"] == nlohmann::json({-1.5, -1.5, -1.0, 1.5, 1.5, 1.0}));
  // The default preset's occupancy threshold "by the scene" (< 0): the bounded-scene value here.
  CHECK(config["occupancy_threshold"].get<float>() == nerfcl::kOccupancyThreshold);
  // The NDC frame's near plane: 0.75 of fern's smallest near bound, of which the loader's near plane is 0.9.
  const auto info = run_nerfcl("info --data " + fern + " --downscale 3");
  REQUIRE(info.exit_code == 0);
  const std::size_t at = info.output.find("near/far");
  REQUIRE(at != std::string::npos);
  const double scene_near = std::stod(info.output.substr(at + 8));
  CHECK(config["ndc_frame"][12].get<double>() == Approx(0.75 / 0.9 * scene_near).epsilon(1e-3));
  // The model evaluates through the same NDC rays (a PSNR above the 40-step start; not NaN).
  const auto eval =
      run_nerfcl("eval --model " + (dir / "ndc").string() + " --max-views 1 --json " + (dir / "ndc.json").string());
  INFO(eval.output);
  REQUIRE(eval.exit_code == 0);
  std::ifstream scores(dir / "ndc.json");
  const nlohmann::json result = nlohmann::json::parse(scores);
  CHECK(result["psnr_mean"].get<double>() > 12.0);
  const auto mesh = run_nerfcl("mesh --model " + (dir / "ndc").string() + " --out " + (dir / "fern.ply").string());
  CHECK(mesh.exit_code != 0);
  CHECK_THAT(mesh.output, Catch::Contains("trained in NDC"));
  CHECK_FALSE(fs::exists(dir / "fern.ply"));

  const auto world = run_nerfcl("train" + common + " --scene-space world --out " + (dir / "world").string());
  INFO(world.output);
  REQUIRE(world.exit_code == 0);
  CHECK(model_config(dir / "world")["scene_space"] == "world");
  CHECK(model_config(dir / "world")["near_plane"].get<double>() > 1.0);
  {
    std::ofstream box(dir / "box.json");
    box << "{\"scene_box\": [-50, -50, -50, 50, 50, 50]}";
  }
  const auto refused =
      run_nerfcl("train" + common + " --config " + (dir / "box.json").string() + " --out " + (dir / "boxed").string());
  CHECK(refused.exit_code != 0);
  CHECK_THAT(refused.output, Catch::Contains("scene_box was given"));
  CHECK_FALSE(fs::exists(dir / "boxed" / "config.json"));
  fs::remove_all(dir);
}

TEST_CASE("a 360-degree capture trains contracted by the auto rule, evaluates, and meshes in world units",
          "[train][contract]") {
  if (!nerfcl::testing::have_shared_data("captures/beer_colmap")) return;
  const std::string beer = nerfcl::testing::shared_data_root() + "/captures/beer_colmap";
  const fs::path dir = fs::temp_directory_path() / "nerfcl_scene_space_contract";
  fs::remove_all(dir);
  const std::string loaded = " --data " + beer + " --downscale 16 --eval-every 0 --max-test-views 1 --no-progress";
  const std::string common = loaded + " --steps 60";
  const auto contracted = run_nerfcl("train" + common + " --out " + (dir / "contract").string());
  INFO(contracted.output);
  REQUIRE(contracted.exit_code == 0);
  const nlohmann::json config = model_config(dir / "contract");
  CHECK(config["scene_space"] == "contract");
  REQUIRE(config["contract_frame"].size() == 4);
  const double unit = config["contract_frame"][3].get<double>();
  CHECK(unit > 0);
  CHECK(config["scene_box"] == nlohmann::json({-2.0, -2.0, -2.0, 2.0, 2.0, 2.0}));
  CHECK(config["far_plane"].get<double>() == Approx(1e4 / unit).epsilon(1e-5));
  // The default preset's occupancy threshold "by the scene": the contracted capture's value.
  CHECK(config["occupancy_threshold"].get<float>() == nerfcl::kContractedOccupancyThreshold);
  const auto eval = run_nerfcl("eval --model " + (dir / "contract").string() + " --max-views 1 --json " +
                               (dir / "contract.json").string());
  INFO(eval.output);
  REQUIRE(eval.exit_code == 0);
  std::ifstream scores(dir / "contract.json");
  const double psnr = nlohmann::json::parse(scores)["psnr_mean"].get<double>();
  CHECK(psnr > 12.0);  // 60 steps: well above a constant image (~9 dB here), and not NaN

  // The inner cube's surface, in world units: every vertex within centre +- 1 / unit.
  const fs::path ply = dir / "beer.ply";
  const auto mesh = run_nerfcl("mesh --model " + (dir / "contract").string() + " --out " + ply.string() +
                               " --resolution 48 --threshold 1 --no-colors");
  INFO(mesh.output);
  REQUIRE(mesh.exit_code == 0);
  const nerfcl::TriangleMesh read = nerfcl::read_ply(ply.string());
  REQUIRE(!read.vertices.empty());
  const double half = 1.0 / unit;
  for (const auto& v : read.vertices)
    for (int a = 0; a < 3; ++a) {
      const double centre = config["contract_frame"][a].get<double>();
      REQUIRE(std::fabs(v[a] - centre) <= half * (1 + 1e-5));
    }
  // World units, not the normalised ones: the beer's inner cube is ~5 world units across each half
  // (half = 1 / unit = 4.98 at this downscale), where normalised vertices would stay within 1 of the
  // centre. Its 60-step density fills the cube, so the surface reaches near every face (measured 98% of
  // half on each axis); half of it on every axis holds only in world units.
  REQUIRE(half > 2.0);
  for (int a = 0; a < 3; ++a) {
    const double centre = config["contract_frame"][a].get<double>();
    double extent = 0;
    for (const auto& v : read.vertices) extent = std::max(extent, std::fabs(v[a] - centre));
    INFO("axis " << a << ": vertices reach " << extent << " from the centre, half width " << half);
    CHECK(extent > 0.5 * half);
  }

  // --contract-inner-scale sizes the inner cube about the same centre: half width in proportion to it.
  const double preset_scale = config["contract_inner_scale"].get<double>();
  const auto smaller =
      run_nerfcl("train" + loaded + " --steps 2 --contract-inner-scale 0.125 --occupancy-threshold 0.02 --out " +
                 (dir / "smaller").string());
  INFO(smaller.output);
  REQUIRE(smaller.exit_code == 0);
  const nlohmann::json smaller_config = model_config(dir / "smaller");
  CHECK(smaller_config["occupancy_threshold"].get<float>() == 0.02f);  // a value given wins over "by the scene"
  for (int a = 0; a < 3; ++a) CHECK(smaller_config["contract_frame"][a] == config["contract_frame"][a]);
  // Both units are 1 / (scale * the same float offset), each rounded once to float: 2 ulp of the ratio.
  CHECK(smaller_config["contract_frame"][3].get<double>() / unit == Approx(preset_scale / 0.125).epsilon(1e-6));
  const auto refused =
      run_nerfcl("train" + loaded + " --steps 2 --contract-inner-scale 0 --out " + (dir / "zero").string());
  CHECK(refused.exit_code != 0);
  CHECK_THAT(refused.output, Catch::Contains("contract_inner_scale"));
  CHECK_FALSE(fs::exists(dir / "zero" / "config.json"));

  const auto world = run_nerfcl("train" + common + " --scene-space world --out " + (dir / "world").string());
  INFO(world.output);
  REQUIRE(world.exit_code == 0);
  CHECK(model_config(dir / "world")["scene_space"] == "world");
  CHECK(model_config(dir / "world")["contract_frame"].empty());
  CHECK(model_config(dir / "world")["occupancy_threshold"].get<float>() == nerfcl::kOccupancyThreshold);
  fs::remove_all(dir);
}
