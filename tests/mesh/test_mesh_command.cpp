// nerfcl mesh end to end: a briefly trained lego_100 model -> a coloured closed-where-it-can PLY and a
// preview picture; bad input exits non-zero and writes nothing.
#include <catch2/catch.hpp>
#include <filesystem>

#include "nerfcl/data/image_io.h"
#include "nerfcl/mesh/triangle_mesh.h"
#include "support/test_context.h"

using namespace nerfcl;
using nerfcl::testing::run_nerfcl;
namespace fs = std::filesystem;

TEST_CASE("nerfcl mesh writes the surface of a trained model with colours and a preview", "[mesh][mesh_e2e]") {
  const fs::path dir = fs::temp_directory_path() / "nerfcl_mesh_e2e";
  fs::remove_all(dir);
  const std::string model = (dir / "model").string();
  const auto train =
      run_nerfcl("train --data " + std::string(NERFCL_SOURCE_DIR) +
                 "/data/lego_100 --steps 300 --eval-every 0 --max-test-views 1 --no-progress --out " + model);
  INFO(train.output);
  REQUIRE(train.exit_code == 0);
  const std::string ply = (dir / "lego.ply").string(), png = (dir / "lego.png").string();
  const auto mesh_run = run_nerfcl("mesh --model " + model + " --out " + ply + " --resolution 64 --preview " + png +
                                   " --preview-width 64");
  INFO(mesh_run.output);
  REQUIRE(mesh_run.exit_code == 0);
  CHECK_THAT(mesh_run.output, Catch::Contains("skipped as empty by the occupancy grid"));
  const TriangleMesh mesh = read_ply(ply);
  CHECK(mesh.triangles.size() > 500);
  REQUIRE(mesh.colors.size() == mesh.vertices.size());
  // The lego lies inside the Blender box; its colours are the model's, not all one value.
  bool varied = false;
  for (const auto& v : mesh.vertices)
    for (float x : v) REQUIRE(std::fabs(x) <= 1.5f + 1e-4f);
  for (const auto& c : mesh.colors) varied = varied || std::fabs(c[0] - mesh.colors[0][0]) > 0.1f;
  CHECK(varied);
  const Image preview = read_image(png);
  CHECK(preview.width == 64);
  // Some pixels show the mesh (not the white background).
  std::size_t covered = 0;
  for (std::size_t p = 0; p < preview.data.size() / preview.channels; ++p)
    covered += preview.data[p * preview.channels] < 0.95f;
  CHECK(covered > 64 * 64 / 20);

  const std::string bad = (dir / "lego.stl").string();
  const auto refused = run_nerfcl("mesh --model " + model + " --out " + bad);
  CHECK(refused.exit_code != 0);
  CHECK_THAT(refused.output, Catch::Contains(".ply or .obj"));
  CHECK_FALSE(fs::exists(bad));
  const auto too_high = run_nerfcl("mesh --model " + model + " --out " + (dir / "none.ply").string() +
                                   " --resolution 32 --threshold 1e9");
  CHECK(too_high.exit_code != 0);
  CHECK_THAT(too_high.output, Catch::Contains("no surface"));
  CHECK_FALSE(fs::exists(dir / "none.ply"));
  fs::remove_all(dir);
}
