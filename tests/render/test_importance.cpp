// samples_importance against the seed's sample_pdf in double, and its distribution by chi-square.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/render/importance.h"
#include "nerfcl/shared/philox.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

RayBuffers keyed_rays(Context& ctx, std::size_t n, cl_uint first_key) {
  std::vector<cl_uint> keys(n);
  for (std::size_t i = 0; i < n; ++i) keys[i] = first_key + static_cast<cl_uint>(7 * i);
  RayBuffers rays;
  rays.keys = DeviceBuffer<cl_uint>(ctx, keys, "test.keys");
  return rays;
}

// The u of the kernel's contract, in double: stratified with the ray's Philox draws, or linspace.
std::vector<double> reference_u(std::size_t nf, bool deterministic, RandomKey key, cl_uint ray_key) {
  std::vector<double> u(nf);
  for (std::size_t k = 0; k < nf; ++k) {
    if (deterministic) {
      u[k] = nf > 1 ? double(k) / double(nf - 1) : 0.0;
    } else {
      const double jitter = nerfcl_uniform01(
          nerfcl_random4(key.seed, NERFCL_STREAM_IMPORTANCE, key.step, ray_key, static_cast<cl_uint>(k), 0).x);
      u[k] = (k + jitter) / nf;
    }
  }
  return u;
}

}  // namespace

TEST_CASE("samples_importance matches the seed's sample_pdf and merges sorted", "[render][importance]") {
  Context& ctx = test_context();
  const RandomKey key{5, 9};
  for (std::size_t rays : {std::size_t(1), std::size_t(37), std::size_t(300)}) {
    for (std::size_t nc : {std::size_t(3), std::size_t(64)}) {
      for (std::size_t nf : {std::size_t(1), std::size_t(128)}) {
        for (bool deterministic : {true, false}) {
          INFO("rays " << rays << " nc " << nc << " nf " << nf << " deterministic " << deterministic);
          std::mt19937 gen(static_cast<std::uint32_t>(rays * 1000 + nc + nf));
          std::uniform_real_distribution<float> unit(0.0f, 1.0f);
          std::vector<float> t(rays * nc), w(rays * nc);
          for (std::size_t r = 0; r < rays; ++r) {
            for (std::size_t j = 0; j < nc; ++j) {
              t[r * nc + j] = 2.0f + 4.0f * (j + unit(gen)) / nc;
              const float x = unit(gen);
              // A mix of empty space (0), small weights and peaks, as a trained coarse model gives.
              w[r * nc + j] = x < 0.3f ? 0.0f : (x < 0.9f ? 0.05f * unit(gen) : unit(gen));
            }
          }
          const RayBuffers rr = keyed_rays(ctx, rays, 100);
          DeviceBuffer<float> t_dev(ctx, t, "test.coarse_t"), w_dev(ctx, w, "test.coarse_w");
          DeviceBuffer<float> merged = poisoned_floats(ctx, rays * (nc + nf), "test.merged");
          samples_importance(ctx, rr, rays, t_dev, w_dev, nc, nf, deterministic, key, merged);
          const std::vector<float> got = merged.download();
          const std::vector<cl_uint> keys = rr.keys.download();
          for (std::size_t r = 0; r < rays; ++r) {
            std::vector<double> tc(t.begin() + r * nc, t.begin() + (r + 1) * nc);
            std::vector<double> wc(w.begin() + r * nc, w.begin() + (r + 1) * nc);
            std::vector<double> slope;
            std::vector<double> fine = ref::sample_pdf(tc, wc, reference_u(nf, deterministic, key, keys[r]), &slope);
            // Tolerance: a cdf entry is a ratio of two fp32 running sums of <= nc - 2 terms (<= 2 nc u, u = 2^-24,
            // linear worst case) by a 2.5-ulp division, and u = (k + jitter) / nf is off by <= 3 ulp; each moves a
            // depth by |dt/du| times that: (nc + 2) 2u = (nc + 2) 1.2e-7 of the steepest slope. 4e-6 = 8 ulp of t <= 6
            // for the midpoints, f's 2.5-ulp division and the final multiply-add.
            double tol = 0;
            for (double s : slope) tol = std::max(tol, s * (nc + 2) * 1.2e-7);
            tol += 4e-6;
            std::vector<double> want = tc;
            want.insert(want.end(), fine.begin(), fine.end());
            std::sort(want.begin(), want.end());
            for (std::size_t o = 0; o < nc + nf; ++o) {
              INFO("ray " << r << " output " << o);
              const float value = got[r * (nc + nf) + o];
              REQUIRE(std::fabs(value - want[o]) <= tol);
              // Sorted by construction: u is sorted and the sweep only moves forward (a 2.5-ulp division could swap
              // two depths only within ulps, for u's that close).
              if (o > 0) REQUIRE(value >= got[r * (nc + nf) + o - 1]);
            }
            // The coarse depths are copied (pure data movement), so they appear bit for bit.
            for (std::size_t j = 0; j < nc; ++j) {
              const float* first = got.data() + r * (nc + nf);
              REQUIRE(std::find(first, first + nc + nf, t[r * nc + j]) != first + nc + nf);
            }
          }
          CHECK(guard_damage(got, rays * (nc + nf)) == 0);
        }
      }
    }
  }
}

