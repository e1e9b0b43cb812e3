// A triangle mesh with optional vertex colours, its checks (watertight, signed volume) and its files
// (binary PLY, OBJ with vertex colours), written durably.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace nerfcl {

struct TriangleMesh {
  std::vector<std::array<float, 3>> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;  // counter-clockwise seen from outside
  std::vector<std::array<float, 3>> colors;             // per vertex in [0, 1]; empty = none
};

// Area-weighted vertex normals (unit; zero for a vertex of no non-degenerate triangle).
std::vector<std::array<float, 3>> vertex_normals(const TriangleMesh& mesh);
// Signed volume by the divergence theorem, sum over triangles of a . (b x c) / 6: positive when the
// triangles face outward.
double signed_volume(const TriangleMesh& mesh);
// Closed and consistently oriented: every undirected edge is shared by exactly two triangles, which
// traverse it in opposite directions.
bool is_watertight(const TriangleMesh& mesh);
// Number of undirected edges (for the Euler characteristic V - E + F).
std::size_t edge_count(const TriangleMesh& mesh);

// Writes .ply (binary little-endian: float x y z [uchar red green blue], faces as uchar count + int
// indices) or .obj ("v x y z [r g b]" and 1-based "f a b c"), chosen by the extension; any other is an
// Error. Written with write_file_atomic (temporary, fsync, rename).
void write_mesh(const std::string& path, const TriangleMesh& mesh);
// Reads a binary PLY as write_mesh writes it (for tests and tools); throws Error for anything else.
TriangleMesh read_ply(const std::string& path);

}  // namespace nerfcl
