// fit_similarity against known similarities (seeded random points and rotations), the pose comparison's
// errors on poses moved by a known similarity and then perturbed by known amounts, and median_of.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/capture/similarity.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;

namespace {

// Rotation of angle a (radians) about the unit axis u (Rodrigues): R = c I + s [u]x + (1 - c) u u^T.
std::array<double, 9> axis_angle(Vec3d u, double a) {
  const double n = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  for (double& x : u) x /= n;
  const double c = std::cos(a), s = std::sin(a);
  return {c + (1 - c) * u[0] * u[0],        (1 - c) * u[0] * u[1] - s * u[2], (1 - c) * u[0] * u[2] + s * u[1],
          (1 - c) * u[1] * u[0] + s * u[2], c + (1 - c) * u[1] * u[1],        (1 - c) * u[1] * u[2] - s * u[0],
          (1 - c) * u[2] * u[0] - s * u[1], (1 - c) * u[2] * u[1] + s * u[0], c + (1 - c) * u[2] * u[2]};
}

std::array<double, 9> multiply(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  std::array<double, 9> out{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) out[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
  return out;
}

// A pose (row-major 4 x 4) from a rotation and a centre.
std::array<float, 16> pose_of(const std::array<double, 9>& r, const Vec3d& c) {
  return {float(r[0]), float(r[1]), float(r[2]), float(c[0]), float(r[3]), float(r[4]), float(r[5]), float(c[1]),
          float(r[6]), float(r[7]), float(r[8]), float(c[2]), 0,           0,           0,           1};
}

}  // namespace

TEST_CASE("fit_similarity recovers a known similarity from exact point pairs", "[capture]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-1, 1);
  // Angles up to a half turn: 179.9 degrees is where a quaternion method's eigenvalues come closest.
  for (const double angle : {0.0, 0.3, 1.7, 3.14})
    for (const double scale : {0.01, 1.0, 37.5}) {
      const Vec3d axis{uniform(rng), uniform(rng), uniform(rng)};
      Similarity truth;
      truth.scale = scale;
      truth.rotation = axis_angle(axis, angle);
      truth.translation = {uniform(rng) * 10, uniform(rng) * 10, uniform(rng) * 10};
      std::vector<Vec3d> source, target;
      for (int i = 0; i < 30; ++i) {
        source.push_back({uniform(rng) * 5, uniform(rng) * 5, uniform(rng) * 5});
        target.push_back(truth.apply(source.back()));
      }
      const Similarity fit = fit_similarity(source, target);
      INFO("angle " << angle << " scale " << scale);
      // Exact data: only rounding separates fit and truth (1e-9 relative is ~10^7 ulps of headroom).
      CHECK(fit.scale == Approx(scale).epsilon(1e-9));
      for (int k = 0; k < 9; ++k) CHECK(fit.rotation[k] == Approx(truth.rotation[k]).margin(1e-9));
      for (int a = 0; a < 3; ++a) CHECK(fit.translation[a] == Approx(truth.translation[a]).margin(1e-7 * (1 + scale)));
    }
}

TEST_CASE("fit_similarity is the least-squares fit under noise and refuses degenerate input", "[capture]") {
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0, 0.01);
  std::uniform_real_distribution<double> uniform(-1, 1);
  Similarity truth;
  truth.scale = 2.5;
  truth.rotation = axis_angle({0.2, -0.7, 0.4}, 0.9);
  truth.translation = {1, -2, 3};
  std::vector<Vec3d> source, target;
  for (int i = 0; i < 400; ++i) {
    source.push_back({uniform(rng), uniform(rng), uniform(rng)});
    Vec3d y = truth.apply(source.back());
    for (double& v : y) v += noise(rng);
    target.push_back(y);
  }
  const Similarity fit = fit_similarity(source, target);
  // 400 points of spread ~0.58 under noise 0.01: the estimates are within a few standard errors (~1e-3).
  CHECK(fit.scale == Approx(2.5).margin(5e-3));
  for (int k = 0; k < 9; ++k) CHECK(fit.rotation[k] == Approx(truth.rotation[k]).margin(5e-3));
  // Least squares: nudging the fit in any parameter raises the sum of squared residuals.
  const auto cost = [&](const Similarity& s) {
    double sum = 0;
    for (std::size_t i = 0; i < source.size(); ++i) {
      const Vec3d y = s.apply(source[i]);
      for (int a = 0; a < 3; ++a) sum += (y[a] - target[i][a]) * (y[a] - target[i][a]);
    }
    return sum;
  };
  const double best = cost(fit);
  for (int nudge = 0; nudge < 7; ++nudge) {
    Similarity moved = fit;
    if (nudge == 0) moved.scale *= 1.001;
    if (nudge >= 1 && nudge <= 3)
      moved.rotation = multiply(
          axis_angle({nudge == 1 ? 1.0 : 0.0, nudge == 2 ? 1.0 : 0.0, nudge == 3 ? 1.0 : 0.0}, 1e-3), fit.rotation);
    if (nudge >= 4) moved.translation[nudge - 4] += 1e-3;
    CHECK(cost(moved) > best);
  }
  CHECK_THROWS_WITH(fit_similarity({{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}}), Catch::Contains("at least 3"));
  CHECK_THROWS_WITH(fit_similarity({{1, 1, 1}, {1, 1, 1}, {1, 1, 1}}, {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}),
                    Catch::Contains("coincide"));
  CHECK_THROWS_AS(fit_similarity({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 0, 0}, {1, 0, 0}}), Error);
}

