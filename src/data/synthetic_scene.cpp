// The analytic thin-object scene (see synthetic_scene.h): capsules and a sphere, sphere-traced.
#include "nerfcl/data/synthetic_scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "loader_common.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/shared/philox.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

using Vec = std::array<double, 3>;
Vec operator+(const Vec& a, const Vec& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec operator-(const Vec& a, const Vec& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec operator*(double s, const Vec& a) { return {s * a[0], s * a[1], s * a[2]}; }
double dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec normalized(const Vec& a) { return (1.0 / std::sqrt(dot(a, a))) * a; }

// A capsule: the points within `radius` of the segment [a, b]; distance = |p - closest(p)| - radius.
struct Capsule {
  Vec a, b;
  double radius;
  Vec colour;
};
double capsule_distance(const Capsule& c, const Vec& p) {
  const Vec ab = c.b - c.a, ap = p - c.a;
  const double h = std::clamp(dot(ap, ab) / dot(ab, ab), 0.0, 1.0);
  const Vec d = ap - h * ab;
  return std::sqrt(dot(d, d)) - c.radius;
}

// A microphone on a tripod stand: legs, a pole, a boom and a head, all thin dark metal but the head
// (a sphere is a capsule of zero length). World z is up, as in the Blender scenes.
std::vector<Capsule> microphone() {
  const Vec metal{0.20, 0.20, 0.22}, grille{0.50, 0.50, 0.53};
  std::vector<Capsule> parts;
  const Vec hub{0.0, 0.0, -1.0};
  for (int k = 0; k < 3; ++k) {
    const double angle = 2.0 * M_PI * k / 3.0;
    parts.push_back({hub, {0.9 * std::cos(angle), 0.9 * std::sin(angle), -1.4}, 0.045, metal});
  }
  const Vec top{0.0, 0.0, 0.7}, end{0.7, 0.3, 1.05};
  parts.push_back({hub, top, 0.05, metal});
  parts.push_back({top, end, 0.035, metal});
  parts.push_back({{0.85, 0.36, 1.15}, {0.85, 0.36, 1.15}, 0.3, grille});
  parts.push_back({{-0.3, 0.0, -1.4}, {-0.06, 0.0, -0.7}, 0.012, metal});  // a cable, under a pixel wide
  return parts;
}

struct Hit {
  bool hit = false;
  Vec colour{};
};

// Sphere tracing from t = 2 to 6 (the synthetic scenes' near/far); shading: diffuse under a fixed light
// plus a view-dependent Blinn-Phong highlight (the "metallic" look that needs the view branch).
Hit trace(const std::vector<Capsule>& parts, const Vec& origin, const Vec& dir) {
  auto scene_distance = [&](const Vec& p, const Capsule** nearest) {
    double best = 1e30;
    for (const Capsule& c : parts) {
      const double d = capsule_distance(c, p);
      if (d < best) {
        best = d;
        *nearest = &c;
      }
    }
    return best;
  };
  double t = 2.0;
  const Capsule* part = nullptr;
  for (int i = 0; i < 256 && t < 6.0; ++i) {
    const Vec p = origin + t * dir;
    const double d = scene_distance(p, &part);
    if (d < 1e-5) {
      const double e = 1e-5;
      const Capsule* unused = nullptr;
      const Vec n = normalized({scene_distance(p + Vec{e, 0, 0}, &unused) - scene_distance(p - Vec{e, 0, 0}, &unused),
                                scene_distance(p + Vec{0, e, 0}, &unused) - scene_distance(p - Vec{0, e, 0}, &unused),
                                scene_distance(p + Vec{0, 0, e}, &unused) - scene_distance(p - Vec{0, 0, e}, &unused)});
      const Vec light = normalized({0.3, 0.5, 0.8});
      const Vec half = normalized(light - dir);
      const double diffuse = 0.25 + 0.75 * std::max(0.0, dot(n, light));
      const double highlight = 0.6 * std::pow(std::max(0.0, dot(n, half)), 40.0);
      Hit h;
      h.hit = true;
      for (int k = 0; k < 3; ++k) h.colour[k] = std::clamp(part->colour[k] * diffuse + highlight, 0.0, 1.0);
      return h;
    }
    t += d;
  }
  return {};
}

// Camera-to-world (row-major 4x4, OpenGL axes) at `origin` looking at the world origin, z up.
std::array<double, 16> look_at_origin(const Vec& origin) {
  const Vec z = normalized(origin);  // the camera looks down its -z
  const Vec x = normalized(cross({0, 0, 1}, z));
  const Vec y = cross(z, x);
  return {x[0], y[0], z[0], origin[0], x[1], y[1], z[1], origin[1], x[2], y[2], z[2], origin[2], 0, 0, 0, 1};
}

constexpr double kCameraAngleX = 0.6911112070083618;  // the NeRF-synthetic scenes' field of view
constexpr double kCameraRadius = 4.031;

}  // namespace

ThinSceneReport write_thin_scene(const ThinSceneOptions& options) {
  namespace fs = std::filesystem;
  require(!options.out_dir.empty(), "thin scene: no output folder given");
  require(options.size >= 8 && options.size <= 4096, "thin scene: size must lie in [8, 4096]");
  require(options.supersampling >= 1 && options.supersampling <= 16, "thin scene: supersampling must lie in [1, 16]");
  require(options.train_views >= 1 && options.test_views >= 1, "thin scene: needs train and test views");
  const std::vector<Capsule> parts = microphone();
  const int w = options.size, s = options.supersampling;
  const double focal = 0.5 * w / std::tan(0.5 * kCameraAngleX);

  ThinSceneReport report;
  double coverage_sum = 0.0;
  for (const char* split : {"train", "test"}) {
    const bool train = std::string(split) == "train";
    const int count = train ? options.train_views : options.test_views;
    fs::create_directories(fs::path(options.out_dir) / split);
    std::vector<std::array<double, 16>> poses(static_cast<std::size_t>(count));
    std::vector<double> coverage(static_cast<std::size_t>(count));
    for (int v = 0; v < count; ++v) {
      // Azimuth and elevation (10..80 degrees above the horizon) from Philox; test cameras use another stream.
      const nerfcl_u32x4 r = nerfcl_random4(options.seed, NERFCL_STREAM_INIT, train ? 0u : 1u, nerfcl_uint(v), 0, 0);
      const double azimuth = 2.0 * M_PI * nerfcl_uniform01(r.x);
      const double elevation = (10.0 + 70.0 * nerfcl_uniform01(r.y)) * M_PI / 180.0;
      const Vec origin = kCameraRadius * Vec{std::cos(elevation) * std::cos(azimuth),
                                             std::cos(elevation) * std::sin(azimuth), std::sin(elevation)};
      poses[std::size_t(v)] = look_at_origin(origin);
    }
    detail::parallel_for(static_cast<std::size_t>(count), 0, [&](std::size_t v) {
      const std::array<double, 16>& c2w = poses[v];
      Image image;
      image.width = image.height = w;
      image.channels = 4;
      image.data.assign(static_cast<std::size_t>(w) * w * 4, 0.0f);
      double alpha_sum = 0.0;
      for (int j = 0; j < w; ++j)
        for (int i = 0; i < w; ++i) {
          Vec premultiplied{0, 0, 0};
          int hits = 0;
          for (int sy = 0; sy < s; ++sy)
            for (int sx = 0; sx < s; ++sx) {
              // conventions.h: pixel (i, j) spans [i, i+1) x [j, j+1); camera ray ((u - W/2)/f, -(v - H/2)/f, -1).
              const double u = i + (sx + 0.5) / s, vv = j + (sy + 0.5) / s;
              const Vec local{(u - 0.5 * w) / focal, -(vv - 0.5 * w) / focal, -1.0};
              const Vec dir = normalized({c2w[0] * local[0] + c2w[1] * local[1] + c2w[2] * local[2],
                                          c2w[4] * local[0] + c2w[5] * local[1] + c2w[6] * local[2],
                                          c2w[8] * local[0] + c2w[9] * local[1] + c2w[10] * local[2]});
              const Hit h = trace(parts, {c2w[3], c2w[7], c2w[11]}, dir);
              if (!h.hit) continue;
              ++hits;
              premultiplied = premultiplied + h.colour;
            }
          float* px = &image.data[(static_cast<std::size_t>(j) * w + i) * 4];
          const double alpha = double(hits) / (s * s);
          for (int k = 0; k < 3; ++k) px[k] = hits ? static_cast<float>(premultiplied[k] / hits) : 0.0f;
          px[3] = static_cast<float>(alpha);
          alpha_sum += alpha;
        }
      coverage[v] = alpha_sum / (double(w) * w);
      write_image((fs::path(options.out_dir) / split / ("r_" + std::to_string(v) + ".png")).string(), image);
    });
    nlohmann::json frames = nlohmann::json::array();
    for (int v = 0; v < count; ++v) {
      const auto& m = poses[std::size_t(v)];
      nlohmann::json matrix = nlohmann::json::array();
      for (int row = 0; row < 4; ++row) matrix.push_back({m[row * 4], m[row * 4 + 1], m[row * 4 + 2], m[row * 4 + 3]});
      frames.push_back(
          {{"file_path", "./" + std::string(split) + "/r_" + std::to_string(v)}, {"transform_matrix", matrix}});
      coverage_sum += coverage[std::size_t(v)];
    }
    const nlohmann::json root = {{"camera_angle_x", kCameraAngleX}, {"frames", frames}};
    detail::write_text_file((fs::path(options.out_dir) / ("transforms_" + std::string(split) + ".json")).string(),
                            root.dump(4) + "\n");
    report.views_written += count;
  }
  report.mean_coverage = coverage_sum / report.views_written;
  return report;
}

}  // namespace nerfcl