TEST_CASE("inverse transform sampling reproduces a piecewise-constant pdf (chi-square)", "[render][importance]") {
  Context& ctx = test_context();
  // Coarse depths 0..9: the bins are [j + 0.5, j + 1.5], j = 0..7, with masses w_{j+1} + 1e-5.
  const std::size_t nc = 10, nf = 1, rays = 20000;
  const std::vector<double> inner = {1, 3, 0.5, 2, 5, 1, 0.25, 4};
  std::vector<float> t(rays * nc), w(rays * nc);
  for (std::size_t r = 0; r < rays; ++r) {
    for (std::size_t j = 0; j < nc; ++j) {
      t[r * nc + j] = static_cast<float>(j);
      w[r * nc + j] = (j >= 1 && j <= 8) ? static_cast<float>(inner[j - 1]) : 7.0f;  // w_0, w_9 ignored
    }
  }
  double total = 0;
  for (double m : inner) total += m + 1e-5;
  const RayBuffers rr = keyed_rays(ctx, rays, 1);
  DeviceBuffer<float> t_dev(ctx, t, "test.coarse_t"), w_dev(ctx, w, "test.coarse_w");
  DeviceBuffer<float> merged = poisoned_floats(ctx, rays * (nc + nf), "test.merged");
  samples_importance(ctx, rr, rays, t_dev, w_dev, nc, nf, false, RandomKey{2024, 1}, merged);
  const std::vector<float> got = merged.download();
  // One fine sample per ray: u is iid uniform, so the fine depths are iid from the pdf. Cells: each bin
  // split into halves (the density is uniform inside a bin), 16 cells, 15 degrees of freedom.
  std::vector<double> observed(16, 0.0);
  for (std::size_t r = 0; r < rays; ++r) {
    const float* m = got.data() + r * (nc + nf);
    std::size_t o = 0;
    while (o < nc && m[o] == static_cast<float>(o)) ++o;  // the first entry that is not coarse depth o
    const double fine = m[o];
    // Exact: a depth is b_below + f (b_above - b_below) with f in [0, 1], inside the outer bin edges 0.5 and 8.5.
    REQUIRE(fine >= 0.5);
    REQUIRE(fine <= 8.5);
    const int cell = std::min(15, std::max(0, static_cast<int>(std::floor((fine - 0.5) * 2.0))));
    observed[cell] += 1;
  }
  double chi2 = 0;
  for (int cell = 0; cell < 16; ++cell) {
    const double expected = rays * (inner[cell / 2] + 1e-5) / total / 2.0;
    chi2 += (observed[cell] - expected) * (observed[cell] - expected) / expected;
  }
  // Critical value of chi-square with 15 degrees of freedom at alpha = 0.001: 37.697. The seed is fixed, so the
  // statistic is the same on every device up to a sample within ulps of a cell edge changing cell.
  INFO("chi-square " << chi2);
  CHECK(chi2 < 37.697);
  CHECK(chi2 > 0.0);

  // Deterministic u = linspace(0, 1, nf): the bin counts follow the CDF within one sample.
  const std::size_t nf2 = 161;
  DeviceBuffer<float> merged2 = poisoned_floats(ctx, nc + nf2, "test.merged2");
  samples_importance(ctx, rr, 1, t_dev, w_dev, nc, nf2, true, RandomKey{}, merged2);
  const std::vector<float> got2 = merged2.download();
  std::vector<double> counts(8, 0.0);
  for (std::size_t o = 0; o < nc + nf2; ++o) {
    const double v = got2[o];
    REQUIRE(std::isfinite(v));  // a NaN would reach a bin through int(floor(NaN)) and could pass the count check
    if (v == std::floor(v) && v >= 0 && v <= 9) continue;  // coarse depth (fine ones at integers are rare here)
    counts[std::min(7, std::max(0, static_cast<int>(std::floor(v - 0.5))))] += 1;
  }
  double cum = 0;
  for (int j = 0; j < 8; ++j) {
    const double expected = (nf2 - 1) * (inner[j] + 1e-5) / total;
    INFO("bin " << j << " count " << counts[j] << " expected " << expected);
    // Bin j holds ceil(160 c_{j+1}) - ceil(160 c_j) of the u = k / 160 (|error| < 1), the last one also u = 1: < 2.
    // No 160 c_j lies within 0.01 of an integer (nearest 42.985), so fp32 error cannot move a u across a bin edge.
    CHECK(std::fabs(counts[j] - expected) <= 2.0);
    cum += counts[j];
  }
  CHECK(guard_damage(got2, nc + nf2) == 0);
}

TEST_CASE("samples_importance rejects bad shapes", "[render][importance]") {
  Context& ctx = test_context();
  const RayBuffers rr = keyed_rays(ctx, 2, 0);
  DeviceBuffer<float> t(ctx, 10, "test.coarse_t"), w(ctx, 10, "test.coarse_w"), merged(ctx, 20, "test.merged");
  CHECK_THROWS_WITH(samples_importance(ctx, rr, 2, t, w, 2, 8, true, RandomKey{}, merged), Catch::Contains("3 coarse"));
  CHECK_THROWS_WITH(samples_importance(ctx, rr, 2, t, w, 5, 6, true, RandomKey{}, merged),
                    Catch::Contains("test.merged"));
  CHECK_THROWS_WITH(samples_importance(ctx, rr, 2, t, w, 6, 1, true, RandomKey{}, merged),
                    Catch::Contains("test.coarse_t"));
}
