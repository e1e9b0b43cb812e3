// The hash encoding against an independent double-precision reference: level layout, forward
// (dense and hashed levels, forced collisions, cell boundaries, box faces, clamping) and backward
// (reference sums, finite differences, fixed-point error bound, rounding, determinism of the atomic and
// owned paths, NaN and overflow reporting).
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <map>
#include <set>

#include "nerfcl/nn/hash_grid.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

HashGridEncoding make_encoding(int levels, int log2_t, int f, int n_min, int n_max) {
  HashGridEncoding e;
  e.levels = levels;
  e.log2_table_size = log2_t;
  e.features_per_level = f;
  e.base_resolution = n_min;
  e.finest_resolution = n_max;
  return e;
}

// The encoding of Müller et al. 2022 written from the paper, in double.
struct RefGrid {
  int L, F;
  std::uint64_t T;
  std::vector<std::uint64_t> res, offset, entries;
  std::vector<bool> dense;

  explicit RefGrid(const HashGridEncoding& e) : L(e.levels), F(e.features_per_level), T(1ull << e.log2_table_size) {
    const double b = L > 1 ? std::exp(std::log(double(e.finest_resolution) / e.base_resolution) / (L - 1)) : 1.0;
    std::uint64_t off = 0;
    for (int l = 0; l < L; ++l) {
      // + 1e-6: pow's ~1e-16 error must not floor an integer N_l (N_max) to one below; no tested level lies
      // within 1e-6 below an integer otherwise (the library uses a relative 1e-9 for the same purpose).
      const std::uint64_t n = std::uint64_t(std::floor(e.base_resolution * std::pow(b, l) + 1e-6));
      const std::uint64_t vertices = (n + 1) * (n + 1) * (n + 1);
      res.push_back(n);
      dense.push_back(vertices <= T);
      entries.push_back(std::min(vertices, T));
      offset.push_back(off);
      off += entries.back();
    }
  }
  std::size_t params() const { return std::size_t(offset.back() + entries.back()) * F; }

  // Entry (within the table, before ·F) of vertex v at level l.
  std::uint64_t entry(int l, const std::uint64_t v[3]) const {
    if (dense[l]) return offset[l] + v[0] + (res[l] + 1) * (v[1] + (res[l] + 1) * v[2]);
    const std::uint32_t h =
        std::uint32_t(v[0]) ^ (std::uint32_t(v[1]) * 2654435761u) ^ (std::uint32_t(v[2]) * 805459861u);
    return offset[l] + h % T;
  }

  // Calls visit(entry, weight) for the 8 corners of point x at level l.
  template <typename Visit>
  void corners(int l, const float* x, Visit visit) const {
    std::uint64_t cell[3];
    double frac[3];
    for (int a = 0; a < 3; ++a) {
      const double p = std::min(std::max(double(x[a]), 0.0), 1.0) * double(res[l]);
      const double c = std::min(std::floor(p), double(res[l] - 1));
      cell[a] = std::uint64_t(c);
      frac[a] = p - c;
    }
    for (int c = 0; c < 8; ++c) {
      std::uint64_t v[3];
      double w = 1.0;
      for (int a = 0; a < 3; ++a) {
        const int bit = (c >> a) & 1;
        v[a] = cell[a] + bit;
        w *= bit ? frac[a] : 1.0 - frac[a];
      }
      visit(entry(l, v), w);
    }
  }

  std::vector<double> forward(const std::vector<float>& pts, std::size_t n, const std::vector<double>& table) const {
    std::vector<double> out(n * L * F, 0.0);
    for (std::size_t i = 0; i < n; ++i)
      for (int l = 0; l < L; ++l)
        corners(l, &pts[3 * i], [&](std::uint64_t e, double w) {
          for (int f = 0; f < F; ++f) out[(i * L + l) * F + f] += w * table[e * F + f];
        });
    return out;
  }
};

// Random points in [0, 1]^3 with the hard cases first: box corners and faces, exact cell
// boundaries of every level, and points outside the cube (clamped).
std::vector<float> test_points(const RefGrid& ref, std::size_t n, std::uint32_t seed) {
  std::vector<float> p = random_floats(n * 3, 0.0f, 1.0f, seed);
  std::vector<float> special = {0, 0, 0, 1, 1, 1, 0, 1, 0.5f, 1, 0.25f, 0, -0.5f, 1.5f, 0.3f, 2.0f, -1e-3f, 1.0f};
  for (int l = 0; l < ref.L; ++l) {
    const float k = float(ref.res[l] / 3), r = float(ref.res[l]);
    special.insert(special.end(), {k / r, (k + 1) / r, 0.1f, (r - 1) / r, 1.0f / r, k / r});
  }
  for (std::size_t i = 0; i < std::min(special.size(), p.size()); ++i) p[i] = special[i];
  return p;
}

