// encode_sh against real spherical harmonics built in double from the associated Legendre
// recurrence (not from the kernel's polynomials), and their orthonormality on the sphere.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/nn/encode_sh.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

double factorial(int k) { return k <= 1 ? 1.0 : k * factorial(k - 1); }

// P_l^m(z), m >= 0, with the Condon-Shortley phase (-1)^m:
//   P_m^m = (-1)^m (2m-1)!! (1-z²)^{m/2},  P_{m+1}^m = z (2m+1) P_m^m,
//   (l - m) P_l^m = (2l - 1) z P_{l-1}^m - (l + m - 1) P_{l-2}^m.
double legendre(int l, int m, double z) {
  double pmm = 1.0;
  const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
  for (int k = 1; k <= m; ++k) pmm *= -(2.0 * k - 1.0) * s;
  if (l == m) return pmm;
  double p1 = z * (2.0 * m + 1.0) * pmm;
  if (l == m + 1) return p1;
  double p0 = pmm;
  for (int k = m + 2; k <= l; ++k) {
    const double p = ((2.0 * k - 1.0) * z * p1 - (k + m - 1.0) * p0) / (k - m);
    p0 = p1;
    p1 = p;
  }
  return p1;
}

// Real orthonormal Y_l^m of the direction d (normalised here in double), index l² + l + m:
// √2 K P_l^m cos(mφ) for m > 0, √2 K P_l^|m| sin(|m|φ) for m < 0, K P_l for m = 0,
// K = √((2l+1)/4π · (l-|m|)!/(l+|m|)!).
std::vector<double> reference_sh(int degree, const float* d) {
  const double r = std::sqrt(double(d[0]) * d[0] + double(d[1]) * d[1] + double(d[2]) * d[2]);
  const double x = d[0] / r, y = d[1] / r, z = d[2] / r;
  const double phi = std::atan2(y, x);
  std::vector<double> out;
  for (int l = 0; l < degree; ++l)
    for (int m = -l; m <= l; ++m) {
      const int a = std::abs(m);
      const double k = std::sqrt((2.0 * l + 1.0) / (4.0 * M_PI) * factorial(l - a) / factorial(l + a));
      const double p = legendre(l, a, z);
      if (m == 0)
        out.push_back(k * p);
      else if (m > 0)
        out.push_back(std::sqrt(2.0) * k * p * std::cos(a * phi));
      else
        out.push_back(std::sqrt(2.0) * k * p * std::sin(a * phi));
    }
  return out;
}

std::vector<float> unit_directions(std::size_t n, std::uint32_t seed) {
  std::vector<float> d = random_floats(n * 3, -1.0f, 1.0f, seed);
  const float axes[] = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};  // incl. both poles
  for (std::size_t i = 0; i < std::min<std::size_t>(18, d.size()); ++i) d[i] = axes[i];
  for (std::size_t i = 0; i < n; ++i) {
    float* v = &d[3 * i];
    const float len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int a = 0; a < 3; ++a) v[a] /= len;
  }
  return d;
}

}  // namespace