TEST_CASE("compare_poses measures centre and rotation errors after the similarity", "[capture]") {
  // 24 reference cameras on a circle of radius 4 about the origin (the rig radius is 4), each rotated by its
  // own angle about z; the estimate is the same rig in another frame: scaled 0.3, rotated, moved.
  std::vector<std::array<float, 16>> reference, estimated;
  Similarity to_estimate;
  to_estimate.scale = 0.3;
  to_estimate.rotation = axis_angle({1, 2, 3}, 2.0);
  to_estimate.translation = {5, -1, 2};
  std::array<double, 9> transpose{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) transpose[i * 3 + j] = to_estimate.rotation[j * 3 + i];
  for (int i = 0; i < 24; ++i) {
    const double a = 2 * M_PI * i / 24;
    const std::array<double, 9> r = axis_angle({0, 0, 1}, a);
    const Vec3d c{4 * std::cos(a), 4 * std::sin(a), i % 2 ? 0.5 : -0.5};
    reference.push_back(pose_of(r, c));
    estimated.push_back(pose_of(multiply(to_estimate.rotation, r), to_estimate.apply(c)));
  }
  const PoseComparison exact = compare_poses(estimated, reference);
  // Float poses: errors at float rounding of coordinates ~4 (a few 1e-7) and a few 1e-5 degrees.
  CHECK(exact.transform.scale == Approx(1 / 0.3).epsilon(1e-5));
  CHECK(exact.max_centre_error < 1e-5);
  CHECK(exact.max_rotation_error < 1e-3);
  // The rig radius: the mean distance from the centres' mean (0, 0, 0), sqrt(16 + 0.25).
  CHECK(exact.rig_radius == Approx(std::sqrt(16.25)).epsilon(1e-6));

  // Turning one estimated camera by 3 degrees about its own axis leaves the centres (and the fit) alone:
  // exactly that camera shows 3 degrees.
  std::vector<std::array<float, 16>> turned = estimated;
  std::array<double, 9> r7{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r7[i * 3 + j] = estimated[7][i * 4 + j];
  const std::array<double, 9> r7_turned = multiply(r7, axis_angle({0.3, 1, 0}, 3 * M_PI / 180));
  const Vec3d c7{estimated[7][3], estimated[7][7], estimated[7][11]};
  turned[7] = pose_of(r7_turned, c7);
  const PoseComparison one_turned = compare_poses(turned, reference);
  CHECK(one_turned.rotation_errors[7] == Approx(3.0).margin(1e-3));
  CHECK(one_turned.max_rotation_error == Approx(3.0).margin(1e-3));
  CHECK(one_turned.median_rotation_error < 1e-3);
  CHECK(one_turned.max_centre_error < 1e-5);

  // Moving every estimated centre by the same small offset of d reference units along each camera's own
  // axis cannot be absorbed by a similarity on a circle: the median error is then of the order of d.
  std::vector<std::array<float, 16>> moved = estimated;
  const double d = 0.04;  // 1% of the rig radius, in reference units
  for (int i = 0; i < 24; ++i) {
    const double a = 2 * M_PI * i / 24;
    const Vec3d c{(4 + (i % 3 == 0 ? d : 0)) * std::cos(a), (4 + (i % 3 == 0 ? d : 0)) * std::sin(a),
                  i % 2 ? 0.5 : -0.5};
    const Vec3d e = to_estimate.apply(c);
    for (int k = 0; k < 3; ++k) moved[i][k * 4 + 3] = static_cast<float>(e[k]);
  }
  const PoseComparison bumped = compare_poses(moved, reference);
  CHECK(bumped.max_centre_error > 0.5 * d);
  CHECK(bumped.max_centre_error < d);
}

TEST_CASE("rotation_angle_degrees and median_of", "[capture]") {
  CHECK(rotation_angle_degrees(axis_angle({0, 0, 1}, 0.0), axis_angle({0, 0, 1}, 0.5)) ==
        Approx(0.5 * 180 / M_PI).epsilon(1e-12));
  CHECK(rotation_angle_degrees(axis_angle({1, 1, 0}, 1.0), axis_angle({1, 1, 0}, -1.0)) ==
        Approx(2 * 180 / M_PI).epsilon(1e-12));
  CHECK(rotation_angle_degrees(axis_angle({1, 0, 0}, 0), axis_angle({0, 1, 0}, M_PI)) == Approx(180).epsilon(1e-9));
  CHECK(median_of({3, 1, 2}) == 2);
  CHECK(median_of({4, 1, 3, 2}) == 2.5);
  CHECK_THROWS_AS(median_of({}), Error);
}