std::vector<double> to_double_vector(const std::vector<float>& v) { return std::vector<double>(v.begin(), v.end()); }

const HashGridEncoding kCases[] = {
    make_encoding(3, 6, 2, 2, 8),        // N = 2 (dense), 4, 8 (hashed into 64 entries: collisions)
    make_encoding(4, 10, 4, 3, 40),      // F = 4, non-power-of-two resolutions
    make_encoding(2, 8, 1, 5, 9),        // F = 1
    make_encoding(2, 12, 8, 4, 16),      // F = 8
    make_encoding(2, 14, 2, 512, 2048),  // fine levels: x·N must keep full precision
    make_encoding(1, 9, 2, 7, 7),        // L = 1 (b = 1), dense 512 = 8^3 exactly fills the table
};

}  // namespace

TEST_CASE("hash grid level layout follows Instant-NGP", "[hash][grid]") {
  const HashGridEncoding e;  // defaults: L 16, T 19, F 2, 16 -> 512
  const std::uint32_t expected[16] = {16, 20, 25, 32, 40, 50, 64, 80, 101, 128, 161, 203, 256, 322, 406, 512};
  CHECK(e.per_level_scale() == Approx(std::pow(2.0, 1.0 / 3.0)).epsilon(1e-12));  // host exp(log(32)/15): ~1e-16
  for (int l = 0; l < 16; ++l) {
    INFO("level " << l);
    CHECK(e.resolution(l) == expected[l]);
    CHECK(e.level_dense(l) == (l <= 6));  // (64+1)^3 = 274625 <= 2^19 < 81^3
  }
  CHECK(e.level_entries(0) == 17u * 17u * 17u);
  CHECK(e.level_entries(15) == (1u << 19));
  CHECK(e.table_entries() == 5262476u);
  CHECK(e.parameter_count() == 2u * 5262476u);
  CHECK(e.output_dim() == 32u);
  for (const HashGridEncoding& c : kCases) {
    const RefGrid ref(c);
    for (int l = 0; l < c.levels; ++l) {
      CHECK(c.resolution(l) == ref.res[l]);
      CHECK(c.level_offset(l) == ref.offset[l]);
      CHECK(c.level_entries(l) == ref.entries[l]);
    }
    CHECK(c.parameter_count() == ref.params());
  }
}

TEST_CASE("hash grid config validates and round-trips through JSON", "[hash][grid]") {
  HashGridEncoding e = make_encoding(4, 10, 4, 3, 40);
  e.gradient_fraction_bits = 36;
  CHECK(HashGridEncoding::from_json(e.to_json()) == e);
  CHECK(HashGridEncoding::from_json(nlohmann::json::object()) == HashGridEncoding{});
  CHECK_THROWS_WITH(HashGridEncoding::from_json({{"levles", 3}}), Catch::Contains("unknown key 'levles'"));
  CHECK_THROWS_WITH(HashGridEncoding::from_json({{"levels", "x"}}), Catch::Contains("levels"));
  auto bad = [](auto change, const char* field) {
    HashGridEncoding c;
    change(c);
    CHECK_THROWS_WITH(c.validate(), Catch::Contains(field));
  };
  bad([](HashGridEncoding& c) { c.levels = 0; }, "levels");
  bad([](HashGridEncoding& c) { c.features_per_level = 3; }, "features_per_level");
  bad([](HashGridEncoding& c) { c.finest_resolution = 8; }, "finest_resolution");
  bad([](HashGridEncoding& c) { c.log2_table_size = 25; }, "log2_table_size");
  bad([](HashGridEncoding& c) { c.gradient_fraction_bits = 60; }, "gradient_fraction_bits");
}