TEST_CASE("encode_sh matches real spherical harmonics in double", "[hash][sh]") {
  Context& ctx = test_context();
  for (int degree = 1; degree <= kMaxShDegree; ++degree)
    for (std::size_t n : {std::size_t(1), std::size_t(6), std::size_t(300), std::size_t(1001)}) {
      INFO("degree " << degree << " n " << n);
      const std::size_t width = sh_output_dim(degree), col = 4, ld = col + width + 3;
      const std::vector<float> d = unit_directions(n, std::uint32_t(degree * 1000 + n));
      DeviceBuffer<float> d_dev(ctx, d, "test.dirs"), out(ctx, n * ld + 7, "test.sh");
      out.fill(kPoison);
      encode_sh(ctx, degree, d_dev, n, out, ld, col);
      const std::vector<float> got = out.download();
      std::size_t bad = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const std::vector<double> want = reference_sh(degree, &d[3 * i]);
        REQUIRE(want.size() == width);
        for (std::size_t j = 0; j < ld; ++j) {
          const float v = got[i * ld + j];
          if (j < col || j >= col + width) {
            bad += v != kPoison;  // never written: bit-exact
            continue;
          }
          // Kernel: only correctly rounded * and -: ≤ 6.8·2^-24 = 4.0e-7 (worst Y_3^0 = c·z(5z² - 3) at a pole;
          // contraction only removes roundings). Input: |d| = 1 ± 3.5·2^-24 after float normalisation, Y's radial
          // slope ≤ 4.5: 3.3e-7 for this data (computed host-side; 9.4e-7 at worst). Sum 7.3e-7 < 1e-6.
          if (!(std::fabs(v - want[j - col]) <= 1e-6)) {
            if (bad < 5) UNSCOPED_INFO("row " << i << " Y" << j - col << " got " << v << " want " << want[j - col]);
            ++bad;
          }
        }
      }
      for (std::size_t j = n * ld; j < got.size(); ++j) bad += got[j] != kPoison;
      CHECK(bad == 0);
    }
}

TEST_CASE("encode_sh values are orthonormal on the sphere", "[hash][sh]") {
  Context& ctx = test_context();
  // Fibonacci lattice: N near-uniform points; (4π/N) Σ Y_a Y_b approximates ∫ Y_a Y_b dΩ = δ_ab.
  const std::size_t n = 20000, w = 16;
  std::vector<float> d(3 * n);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n, r = std::sqrt(1.0 - z * z), phi = golden * i;
    d[3 * i] = float(r * std::cos(phi));
    d[3 * i + 1] = float(r * std::sin(phi));
    d[3 * i + 2] = float(z);
  }
  DeviceBuffer<float> d_dev(ctx, d, "test.dirs"), out(ctx, n * w, "test.sh");
  encode_sh(ctx, 4, d_dev, n, out, w, 0);
  const std::vector<float> y = out.download();
  double worst = 0.0;
  for (std::size_t a = 0; a < w; ++a)
    for (std::size_t b = 0; b < w; ++b) {
      double s = 0.0;
      for (std::size_t i = 0; i < n; ++i) s += double(y[i * w + a]) * y[i * w + b];
      s *= 4.0 * M_PI / n;
      const double e = std::fabs(s - (a == b ? 1.0 : 0.0));
      worst = std::max(worst, e == e ? e : HUGE_VAL);  // std::max(x, NaN) is x: keep a NaN from passing
    }
  INFO("worst |Gram - I| " << worst);
  // The lattice quadrature alone is off by 4.5e-6 (computed in double) and float Y add ≤ 2e-6: 1e-3 is only a
  // structural check; a wrong constant or sign pattern is off by >= 1e-2 (the first test checks values to 1e-6).
  CHECK(worst < 1e-3);
}

TEST_CASE("encode_sh checks degree and buffers", "[hash][sh]") {
  Context& ctx = test_context();
  DeviceBuffer<float> d(ctx, 30, "test.dirs"), out(ctx, 10 * 16, "test.sh");
  CHECK(sh_output_dim(4) == 16);
  CHECK_THROWS_WITH(encode_sh(ctx, 0, d, 10, out, 16, 0), Catch::Contains("degree"));
  CHECK_THROWS_WITH(encode_sh(ctx, 5, d, 10, out, 25, 0), Catch::Contains("degree"));
  CHECK_THROWS_WITH(encode_sh(ctx, 4, d, 10, out, 15, 0), Catch::Contains("leading dimension"));
  CHECK_THROWS_WITH(encode_sh(ctx, 4, d, 11, out, 16, 0), Catch::Contains("test.dirs"));
  CHECK_THROWS_WITH(encode_sh(ctx, 4, d, 10, out, 17, 0), Catch::Contains("test.sh"));
  CHECK_NOTHROW(encode_sh(ctx, 4, d, 10, out, 16, 0));
}
