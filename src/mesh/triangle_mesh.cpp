// Triangle-mesh checks and files: normals, signed volume, the watertight test, PLY and OBJ.
#include "nerfcl/mesh/triangle_mesh.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

using Vec3 = std::array<double, 3>;

Vec3 to_double(const std::array<float, 3>& v) { return {v[0], v[1], v[2]}; }
Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

std::string extension_of(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

std::uint8_t to_byte(float v) { return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f)); }

template <typename T>
void put(std::string& out, const T& value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

}  // namespace

std::vector<std::array<float, 3>> vertex_normals(const TriangleMesh& mesh) {
  std::vector<Vec3> sum(mesh.vertices.size(), Vec3{0, 0, 0});
  for (const auto& t : mesh.triangles) {
    const Vec3 a = to_double(mesh.vertices[t[0]]), b = to_double(mesh.vertices[t[1]]),
               c = to_double(mesh.vertices[t[2]]);
    const Vec3 n = cross(sub(b, a), sub(c, a));  // |n| = twice the area: area weighting for free
    for (std::uint32_t v : t)
      for (int k = 0; k < 3; ++k) sum[v][k] += n[k];
  }
  std::vector<std::array<float, 3>> normals(sum.size());
  for (std::size_t v = 0; v < sum.size(); ++v) {
    const double length = std::sqrt(sum[v][0] * sum[v][0] + sum[v][1] * sum[v][1] + sum[v][2] * sum[v][2]);
    for (int k = 0; k < 3; ++k) normals[v][k] = length > 0 ? static_cast<float>(sum[v][k] / length) : 0.0f;
  }
  return normals;
}

double signed_volume(const TriangleMesh& mesh) {
  double volume = 0;
  for (const auto& t : mesh.triangles) {
    const Vec3 a = to_double(mesh.vertices[t[0]]), b = to_double(mesh.vertices[t[1]]),
               c = to_double(mesh.vertices[t[2]]);
    const Vec3 bc = cross(b, c);
    volume += (a[0] * bc[0] + a[1] * bc[1] + a[2] * bc[2]) / 6.0;
  }
  return volume;
}

bool is_watertight(const TriangleMesh& mesh) {
  // Each directed edge must appear once, and its reverse once.
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (const auto& t : mesh.triangles)
    for (int e = 0; e < 3; ++e)
      if (++directed[{t[e], t[(e + 1) % 3]}] > 1) return false;
  for (const auto& [edge, count] : directed)
    if (!directed.count({edge.second, edge.first})) return false;
  return !mesh.triangles.empty();
}

std::size_t edge_count(const TriangleMesh& mesh) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  for (const auto& t : mesh.triangles)
    for (int e = 0; e < 3; ++e) edges[{std::min(t[e], t[(e + 1) % 3]), std::max(t[e], t[(e + 1) % 3])}]++;
  return edges.size();
}

void write_mesh(const std::string& path, const TriangleMesh& mesh) {
  const std::string ext = extension_of(path);
  const bool colored = !mesh.colors.empty();
  require(!colored || mesh.colors.size() == mesh.vertices.size(), "mesh colours do not match its vertices");
  for (const auto& t : mesh.triangles)
    for (std::uint32_t v : t) require(v < mesh.vertices.size(), "mesh triangle refers to a missing vertex");
  std::string out;
  if (ext == ".ply") {
    std::ostringstream header;
    header << "ply\nformat binary_little_endian 1.0\ncomment written by nerfcl mesh\nelement vertex "
           << mesh.vertices.size() << "\nproperty float x\nproperty float y\nproperty float z\n";
    if (colored) header << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    header << "element face " << mesh.triangles.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
    out = header.str();
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
      for (float x : mesh.vertices[v]) put(out, x);
      if (colored)
        for (float c : mesh.colors[v]) put(out, to_byte(c));
    }
    for (const auto& t : mesh.triangles) {
      put(out, std::uint8_t{3});
      for (std::uint32_t v : t) put(out, static_cast<std::int32_t>(v));
    }
  } else if (ext == ".obj") {
    std::ostringstream text;
    text.precision(9);
    text << "# written by nerfcl mesh: " << mesh.vertices.size() << " vertices, " << mesh.triangles.size()
         << " triangles\n";
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
      text << "v " << mesh.vertices[v][0] << " " << mesh.vertices[v][1] << " " << mesh.vertices[v][2];
      if (colored) text << " " << mesh.colors[v][0] << " " << mesh.colors[v][1] << " " << mesh.colors[v][2];
      text << "\n";
    }
    for (const auto& t : mesh.triangles) text << "f " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << "\n";
    out = text.str();
  } else {
    throw Error("mesh file '" + path + "': the extension must be .ply or .obj");
  }
  write_file_atomic(path, out);
}

TriangleMesh read_ply(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw Error("cannot open mesh '" + path + "'");
  std::string line, format;
  std::size_t vertices = 0, faces = 0;
  bool colored = false;
  std::getline(file, line);
  if (line != "ply") throw Error("'" + path + "' is not a PLY file");
  while (std::getline(file, line) && line != "end_header") {
    std::istringstream words(line);
    std::string word, kind;
    words >> word;
    if (word == "format") words >> format;
    if (word == "element") {
      words >> kind;
      (kind == "vertex" ? vertices : faces) = [&] {
        std::size_t n = 0;
        words >> n;
        return n;
      }();
    }
    if (line == "property uchar red") colored = true;
  }
  if (format != "binary_little_endian") throw Error("'" + path + "': only binary little-endian PLY is read");
  // The header's counts must match the bytes after it (12 or 15 per vertex, 13 per triangle) before
  // anything is allocated.
  const std::streamoff body = file.tellg();
  file.seekg(0, std::ios::end);
  const std::streamoff size = file.tellg();
  file.seekg(body);
  const double expected = static_cast<double>(vertices) * (colored ? 15 : 12) + static_cast<double>(faces) * 13;
  if (body < 0 || static_cast<double>(size - body) != expected)
    throw Error("'" + path + "': its header states " + std::to_string(vertices) + " vertices and " +
                std::to_string(faces) + " triangles, which do not match the file's size");
  TriangleMesh mesh;
  mesh.vertices.resize(vertices);
  if (colored) mesh.colors.resize(vertices);
  for (std::size_t v = 0; v < vertices; ++v) {
    file.read(reinterpret_cast<char*>(mesh.vertices[v].data()), 12);
    if (colored) {
      std::uint8_t rgb[3];
      file.read(reinterpret_cast<char*>(rgb), 3);
      for (int k = 0; k < 3; ++k) mesh.colors[v][k] = rgb[k] / 255.0f;
    }
  }
  mesh.triangles.resize(faces);
  for (std::size_t f = 0; f < faces; ++f) {
    std::uint8_t count = 0;
    std::int32_t index[3];
    file.read(reinterpret_cast<char*>(&count), 1);
    file.read(reinterpret_cast<char*>(index), 12);
    if (count != 3) throw Error("'" + path + "': face " + std::to_string(f) + " is not a triangle");
    for (int k = 0; k < 3; ++k) {
      if (index[k] < 0 || static_cast<std::size_t>(index[k]) >= vertices)
        throw Error("'" + path + "': face " + std::to_string(f) + " refers to a missing vertex");
      mesh.triangles[f][k] = static_cast<std::uint32_t>(index[k]);
    }
  }
  if (!file) throw Error("'" + path + "' is truncated");
  return mesh;
}

}  // namespace nerfcl
