// The isosurface of analytic density fields (OpenVDB volume-to-mesh through extract_isosurface): a sphere's
// radius, closure and orientation, a box cut by the lattice border still closed, and the mesh files.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "nerfcl/mesh/isosurface.h"
#include "nerfcl/mesh/triangle_mesh.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {

// sigma(x) = peak * max(0, 1 - |x - c| / (2 r)): linear in the distance, so sigma = peak / 2 exactly on the
// sphere |x - c| = r and the marching interpolation between lattice points is exact along rays from c.
DensityLattice sphere_lattice(int n, double r, const std::array<double, 3>& c, float peak) {
  DensityLattice lattice;
  lattice.box = Aabb{{-1, -1, -1}, {1, 1, 1}};
  lattice.nx = lattice.ny = lattice.nz = n;
  lattice.sigma.resize(static_cast<std::size_t>(n) * n * n);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const std::array<double, 3> p = lattice.point(i, j, k);
        const double d =
            std::sqrt((p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) + (p[2] - c[2]) * (p[2] - c[2]));
        lattice.sigma[static_cast<std::size_t>(i) + n * (j + static_cast<std::size_t>(n) * k)] =
            static_cast<float>(peak * std::max(0.0, 1.0 - d / (2 * r)));
      }
  return lattice;
}

fs::path temp_path(const std::string& name) { return fs::temp_directory_path() / ("nerfcl_mesh_" + name); }

}  // namespace

TEST_CASE("the isosurface of a sphere density has the sphere's radius and is closed and outward", "[mesh]") {
  const double r = 0.55;
  const std::array<double, 3> c{0.07, -0.04, 0.11};
  const TriangleMesh mesh = extract_isosurface(sphere_lattice(64, r, c, 40.0f), 20.0f);
  REQUIRE(mesh.triangles.size() > 1000);
  // Marching-cubes vertices sit on lattice edges where linear interpolation of the (linear-in-distance)
  // field finds sigma = 20: off the sphere by at most the chord error of an edge, h^2 / (8 r) with h = 2 / 64
  // (2.2e-4 = 4e-4 r); OpenVDB then moves each vertex inside its voxel to a feature-preserving position
  // (its dual-contouring step), which adds up to a few 1e-4. Bound: 3e-3 r for the worst vertex, 1e-3 r for
  // the mean radius (the errors of opposite signs average out).
  double worst = 0, mean = 0;
  for (const auto& v : mesh.vertices) {
    const double d =
        std::sqrt((v[0] - c[0]) * (v[0] - c[0]) + (v[1] - c[1]) * (v[1] - c[1]) + (v[2] - c[2]) * (v[2] - c[2]));
    worst = std::max(worst, std::fabs(d - r));
    mean += d / mesh.vertices.size();
  }
  INFO("worst radial error " << worst << ", mean radius " << mean);
  CHECK(worst < 1e-3 * r * 3);
  CHECK(mean == Approx(r).epsilon(1e-3));
  CHECK(is_watertight(mesh));
  // A sphere: Euler characteristic V - E + F = 2, and the enclosed volume 4/3 pi r^3 (faceting loses
  // O(h^2 / r^2) of it: < 1%).
  CHECK(static_cast<long>(mesh.vertices.size()) - static_cast<long>(edge_count(mesh)) +
            static_cast<long>(mesh.triangles.size()) ==
        2);
  CHECK(signed_volume(mesh) == Approx(4.0 / 3.0 * M_PI * r * r * r).epsilon(0.01));
  // Outward: every vertex normal points away from the centre. extract_isosurface orients the whole mesh by
  // its signed volume, so this checks that the winding is consistent triangle to triangle (one flipped face
  // would turn its vertices' normals inward).
  const auto normals = vertex_normals(mesh);
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    const double radial = normals[v][0] * (mesh.vertices[v][0] - c[0]) + normals[v][1] * (mesh.vertices[v][1] - c[1]) +
                          normals[v][2] * (mesh.vertices[v][2] - c[2]);
    REQUIRE(radial > 0);
  }
}

TEST_CASE("an object cut by the lattice's border still gives a closed mesh", "[mesh]") {
  // A sphere centred on the lattice's corner: outside the lattice counts as empty, so the cut is capped.
  const TriangleMesh mesh = extract_isosurface(sphere_lattice(32, 0.8, {1.0, 1.0, 1.0}, 10.0f), 5.0f);
  CHECK(is_watertight(mesh));
  CHECK(signed_volume(mesh) > 0);
}

TEST_CASE("isosurface input errors and an empty field", "[mesh]") {
  DensityLattice lattice = sphere_lattice(16, 0.5, {0, 0, 0}, 10.0f);
  CHECK_THROWS_WITH(extract_isosurface(lattice, 0.0f), Catch::Contains("threshold must be positive"));
  CHECK_THROWS_WITH(extract_isosurface(lattice, std::nanf("")), Catch::Contains("threshold"));
  lattice.sigma[100] = std::nanf("");
  CHECK_THROWS_WITH(extract_isosurface(lattice, 5.0f), Catch::Contains("NaN"));
  lattice.sigma.pop_back();
  CHECK_THROWS_WITH(extract_isosurface(lattice, 5.0f), Catch::Contains("does not match"));
  CHECK(extract_isosurface(sphere_lattice(16, 0.5, {0, 0, 0}, 10.0f), 11.0f).triangles.empty());  // above the peak
}

TEST_CASE("PLY and OBJ files hold the mesh; other extensions are refused", "[mesh]") {
  TriangleMesh mesh = extract_isosurface(sphere_lattice(16, 0.5, {0, 0, 0}, 10.0f), 5.0f);
  mesh.colors.assign(mesh.vertices.size(), {0.25f, 0.5f, 1.0f});
  const fs::path ply = temp_path("sphere.ply"), obj = temp_path("sphere.obj"), bad = temp_path("sphere.stl");
  write_mesh(ply.string(), mesh);
  const TriangleMesh back = read_ply(ply.string());
  CHECK(back.vertices == mesh.vertices);
  CHECK(back.triangles == mesh.triangles);
  REQUIRE(back.colors.size() == mesh.colors.size());
  CHECK(back.colors[0][0] == Approx(64 / 255.0f));  // 0.25 * 255 = 63.75 -> 64
  CHECK(back.colors[0][2] == 1.0f);
  write_mesh(obj.string(), mesh);
  std::ifstream text(obj);
  std::size_t v = 0, f = 0;
  for (std::string line; std::getline(text, line);) {
    v += line.rfind("v ", 0) == 0;
    f += line.rfind("f ", 0) == 0;
  }
  CHECK(v == mesh.vertices.size());
  CHECK(f == mesh.triangles.size());
  CHECK_THROWS_WITH(write_mesh(bad.string(), mesh), Catch::Contains(".ply or .obj"));
  CHECK_FALSE(fs::exists(bad));
  fs::remove(ply);
  fs::remove(obj);
}
