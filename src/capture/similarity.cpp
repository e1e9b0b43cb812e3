// Similarity fitting and pose comparison (see similarity.h).
#include "nerfcl/capture/similarity.h"

#include <algorithm>
#include <cmath>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

// Eigen-decomposition of a symmetric 4 x 4 matrix by cyclic Jacobi rotations: on return a is diagonal
// (the eigenvalues) and the columns of v are the eigenvectors. Each rotation zeroes a[p][q] with
// theta = (a_qq - a_pp) / (2 a_pq), t = sign(theta) / (|theta| + sqrt(theta^2 + 1)) (Numerical Recipes'
// jacobi); sweeps until the off-diagonal sum is below 1e-30 of the matrix's size or 50 sweeps.
void jacobi_eigen4(std::array<std::array<double, 4>, 4>& a, std::array<std::array<double, 4>, 4>& v) {
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) v[i][j] = i == j ? 1 : 0;
  double size = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) size += a[i][j] * a[i][j];
  for (int sweep = 0; sweep < 50; ++sweep) {
    double off = 0;
    for (int p = 0; p < 4; ++p)
      for (int q = p + 1; q < 4; ++q) off += a[p][q] * a[p][q];
    if (off <= 1e-30 * size) return;
    for (int p = 0; p < 4; ++p)
      for (int q = p + 1; q < 4; ++q) {
        if (a[p][q] == 0) continue;
        const double theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::fabs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1 / std::sqrt(t * t + 1), s = t * c;
        // a <- J^T a J with J the rotation in the (p, q) plane.
        for (int k = 0; k < 4; ++k) {
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 4; ++k) {
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 4; ++k) {
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
  }
}

// Rotation matrix (row-major) of a unit quaternion (w, x, y, z).
std::array<double, 9> rotation_of_quaternion(double w, double x, double y, double z) {
  return {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
          2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
          2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
}

Vec3d rotate(const std::array<double, 9>& r, const Vec3d& p) {
  return {r[0] * p[0] + r[1] * p[1] + r[2] * p[2], r[3] * p[0] + r[4] * p[1] + r[5] * p[2],
          r[6] * p[0] + r[7] * p[1] + r[8] * p[2]};
}

std::array<double, 9> multiply(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  std::array<double, 9> out{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) out[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
  return out;
}

// The 3 x 3 block of a row-major 4 x 4 pose with each column scaled to unit length.
std::array<double, 9> rotation_block(const std::array<float, 16>& pose) {
  std::array<double, 9> r{};
  for (int c = 0; c < 3; ++c) {
    double length = 0;
    for (int row = 0; row < 3; ++row) length += double(pose[row * 4 + c]) * pose[row * 4 + c];
    length = std::sqrt(length);
    require(length > 0, "pose comparison: a pose has a zero axis");
    for (int row = 0; row < 3; ++row) r[row * 3 + c] = pose[row * 4 + c] / length;
  }
  return r;
}

}  // namespace

Vec3d Similarity::apply(const Vec3d& x) const {
  const Vec3d r = rotate(rotation, x);
  return {scale * r[0] + translation[0], scale * r[1] + translation[1], scale * r[2] + translation[2]};
}

Similarity fit_similarity(const std::vector<Vec3d>& source, const std::vector<Vec3d>& target) {
  require(source.size() == target.size(), "similarity fit: " + std::to_string(source.size()) + " source points but " +
                                              std::to_string(target.size()) + " target points");
  require(source.size() >= 3, "similarity fit: needs at least 3 point pairs, got " + std::to_string(source.size()));
  const double n = static_cast<double>(source.size());
  Vec3d mean_x{}, mean_y{};
  for (std::size_t i = 0; i < source.size(); ++i)
    for (int a = 0; a < 3; ++a) {
      mean_x[a] += source[i][a] / n;
      mean_y[a] += target[i][a] / n;
    }
  // m[a][b] = sum_i x_ia y_ib over the centred points, and the source's spread sum_i |x_i|^2.
  double m[3][3] = {};
  double spread = 0;
  for (std::size_t i = 0; i < source.size(); ++i) {
    Vec3d x, y;
    for (int a = 0; a < 3; ++a) {
      x[a] = source[i][a] - mean_x[a];
      y[a] = target[i][a] - mean_y[a];
      spread += x[a] * x[a];
    }
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) m[a][b] += x[a] * y[b];
  }
  require(spread > 1e-24, "similarity fit: the source points all coincide");
  // Horn's matrix: sum_i y_i . R(q) x_i = q^T N q for unit q, so the best q is N's top eigenvector.
  const double sxx = m[0][0], sxy = m[0][1], sxz = m[0][2], syx = m[1][0], syy = m[1][1], syz = m[1][2], szx = m[2][0],
               szy = m[2][1], szz = m[2][2];
  std::array<std::array<double, 4>, 4> horn{{{sxx + syy + szz, syz - szy, szx - sxz, sxy - syx},
                                             {syz - szy, sxx - syy - szz, sxy + syx, szx + sxz},
                                             {szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy},
                                             {sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz}}};
  std::array<std::array<double, 4>, 4> vectors{};
  jacobi_eigen4(horn, vectors);
  int best = 0;
  for (int k = 1; k < 4; ++k)
    if (horn[k][k] > horn[best][best]) best = k;
  double q[4];
  double length = 0;
  for (int k = 0; k < 4; ++k) length += vectors[k][best] * vectors[k][best];
  for (int k = 0; k < 4; ++k) q[k] = vectors[k][best] / std::sqrt(length);
  Similarity out;
  out.rotation = rotation_of_quaternion(q[0], q[1], q[2], q[3]);
  // s = sum_i y_i . R x_i / sum_i |x_i|^2, where sum_i y_i . R x_i = sum_ab R_ba m_ab.
  double correlation = 0;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) correlation += out.rotation[b * 3 + a] * m[a][b];
  out.scale = correlation / spread;
  const Vec3d r = rotate(out.rotation, mean_x);
  for (int a = 0; a < 3; ++a) out.translation[a] = mean_y[a] - out.scale * r[a];
  return out;
}

