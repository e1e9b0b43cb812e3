// The similarity transform that best maps one set of camera poses onto another (Umeyama's least squares,
// the rotation by Horn's quaternion method), and the pose errors left after it: how a reconstruction is
// compared with known poses, whatever its own scale and frame.
#pragma once

#include <array>
#include <vector>

namespace nerfcl {

using Vec3d = std::array<double, 3>;

// y = scale * R x + translation, R row-major.
struct Similarity {
  double scale = 1;
  std::array<double, 9> rotation{1, 0, 0, 0, 1, 0, 0, 0, 1};
  Vec3d translation{};
  Vec3d apply(const Vec3d& x) const;
};

// The similarity minimising sum_i |target_i - (s R source_i + t)|^2 over rotations R (det +1), s > 0 and t
// (Umeyama 1991): with the centred points x_i, y_i, R maximises sum_i y_i . R x_i, found as the unit
// quaternion of the largest eigenvalue of Horn's 4 x 4 matrix (Horn 1987; a proper rotation by
// construction, so no reflection case); s = sum_i y_i . R x_i / sum_i |x_i|^2; t = mean(y) - s R mean(x).
// Throws Error for fewer than 3 pairs, different counts, or source points that all coincide.
Similarity fit_similarity(const std::vector<Vec3d>& source, const std::vector<Vec3d>& target);

// Angle in degrees of the rotation A^T B between two rotations (row-major), acos((trace - 1) / 2).
double rotation_angle_degrees(const std::array<double, 9>& a, const std::array<double, 9>& b);

// Errors of estimated camera-to-world poses (row-major 4 x 4, OpenGL or any convention shared by both
// sets) against reference ones after the similarity fitted to their camera centres: centre error
// |s R c_est + t - c_ref|, rotation error the angle between R R_est and R_ref (each pose's 3 x 3 block
// normalised by its column lengths first). The rig radius is the mean distance of the reference
// centres from their mean: the scale errors are judged against.
struct PoseComparison {
  Similarity transform;
  std::vector<double> centre_errors;    // in reference units, per pose
  std::vector<double> rotation_errors;  // degrees, per pose
  double rig_radius = 0;
  double median_centre_error = 0, max_centre_error = 0;
  double median_rotation_error = 0, max_rotation_error = 0;
};
PoseComparison compare_poses(const std::vector<std::array<float, 16>>& estimated,
                             const std::vector<std::array<float, 16>>& reference);

// The median of values (the mean of the two middle ones for an even count); throws Error when empty.
double median_of(std::vector<double> values);

}  // namespace nerfcl