TEST_CASE("hash grid forward matches the double reference", "[hash][grid]") {
  Context& ctx = test_context();
  for (const HashGridEncoding& e : kCases) {
    const RefGrid ref(e);
    HashGrid grid(ctx, e);
    const std::size_t width = e.output_dim(), col = 3, ld = width + 5;
    const std::size_t table_offset = 7;
    std::vector<float> table = random_floats(table_offset + e.parameter_count(), -1.0f, 1.0f, 11);
    const std::vector<double> table_ref(table.begin() + table_offset, table.end());
    DeviceBuffer<float> table_dev(ctx, table, "test.table");
    for (std::size_t n : {std::size_t(1), std::size_t(7), std::size_t(257), std::size_t(1000)}) {
      INFO("levels " << e.levels << " T 2^" << e.log2_table_size << " F " << e.features_per_level << " N "
                     << e.base_resolution << ".." << e.finest_resolution << " n " << n);
      const std::vector<float> pts = test_points(ref, n, std::uint32_t(n + e.levels));
      DeviceBuffer<float> pts_dev(ctx, pts, "test.points");
      DeviceBuffer<float> out(ctx, n * ld + 13, "test.features");
      out.fill(kPoison);
      grid.forward(pts_dev, n, table_dev, table_offset, out, ld, col);
      const std::vector<float> got = out.download();
      const std::vector<double> want = ref.forward(pts, n, table_ref);
      std::size_t bad = 0;
      for (std::size_t i = 0; i < n; ++i)
        for (std::size_t j = 0; j < ld; ++j) {
          const float v = got[i * ld + j];
          if (j < col || j >= col + width) {
            bad += v != kPoison;  // never written: bit-exact
            continue;
          }
          // Each weight: 3 factors rounded once (one fma each) and 2 products, ≤ 5·2^-24 relative; the 8 fma's add
          // ≤ 8·2^-24 of partial sums ≤ Σw|table| ≤ 1: ≤ 13·2^-24 = 7.7e-7. Only correctly rounded ops and explicit
          // fma (nothing to contract, no ulp-bounded built-in): the same bits on every device, up to subnormal flush.
          if (!(std::fabs(v - want[i * width + j - col]) <= 2e-6)) {
            if (bad < 5)
              UNSCOPED_INFO("row " << i << " col " << j - col << " got " << v << " want " << want[i * width + j - col]);
            ++bad;
          }
        }
      for (std::size_t j = n * ld; j < got.size(); ++j) bad += got[j] != kPoison;
      CHECK(bad == 0);
    }
  }
}