double rotation_angle_degrees(const std::array<double, 9>& a, const std::array<double, 9>& b) {
  // trace(A^T B) = sum_ij A_ij B_ij.
  double trace = 0;
  for (int k = 0; k < 9; ++k) trace += a[k] * b[k];
  const double c = std::clamp((trace - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

double median_of(std::vector<double> values) {
  require(!values.empty(), "median of no values");
  const std::size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid), values.end());
  const double upper = values[mid];
  if (values.size() % 2 == 1) return upper;
  const double lower = *std::max_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

PoseComparison compare_poses(const std::vector<std::array<float, 16>>& estimated,
                             const std::vector<std::array<float, 16>>& reference) {
  require(estimated.size() == reference.size(), "pose comparison: " + std::to_string(estimated.size()) +
                                                    " estimated poses but " + std::to_string(reference.size()) +
                                                    " reference poses");
  std::vector<Vec3d> source, target;
  for (std::size_t i = 0; i < estimated.size(); ++i) {
    source.push_back({estimated[i][3], estimated[i][7], estimated[i][11]});
    target.push_back({reference[i][3], reference[i][7], reference[i][11]});
  }
  PoseComparison out;
  out.transform = fit_similarity(source, target);
  Vec3d mean{};
  for (const Vec3d& t : target)
    for (int a = 0; a < 3; ++a) mean[a] += t[a] / static_cast<double>(target.size());
  for (std::size_t i = 0; i < estimated.size(); ++i) {
    const Vec3d mapped = out.transform.apply(source[i]);
    double error = 0, reach = 0;
    for (int a = 0; a < 3; ++a) {
      error += (mapped[a] - target[i][a]) * (mapped[a] - target[i][a]);
      reach += (target[i][a] - mean[a]) * (target[i][a] - mean[a]);
    }
    out.centre_errors.push_back(std::sqrt(error));
    out.rig_radius += std::sqrt(reach) / static_cast<double>(target.size());
    out.rotation_errors.push_back(rotation_angle_degrees(multiply(out.transform.rotation, rotation_block(estimated[i])),
                                                         rotation_block(reference[i])));
  }
  out.median_centre_error = median_of(out.centre_errors);
  out.max_centre_error = *std::max_element(out.centre_errors.begin(), out.centre_errors.end());
  out.median_rotation_error = median_of(out.rotation_errors);
  out.max_rotation_error = *std::max_element(out.rotation_errors.begin(), out.rotation_errors.end());
  return out;
}

}  // namespace nerfcl