TEST_CASE("hash grid backward matches reference sums and finite differences", "[hash][grid]") {
  Context& ctx = test_context();
  for (const HashGridEncoding& e : kCases) {
    const RefGrid ref(e);
    const std::size_t P = e.parameter_count(), width = e.output_dim(), col = 2, ld = width + 3, goff = 5;
    for (HashGridAtomics atomics : {HashGridAtomics::Split32, HashGridAtomics::Owned, HashGridAtomics::Auto}) {
      HashGrid grid(ctx, e, atomics);
      for (std::size_t n : {std::size_t(1), std::size_t(33), std::size_t(700)}) {
        INFO("levels " << e.levels << " T 2^" << e.log2_table_size << " F " << e.features_per_level << " n " << n
                       << " int64 atomics " << grid.uses_int64_atomics());
        const std::vector<float> pts = test_points(ref, n, std::uint32_t(100 + n));
        // Gradients of realistic size (1e-4) with a spread of magnitudes down to 1e-9.
        std::vector<float> g = random_floats(n * ld, -1e-4f, 1e-4f, std::uint32_t(200 + n));
        for (std::size_t k = 0; k < g.size(); k += 3) g[k] *= 1e-5f;
        DeviceBuffer<float> pts_dev(ctx, pts, "test.points"), g_dev(ctx, g, "test.grad_features");
        DeviceBuffer<float> grad(ctx, goff + P + 9, "test.grad_table");
        grad.fill(kPoison);
        grid.backward(pts_dev, n, g_dev, ld, col, grad, goff);
        const std::vector<float> got = grad.download();

        // Reference: exact sums, and Σ|w·g| per entry and the contribution count for the error bound.
        std::vector<double> want(P, 0.0), magnitude(P, 0.0), count(P, 0.0);
        std::map<std::uint64_t, std::set<std::uint64_t>> vertices_of_entry;  // collision evidence
        for (std::size_t i = 0; i < n; ++i)
          for (int l = 0; l < e.levels; ++l)
            ref.corners(l, &pts[3 * i], [&](std::uint64_t entry, double w) {
              for (int f = 0; f < e.features_per_level; ++f) {
                const double v = w * g[i * ld + col + std::size_t(l) * e.features_per_level + f];
                want[entry * e.features_per_level + f] += v;
                magnitude[entry * e.features_per_level + f] += std::fabs(v);
                count[entry * e.features_per_level + f] += 1;
              }
            });
        std::size_t bad = 0;
        for (std::size_t k = 0; k < P; ++k) {
          // w·g: 3 once-rounded factors (exact when N is a power of two), 2 products for w and 1 for w·g, then the
          // int64 -> float conversion: ≤ 7·2^-24 = 4.2e-7 of Σ|w·g|; fixed point: ≤ 2^-41 per contribution, summed
          // exactly. As in forward, every device gives the same bits (up to flushed subnormals).
          const double bound = 4.2e-7 * magnitude[k] + count[k] * std::ldexp(1.0, -41) + 1e-300;
          if (!(std::fabs(got[goff + k] - want[k]) <= bound)) {
            if (bad < 5)
              UNSCOPED_INFO("entry " << k << std::setprecision(12) << " got " << got[goff + k] << " want " << want[k]
                                     << " bound " << bound << " count " << count[k] << " sum abs " << magnitude[k]);
            ++bad;
          }
        }
        for (std::size_t k = 0; k < goff; ++k) bad += got[k] != kPoison;  // outside the gradient: never written
        for (std::size_t k = goff + P; k < got.size(); ++k) bad += got[k] != kPoison;
        CHECK(bad == 0);

        // Finite differences of L(table) = Σ g·features(table) on the double reference (L is linear
        // in the table, so central differences are exact up to rounding): checks that the
        // reference sums above are the derivative, entry by entry, on a subset of entries. Bound: the device
        // bound above plus 1e-12 for L's double round-off over 2h = 2e-3 (|L| < 0.1: ~5e-14 typical).
        if (n == 33) {
          std::vector<double> table = to_double_vector(random_floats(P, -1.0f, 1.0f, 5));
          auto loss = [&](const std::vector<double>& t) {
            const std::vector<double> feat = ref.forward(pts, n, t);
            double s = 0.0;
            for (std::size_t i = 0; i < n; ++i)
              for (std::size_t j = 0; j < width; ++j) s += double(g[i * ld + col + j]) * feat[i * width + j];
            return s;
          };
          const double h = 1e-3;
          std::size_t fd_bad = 0, checked = 0;
          for (std::size_t k = 0; k < P; k += std::max<std::size_t>(1, P / 300)) {
            std::vector<double> t = table;
            t[k] = table[k] + h;
            const double up = loss(t);
            t[k] = table[k] - h;
            const double fd = (up - loss(t)) / (2 * h);
            fd_bad +=
                !(std::fabs(fd - got[goff + k]) <= 4.2e-7 * magnitude[k] + count[k] * std::ldexp(1.0, -41) + 1e-12);
            ++checked;
          }
          CHECK(checked > 50);
          CHECK(fd_bad == 0);
        }
        if (n == 700 && e.log2_table_size == 6) {
          // The tiny table really collides: some entry receives distinct vertices.
          std::size_t collisions = 0;
          for (std::size_t i = 0; i < n; ++i)
            for (int l = 1; l < e.levels; ++l) {
              const float* x = &pts[3 * i];
              std::uint64_t cell[3];
              for (int a = 0; a < 3; ++a)
                cell[a] = std::uint64_t(std::min(std::floor(std::min(std::max(double(x[a]), 0.0), 1.0) * ref.res[l]),
                                                 double(ref.res[l] - 1)));
              const std::uint64_t key = cell[0] + 1000 * (cell[1] + 1000 * (cell[2] + 1000 * std::uint64_t(l)));
              vertices_of_entry[ref.entry(l, cell)].insert(key);
            }
          for (const auto& kv : vertices_of_entry) collisions += kv.second.size() > 1;
          CHECK(collisions > 10);
        }
      }
    }
  }
}

TEST_CASE("hash grid backward is deterministic and both atomic paths agree bit for bit", "[hash][grid]") {
  Context& ctx = test_context();
  const HashGridEncoding e = make_encoding(4, 8, 2, 2, 16);  // few entries: heavy contention
  const std::size_t n = 20000, P = e.parameter_count(), width = e.output_dim();
  // Points packed into a small corner, gradients of mixed sign and magnitude: float sums would
  // differ with the order of additions; fixed point must not.
  std::vector<float> pts = random_floats(n * 3, 0.0f, 0.3f, 77);
  std::vector<float> g = random_floats(n * width, -1.0f, 1.0f, 78);
  for (std::size_t k = 0; k < g.size(); k += 2) g[k] *= 1e-6f;
  DeviceBuffer<float> pts_dev(ctx, pts, "test.points"), g_dev(ctx, g, "test.grad_features");
  DeviceBuffer<float> grad(ctx, P, "test.grad_table");
  std::vector<std::vector<float>> runs;
  std::vector<HashGridAtomics> paths = {HashGridAtomics::Split32, HashGridAtomics::Split32, HashGridAtomics::Owned,
                                       HashGridAtomics::Owned};
  if (device_has_int64_atomics(ctx)) paths.insert(paths.end(), {HashGridAtomics::Int64, HashGridAtomics::Int64});
  for (HashGridAtomics atomics : paths) {
    HashGrid grid(ctx, e, atomics);
    grid.backward(pts_dev, n, g_dev, width, 0, grad, 0);
    runs.push_back(grad.download());
  }
  // Bit-exact by design on every device: each contribution is rounded to a multiple of 2^-40 by the same
  // correctly rounded ops, integer addition is order-independent (the split path carries exactly, the owned
  // path adds without atomics in its own order), and the one int64 -> float conversion is deterministic.
  for (std::size_t r = 1; r < runs.size(); ++r) {
    INFO("run " << r);
    CHECK(std::memcmp(runs[r].data(), runs[0].data(), P * sizeof(float)) == 0);
  }
  // Several entries received thousands of contributions: the sums are not trivially small (a level-0 vertex
  // sums 2·10^4 terms w·g with E[(w·g)²] ≈ 0.05: standard deviation ≈ 30, so > 10 on fixed data).
  double biggest = 0.0;
  for (float v : runs[0]) biggest = std::max(biggest, double(std::fabs(v)));
  CHECK(biggest > 10.0);
}

TEST_CASE("hash grid backward reports NaN, infinity and overflow as NaN gradients", "[hash][grid]") {
  Context& ctx = test_context();
  const HashGridEncoding e = make_encoding(2, 6, 2, 2, 4);
  const std::size_t P = e.parameter_count(), width = e.output_dim();
  for (HashGridAtomics atomics : {HashGridAtomics::Split32, HashGridAtomics::Owned, HashGridAtomics::Auto}) {
    HashGrid grid(ctx, e, atomics);
    DeviceBuffer<float> grad(ctx, P, "test.grad_table");
    auto run = [&](const std::vector<float>& pts, const std::vector<float>& g) {
      DeviceBuffer<float> pts_dev(ctx, pts, "test.points"), g_dev(ctx, g, "test.grad_features");
      grid.backward(pts_dev, pts.size() / 3, g_dev, width, 0, grad, 0);
      std::size_t nan = 0;
      for (float v : grad.download()) nan += std::isnan(v);
      return nan;
    };
    std::vector<float> pts = random_floats(3 * 4, 0.0f, 1.0f, 3);
    std::vector<float> g = random_floats(4 * width, -1.0f, 1.0f, 4);
    CHECK(run(pts, g) == 0);
    g[5] = NAN;
    CHECK(run(pts, g) == P);
    g[5] = INFINITY;
    CHECK(run(pts, g) == P);
    // Three contributions of 3e6 at one vertex: each fits (3e6·2^40 < 2^62), the sum leaves ±2^63.
    const std::vector<float> origin(9, 0.0f);
    std::vector<float> big(3 * width, 0.0f);
    for (int i = 0; i < 3; ++i) big[i * width] = 3e6f;
    CHECK(run(origin, big) == P);
    big[2 * width] = 0.0f;  // two of them fit: 6e6 < 2^23
    CHECK(run(origin, big) == 0);
    CHECK(grad.download()[0] == 6e6f);  // exact: weight 1, 3e6·2^40 and the sum are integers, 6e6 is a float
    // And a clean call afterwards is clean again (the flag is reset per call).
    g[5] = 0.5f;
    CHECK(run(pts, g) == 0);
  }
}

TEST_CASE("hash grid backward rounds each contribution to nearest, ties to even, saturating at 2^62", "[hash][grid]") {
  Context& ctx = test_context();
  // One dense level, 8 fraction bits; a point at the origin puts weight 1 on entry 0 and 0 on the rest, so
  // one call's gradient at entry 0 is the rounding of one contribution: round(g·2^8)·2^-8, g·2^8 exact in float.
  HashGridEncoding e = make_encoding(1, 6, 1, 2, 2);
  e.gradient_fraction_bits = 8;
  const std::vector<float> origin(3, 0.0f);
  // g·2^8 and the expected integer (round half to even; from 2^23 on floats are integers; ±2^62 saturates).
  const std::vector<std::pair<double, double>> cases = {
      {0.5, 0},      {1.5, 2},      {2.5, 2},           {3.5, 4},           {-0.5, -0},        {-1.5, -2},
      {-2.5, -2},    {0.4921875, 0}, {0.5078125, 1},    {-0.5078125, -1},        {4194303.5, 4194304}, {8388607.5, 8388608},
      {-8388607.5, -8388608}, {1.5e9, 1.5e9}, {-0x3p40, -0x3p40}, {0x1p70, 0x1p62}, {-0x1p70, -0x1p62}};
  for (HashGridAtomics atomics : {HashGridAtomics::Split32, HashGridAtomics::Owned, HashGridAtomics::Auto}) {
    HashGrid grid(ctx, e, atomics);
    DeviceBuffer<float> pts(ctx, origin, "test.points"), grad(ctx, e.parameter_count(), "test.grad_table");
    for (const auto& [scaled, rounded] : cases) {
      INFO("g 2^8 = " << std::setprecision(17) << scaled << " owned " << grid.uses_owned_sums());
      const float g = static_cast<float>(std::ldexp(scaled, -8));
      REQUIRE(double(g) == std::ldexp(scaled, -8));  // the case itself is exact in float
      DeviceBuffer<float> g_dev(ctx, std::vector<float>{g}, "test.grad_features");
      grad.fill(kPoison);
      grid.backward(pts, 1, g_dev, 1, 0, grad, 0);
      const std::vector<float> got = grad.download();
      CHECK(double(got[0]) == std::ldexp(rounded, -8));
      for (std::size_t k = 1; k < got.size(); ++k) CHECK(got[k] == 0.0f);
    }
  }
}

TEST_CASE("hash grid checks its buffers and initialises from Philox", "[hash][grid]") {
  Context& ctx = test_context();
  const HashGridEncoding e = make_encoding(2, 6, 2, 2, 4);
  HashGrid grid(ctx, e);
  const std::size_t P = e.parameter_count();
  DeviceBuffer<float> pts(ctx, 30, "test.points"), table(ctx, P, "test.table"), out(ctx, 10 * 4, "test.out");
  CHECK_NOTHROW(grid.forward(pts, 10, table, 0, out, 4, 0));
  CHECK_THROWS_WITH(grid.forward(pts, 10, table, 0, out, 3, 0), Catch::Contains("leading dimension"));
  CHECK_THROWS_WITH(grid.forward(pts, 11, table, 0, out, 4, 0), Catch::Contains("test.points"));
  CHECK_THROWS_WITH(grid.forward(pts, 10, table, 1, out, 4, 0), Catch::Contains("test.table"));
  CHECK_THROWS_WITH(grid.forward(pts, 10, table, 0, out, 5, 0), Catch::Contains("test.out"));
  CHECK_THROWS_WITH(grid.backward(pts, 10, out, 4, 0, table, 1), Catch::Contains("test.table"));
  if (!device_has_int64_atomics(ctx))
    CHECK_THROWS_WITH(HashGrid(ctx, e, HashGridAtomics::Int64), Catch::Contains("cl_khr_int64_base_atomics"));

  const HashGridEncoding big;  // the default table: 10.5M values
  std::vector<float> a(big.parameter_count() + 1, 7.0f), b(big.parameter_count(), 0.0f);
  HashGrid::initialize(big, a, 1, 42, 3);
  HashGrid::initialize(big, b, 0, 42, 3);
  CHECK(a[0] == 7.0f);
  CHECK(std::memcmp(a.data() + 1, b.data(), b.size() * sizeof(float)) == 0);  // offset only shifts
  double sum = 0.0, lo = 1.0, hi = -1.0;
  for (float v : b) {
    sum += v;
    lo = std::min(lo, double(v));
    hi = std::max(hi, double(v));
  }
  // Host Philox, fixed data. U[-1e-4, 1e-4) from 24-bit integers: float rounding keeps both ends inside; among
  // 10.5M draws P(none above 0.9999e-4) = e^-525. The mean's standard deviation is 5.8e-5 / sqrt(1.05e7) = 1.8e-8.
  CHECK(lo >= -1e-4);
  CHECK(hi < 1e-4);
  CHECK(hi > 0.9999e-4);
  CHECK(std::fabs(sum / double(b.size())) < 1e-7);  // 5.6 standard deviations
  HashGrid::initialize(big, a, 0, 43, 3);
  CHECK(std::memcmp(a.data(), b.data(), 64 * sizeof(float)) != 0);  // another seed, other values
}
