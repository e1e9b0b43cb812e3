// HashField against a double-precision host model of the whole field on a tiny config (forward,
// and every parameter gradient by central finite differences), its box mask, density(), state,
// optimiser groups, determinism, and an end-to-end fit of a known density/colour function.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <random>

#include "nerfcl/nn/hash_field.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// ---------------------------------------------------------------------------------------------
// Double reference of the field, from the layout documented in hash_field.h and hash_grid.h.

struct RefField {
  HashFieldConfig c;
  std::array<double, 3> lo, hi;
  std::vector<std::uint64_t> res, offset, entries;
  std::vector<bool> dense;
  struct Layer {
    std::size_t in, out, offset;
    int act;  // 0 none, 1 relu, 2 sigmoid
  };
  std::vector<Layer> density, color;
  std::size_t params = 0;
  mutable double min_abs_relu_input = INFINITY;  // closest ReLU pre-activation to its kink

  RefField(const HashFieldConfig& config, std::array<float, 3> l, std::array<float, 3> h) : c(config) {
    for (int a = 0; a < 3; ++a) lo[a] = l[a], hi[a] = h[a];
    const HashGridEncoding& g = c.grid;
    const double b =
        g.levels > 1 ? std::exp(std::log(double(g.finest_resolution) / g.base_resolution) / (g.levels - 1)) : 1.0;
    const std::uint64_t T = 1ull << g.log2_table_size;
    std::uint64_t off = 0;
    for (int lv = 0; lv < g.levels; ++lv) {
      // + 1e-6: pow's ~1e-16 error must not floor an integer N_l (N_max) to one below; no tested level lies
      // within 1e-6 below an integer otherwise (the library uses a relative 1e-9 for the same purpose).
      const std::uint64_t n = std::uint64_t(std::floor(g.base_resolution * std::pow(b, lv) + 1e-6));
      const std::uint64_t v = (n + 1) * (n + 1) * (n + 1);
      res.push_back(n);
      dense.push_back(v <= T);
      entries.push_back(std::min(v, T));
      offset.push_back(off);
      off += entries.back();
    }
    params = off * g.features_per_level;
    std::size_t in = std::size_t(g.levels * g.features_per_level);
    for (int k = 0; k <= c.density_hidden_layers; ++k) {
      const bool last = k == c.density_hidden_layers;
      const std::size_t out = last ? c.density_outputs : c.density_hidden_width;
      density.push_back({in, out, params, last ? 0 : 1});
      params += out * (in + 1);
      in = out;
    }
    in = std::size_t(c.density_outputs + c.sh_degree * c.sh_degree);
    for (int k = 0; k <= c.color_hidden_layers; ++k) {
      const bool last = k == c.color_hidden_layers;
      const std::size_t out = last ? 3 : c.color_hidden_width;
      color.push_back({in, out, params, last ? 2 : 1});
      params += out * (in + 1);
      in = out;
    }
  }

  std::vector<double> layer(const std::vector<double>& p, const Layer& L, const std::vector<double>& x) const {
    std::vector<double> y(L.out);
    for (std::size_t o = 0; o < L.out; ++o) {
      double z = p[L.offset + L.out * L.in + o];
      for (std::size_t i = 0; i < L.in; ++i) z += p[L.offset + o * L.in + i] * x[i];
      if (L.act == 1) min_abs_relu_input = std::min(min_abs_relu_input, std::fabs(z));
      y[o] = L.act == 1 ? std::max(z, 0.0) : L.act == 2 ? 1.0 / (1.0 + std::exp(-z)) : z;
    }
    return y;
  }

  // Real SH (tiny-cuda-nn constants, checked against the Legendre construction in test_encode_sh).
  static std::vector<double> sh(const float* d, int degree) {
    const double x = d[0], y = d[1], z = d[2];
    std::vector<double> v = {0.28209479177387814,
                             -0.48860251190291992 * y,
                             0.48860251190291992 * z,
                             -0.48860251190291992 * x,
                             1.0925484305920792 * x * y,
                             -1.0925484305920792 * y * z,
                             0.94617469575756008 * z * z - 0.31539156525252005,
                             -1.0925484305920792 * x * z,
                             0.54627421529603959 * (x * x - y * y),
                             0.59004358992664352 * y * (y * y - 3 * x * x),
                             2.8906114426405543 * x * y * z,
                             0.45704579946446572 * y * (1 - 5 * z * z),
                             0.37317633259011540 * z * (5 * z * z - 3),
                             0.45704579946446572 * x * (1 - 5 * z * z),
                             1.4453057213202771 * z * (x * x - y * y),
                             0.59004358992664352 * x * (3 * y * y - x * x)};
    v.resize(std::size_t(degree * degree));
    return v;
  }

  // One sample: raw sigma and rgb.
  void sample(const std::vector<double>& p, const float* point, const float* dir, double& raw_sigma,
              double rgb[3]) const {
    const int F = c.grid.features_per_level;
    double u[3];
    bool inside = true;
    for (int a = 0; a < 3; ++a) {
      u[a] = (double(point[a]) - lo[a]) / (hi[a] - lo[a]);
      inside = inside && u[a] >= 0.0 && u[a] <= 1.0;
      u[a] = std::min(std::max(u[a], 0.0), 1.0);
    }
    std::vector<double> feat(std::size_t(c.grid.levels * F), 0.0);
    for (int lv = 0; lv < c.grid.levels; ++lv) {
      std::uint64_t cell[3];
      double frac[3];
      for (int a = 0; a < 3; ++a) {
        const double q = u[a] * double(res[lv]);
        const double cc = std::min(std::floor(q), double(res[lv] - 1));
        cell[a] = std::uint64_t(cc);
        frac[a] = q - cc;
      }
      for (int corner = 0; corner < 8; ++corner) {
        std::uint64_t v[3];
        double w = 1.0;
        for (int a = 0; a < 3; ++a) {
          const int bit = (corner >> a) & 1;
          v[a] = cell[a] + bit;
          w *= bit ? frac[a] : 1.0 - frac[a];
        }
        std::uint64_t e;
        if (dense[lv])
          e = v[0] + (res[lv] + 1) * (v[1] + (res[lv] + 1) * v[2]);
        else
          e = (std::uint32_t(v[0]) ^ (std::uint32_t(v[1]) * 2654435761u) ^ (std::uint32_t(v[2]) * 805459861u)) %
              entries[lv];
        for (int f = 0; f < F; ++f) feat[lv * F + f] += w * p[(offset[lv] + e) * F + f];
      }
    }
    std::vector<double> h = feat;
    for (const Layer& L : density) h = layer(p, L, h);
    raw_sigma = inside ? h[0] : double(c.outside_raw_sigma);
    std::vector<double> x = h;
    const std::vector<double> s = sh(dir, c.sh_degree);
    x.insert(x.end(), s.begin(), s.end());
    for (const Layer& L : color) x = layer(p, L, x);
    for (int k = 0; k < 3; ++k) rgb[k] = x[k];
  }
};

HashFieldConfig tiny_config() {
  HashFieldConfig c;
  c.grid.levels = 2;
  c.grid.log2_table_size = 6;  // level 0: N = 2, 27 dense entries; level 1: N = 5, 216 vertices hashed into 64
  c.grid.features_per_level = 2;
  c.grid.base_resolution = 2;
  c.grid.finest_resolution = 5;
  c.density_hidden_width = 8;
  c.density_outputs = 5;
  c.color_hidden_width = 8;
  return c;
}

const std::array<float, 3> kLo = {-1.5f, -1.0f, -0.5f}, kHi = {1.5f, 2.0f, 0.5f};  // not a cube

struct Samples {
  std::size_t n;
  std::vector<float> points, dirs;
};

// Points spread over the box and a margin around it (some outside), unit view directions.
Samples make_samples(std::size_t n, std::uint32_t seed, float margin) {
  Samples s{n, {}, {}};
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f), nd(-1.0f, 1.0f);
  for (std::size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) s.points.push_back(kLo[a] - margin + (kHi[a] - kLo[a] + 2 * margin) * u(rng));
    float d[3] = {nd(rng), nd(rng), nd(rng) + 0.1f};
    const float len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (float v : d) s.dirs.push_back(v / len);
  }
  return s;
}

bool inside_box(const float* p) {
  for (int a = 0; a < 3; ++a)
    if (p[a] < kLo[a] || p[a] > kHi[a]) return false;
  return true;
}

std::vector<float> concat(const std::vector<float>& a, const std::vector<float>& b) {
  std::vector<float> out = a;
  out.insert(out.end(), b.begin(), b.end());
  return out;
}

}  // namespace

TEST_CASE("hash field config defaults, JSON and validation", "[hash][field]") {
  const HashFieldConfig c;
  CHECK(c.grid.levels == 16);
  CHECK(c.grid.log2_table_size == 19);
  CHECK(c.grid.features_per_level == 2);
  CHECK(c.grid.base_resolution == 16);
  CHECK(c.grid.finest_resolution == 512);
  CHECK(c.density_hidden_layers == 1);
  CHECK(c.density_hidden_width == 64);
  CHECK(c.density_outputs == 16);
  CHECK(c.sh_degree == 4);
  CHECK(c.color_hidden_layers == 2);
  CHECK(c.color_hidden_width == 64);
  CHECK(c.adam.beta1 == 0.9f);
  CHECK(c.adam.beta2 == 0.99f);
  CHECK(c.adam.epsilon == 1e-15f);
  CHECK(c.adam.weight_decay == 1e-6f);
  CHECK(c.schedule.at(0) == 1e-2f);
  CHECK(HashFieldConfig::from_json(c.to_json()) == c);
  HashFieldConfig t = tiny_config();
  t.schedule.decay_rate = 0.5f;
  CHECK(HashFieldConfig::from_json(t.to_json()) == t);
  CHECK(HashFieldConfig::from_json(nlohmann::json::object()) == c);
  CHECK_THROWS_WITH(HashFieldConfig::from_json({{"colour_hidden_width", 3}}), Catch::Contains("unknown key"));
  CHECK_THROWS_WITH(HashFieldConfig::from_json({{"grid", {{"levels", 0}}}}), Catch::Contains("levels"));
  CHECK_THROWS_WITH(HashFieldConfig::from_json({{"sh_degree", 5}}), Catch::Contains("sh_degree"));
  CHECK_THROWS_WITH(HashFieldConfig::from_json({{"density_outputs", 0}}), Catch::Contains("density_outputs"));

  Context& ctx = test_context();
  CHECK_THROWS_WITH(HashField(ctx, t, {0, 0, 0}, {1, 0, 1}, 4, 1), Catch::Contains("lo < hi"));
  HashField field(ctx, t, kLo, kHi, 4, 1);
  CHECK(field.type() == "hash");
  CHECK(field.capacity() == 4);
  const RefField ref(t, kLo, kHi);
  CHECK(field.parameter_count() == ref.params);
  // The default model: 5262476·2 table values, 32->64->16 density, [16|16]->64->64->3 colour.
  HashFieldConfig d;
  d.grid.log2_table_size = 12;  // a small table, same MLPs
  HashField small(ctx, d, kLo, kHi, 1, 1);
  CHECK(small.mlp_parameter_count() ==
        (32 * 64 + 64) + (64 * 16 + 16) + (32 * 64 + 64) + (64 * 64 + 64) + (64 * 3 + 3));
  CHECK(small.mlp_flops_per_sample_forward() == 2.0 * (32 * 64 + 64 * 16 + 32 * 64 + 64 * 64 + 64 * 3));
}

TEST_CASE("hash field forward and parameter gradients match the double model and finite differences", "[hash][field]") {
  Context& ctx = test_context();
  const HashFieldConfig c = tiny_config();
  const RefField ref(c, kLo, kHi);
  const std::size_t n = 37;
  const Samples s = make_samples(n, 5, 0.1f);
  std::size_t outside = 0;
  for (std::size_t i = 0; i < n; ++i) outside += !inside_box(&s.points[3 * i]);
  REQUIRE(outside >= 4);
  REQUIRE(outside <= n - 20);

  HashField field(ctx, c, kLo, kHi, n + 3, 17);
  // A table of O(1) values (the U(±1e-4) init would make the encoding's gradients invisible).
  std::map<std::string, std::vector<float>> state = field.state(false);
  state["hash.table"] = random_floats(state["hash.table"].size(), -1.0f, 1.0f, 18);
  field.load_state(state, {}, false);
  const std::vector<double> p0 = [&] {
    const std::vector<float> all = concat(state["hash.table"], state["hash.mlp"]);
    return std::vector<double>(all.begin(), all.end());
  }();
  REQUIRE(p0.size() == ref.params);

  DeviceBuffer<float> pts(ctx, s.points, "test.points"), dirs(ctx, s.dirs, "test.dirs");
  DeviceBuffer<float> raw(ctx, n + 5, "test.raw_sigma"), rgb(ctx, 3 * n + 5, "test.rgb");
  raw.fill(kPoison);
  rgb.fill(kPoison);
  field.forward(pts, dirs, n, raw, rgb);
  const std::vector<float> got_raw = raw.download(), got_rgb = rgb.download();

  double scale_raw = 0.0;
  std::vector<double> want_raw(n), want_rgb(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    ref.sample(p0, &s.points[3 * i], &s.dirs[3 * i], want_raw[i], &want_rgb[3 * i]);
    scale_raw = std::max(scale_raw, std::fabs(want_raw[i]));
  }
  for (std::size_t i = 0; i < n; ++i) {
    INFO("sample " << i << " inside " << inside_box(&s.points[3 * i]));
    if (!inside_box(&s.points[3 * i])) CHECK(got_raw[i] == c.outside_raw_sigma);  // a copied constant: exact
    // The box mapping ((p - lo)·inv, 3 roundings) and the grid give the same bits on every device; what varies is
    // the density GEMMs' order and FMA over ≤ 8 terms (≤ 8·2^-24 of Σ|terms|): ~1e-6 of the scale in all.
    CHECK(std::fabs(got_raw[i] - want_raw[i]) <= 1e-5 * scale_raw);
    // rgb = sigmoid(z): its own 6 ulp (≤ 3.6e-7) plus σ' ≤ 1/4 times z's error (u off by ≤ 1.8e-7, ×N = 5 ×|Δtable|
    // ≤ 2 into a feature, then three ≤ 21-term layers): an estimate, not a strict bound; the tightest check here.
    for (int k = 0; k < 3; ++k) CHECK(std::fabs(got_rgb[3 * i + k] - want_rgb[3 * i + k]) <= 1e-6);
  }
  for (std::size_t i = n; i < n + 5; ++i) CHECK(got_raw[i] == kPoison);  // guard cells: never written
  for (std::size_t i = 3 * n; i < 3 * n + 5; ++i) CHECK(got_rgb[i] == kPoison);

  // L = Σ a_i raw_i + Σ b_ik rgb_ik, so (a, b) is dL/d(outputs).
  const std::vector<float> a = random_floats(n, -1.0f, 1.0f, 19), b = random_floats(3 * n, -1.0f, 1.0f, 20);
  DeviceBuffer<float> ga(ctx, a, "test.grad_raw_sigma"), gb(ctx, b, "test.grad_rgb");
  field.backward(ga, gb, n);
  const std::vector<float> grads = field.gradients().download();
  REQUIRE(grads.size() == ref.params);

  auto loss = [&](const std::vector<double>& p) {
    double total = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      double r, col[3];
      ref.sample(p, &s.points[3 * i], &s.dirs[3 * i], r, col);
      total += a[i] * r;
      for (int k = 0; k < 3; ++k) total += b[3 * i + k] * col[k];
    }
    return total;
  };
  ref.min_abs_relu_input = INFINITY;
  loss(p0);
  // A step h moves a ReLU input by ≤ h·|∂z/∂θ| (≲ 1e-5 here), so with every input ≥ 1e-4 from its kink no central
  // difference straddles one.
  REQUIRE(ref.min_abs_relu_input > 1e-4);
  const double h = 1e-6;
  std::vector<double> fd(ref.params);
  std::vector<double> p = p0;
  for (std::size_t k = 0; k < ref.params; ++k) {
    p[k] = p0[k] + h;
    const double up = loss(p);
    p[k] = p0[k] - h;
    fd[k] = (up - loss(p)) / (2 * h);
    p[k] = p0[k];
  }
  // Compare per block (table, each layer) relative to the block's largest gradient. fp32 backward: ~1e-6 (≤ 37-row
  // GEMM sums, fixed-point table sums ≤ 4.2e-7). FD in double: L's round-off (~1e-14, |L| ~ 10) over 2h gives ~5e-9,
  // ≤ 5e-6 of a block scale ≥ 1e-3; truncation h²·f'''/6 ~ 1e-13.
  const std::size_t table = field.table_parameter_count();
  std::vector<std::pair<std::size_t, std::size_t>> blocks = {{0, table}};
  for (const auto* mlp : {&ref.density, &ref.color})
    for (const auto& L : *mlp) blocks.push_back({L.offset, L.offset + L.out * (L.in + 1)});
  for (const auto& [begin, end] : blocks) {
    double scale = 0.0, worst = 0.0, nonzero = 0;
    for (std::size_t k = begin; k < end; ++k) scale = std::max(scale, std::fabs(fd[k]));
    for (std::size_t k = begin; k < end; ++k) {
      const double e = std::fabs(grads[k] - fd[k]);
      worst = std::max(worst, e == e ? e : INFINITY);
      nonzero += fd[k] != 0.0;
    }
    INFO("parameters [" << begin << ", " << end << "): scale " << scale << ", worst error " << worst);
    CHECK(scale > 1e-3);
    CHECK(nonzero > 0.3 * double(end - begin));
    CHECK(worst <= 2e-5 * scale);
  }
}

TEST_CASE("hash field density() equals forward's raw density and leaves backward intact", "[hash][field]") {
  Context& ctx = test_context();
  const HashFieldConfig c = tiny_config();
  const std::size_t n = 300;
  const Samples s = make_samples(n, 9, 0.2f), other = make_samples(n, 10, 0.2f);
  HashField field(ctx, c, kLo, kHi, n, 3);
  auto st = field.state(false);
  st["hash.table"] = random_floats(st["hash.table"].size(), -1.0f, 1.0f, 4);
  field.load_state(st, {}, false);
  DeviceBuffer<float> pts(ctx, s.points, "test.points"), dirs(ctx, s.dirs, "test.dirs");
  DeviceBuffer<float> pts2(ctx, other.points, "test.points2");
  DeviceBuffer<float> raw(ctx, n, "test.raw"), rgb(ctx, 3 * n, "test.rgb"), raw2(ctx, n, "test.raw2");
  DeviceBuffer<float> ga(ctx, random_floats(n, -1, 1, 5), "test.ga"),
      gb(ctx, random_floats(3 * n, -1, 1, 6), "test.gb");
  field.forward(pts, dirs, n, raw, rgb);
  field.backward(ga, gb, n);
  const std::vector<float> g_clean = field.gradients().download();
  field.forward(pts, dirs, n, raw, rgb);
  field.density(pts2, n, raw2);  // between forward and backward, on other points
  field.backward(ga, gb, n);
  const std::vector<float> g_after = field.gradients().download();
  // Bit-exact on one device: the same kernels and GEMM shapes on the same inputs repeat the same IEEE operations
  // in the same order (fixed-order sums, fixed-point table gradients, no float atomics).
  CHECK(std::memcmp(g_clean.data(), g_after.data(), g_clean.size() * sizeof(float)) == 0);
  field.density(pts, n, raw2);
  const std::vector<float> a = raw.download(), b = raw2.download();
  CHECK(std::memcmp(a.data(), b.data(), n * sizeof(float)) == 0);
  // NaN points are reported, not hidden as "outside".
  std::vector<float> bad = s.points;
  bad[4] = NAN;
  pts.upload(bad);
  field.density(pts, n, raw2);
  const std::vector<float> nan_raw = raw2.download();
  CHECK(std::isnan(nan_raw[1]));
  CHECK(!std::isnan(nan_raw[0]));
  // n = 0: nothing to do, and the gradients are zero (overwritten, not accumulated).
  field.forward(pts, dirs, 0, raw, rgb);
  field.backward(ga, gb, 0);
  std::size_t nonzero = 0;
  for (float v : field.gradients().download()) nonzero += v != 0.0f;
  CHECK(nonzero == 0);
  field.forward(pts, dirs, n, raw, rgb);
  CHECK_THROWS_WITH(field.density(pts, n + 1, raw2), Catch::Contains("capacity"));
  DeviceBuffer<float> g_short(ctx, n - 1, "test.short");
  CHECK_THROWS_WITH(field.backward(g_short, gb, n), Catch::Contains("test.short"));
  CHECK_THROWS_WITH(field.backward(ga, gb, n - 1), Catch::Contains("last forward"));
}

TEST_CASE("hash field state round-trips and Adam skips weight decay on table and biases", "[hash][field]") {
  Context& ctx = test_context();
  HashFieldConfig c = tiny_config();
  const std::size_t n = 50;
  const Samples s = make_samples(n, 11, 0.1f);
  DeviceBuffer<float> pts(ctx, s.points, "test.points"), dirs(ctx, s.dirs, "test.dirs");
  DeviceBuffer<float> raw(ctx, n, "test.raw"), rgb(ctx, 3 * n, "test.rgb");
  DeviceBuffer<float> ga(ctx, random_floats(n, -1, 1, 12), "test.ga"),
      gb(ctx, random_floats(3 * n, -1, 1, 13), "test.gb");
  HashField a(ctx, c, kLo, kHi, n, 21), b(ctx, c, kLo, kHi, n, 22);
  for (std::uint64_t step = 0; step < 3; ++step) {
    a.forward(pts, dirs, n, raw, rgb);
    a.backward(ga, gb, n);
    a.optimizer_step(step);
  }
  const auto saved = a.state(true);
  for (const char* name :
       {"hash.table", "hash.mlp", "hash.table.adam_m", "hash.table.adam_v", "hash.mlp.adam_m", "hash.mlp.adam_v"})
    CHECK(saved.count(name) == 1);
  CHECK(saved.at("hash.table").size() == a.table_parameter_count());
  CHECK(a.optimizer_steps().at("hash.adam") == 3);
  b.load_state(saved, a.optimizer_steps(), true);
  for (HashField* f : {&a, &b}) {
    f->forward(pts, dirs, n, raw, rgb);
    f->backward(ga, gb, n);
    f->optimizer_step(3);
  }
  // Bit-exact: b holds a's state bit for bit, and both run the same operations on it (see density() above).
  const auto sa = a.state(true), sb = b.state(true);
  for (const auto& [name, values] : sa) {
    INFO(name);
    CHECK(std::memcmp(values.data(), sb.at(name).data(), values.size() * sizeof(float)) == 0);
  }
  auto broken = saved;
  broken.erase("hash.mlp");
  CHECK_THROWS_WITH(b.load_state(broken, a.optimizer_steps(), false), Catch::Contains("hash.mlp"));
  broken = saved;
  broken["hash.table"].pop_back();
  CHECK_THROWS_WITH(b.load_state(broken, a.optimizer_steps(), false), Catch::Contains("hash.table"));
  CHECK_THROWS_WITH(b.load_state(saved, {}, true), Catch::Contains("hash.adam"));

  // Zero gradients: with L2 weight decay the weights' Adam gradient is wd·w, so each weight moves by
  // ~lr towards 0 on the first step; biases and the table (no decay) must not move at all (bit-exact: g = 0 gives
  // m = v = 0 and an update of exactly 0 / eps = 0). The weights' step is lr·(1 - eps/|g| ~ 1e-8) within a few ulp,
  // and storing w1 rounds by ≤ 2^-26 (|w| < 0.5): 1.5e-6·lr; 1e-3·lr catches a missing or doubled decay step.
  HashField f(ctx, c, kLo, kHi, n, 23);
  const auto before = f.state(false);
  f.gradients().fill(0.0f);
  f.optimizer_step(0);
  const auto after = f.state(false);
  CHECK(std::memcmp(before.at("hash.table").data(), after.at("hash.table").data(),
                    before.at("hash.table").size() * sizeof(float)) == 0);
  const float lr = f.learning_rate(0);
  const std::size_t table = f.table_parameter_count();
  std::size_t bad = 0;
  for (const auto* layers : {&f.density_layers(), &f.color_layers()})
    for (const Linear& layer : *layers) {
      for (std::size_t k = layer.weight_offset(); k < layer.bias_offset(); ++k) {
        const float w0 = before.at("hash.mlp")[k - table], w1 = after.at("hash.mlp")[k - table];
        bad += !(std::fabs((w0 - w1) - std::copysign(lr, w0)) <= 1e-3f * lr || w0 == 0.0f);
      }
      for (std::size_t k = layer.bias_offset(); k < layer.bias_offset() + layer.output_width(); ++k)
        bad += before.at("hash.mlp")[k - table] != after.at("hash.mlp")[k - table];
    }
  CHECK(bad == 0);
}

TEST_CASE("hash field fits a known density and colour function", "[hash][field][fit]") {
  // Regression to smooth 3D targets through the whole model (grid, both MLPs, SH), with the loss on
  // the field outputs, in unit-cube coordinates u:
  //   raw sigma*(u) = 2 sin(2π u0) cos(2π u1) + 4 (u2 - 0.5)             (variance 2.33)
  //   rgb*_k(u, d)  = 0.5 + 0.2 sin(2π u_k) + 0.2 d_k                    (variance 0.033)
  // fitted separately (the density target's gradients are 70x the colour's and would starve the
  // colour MLP's position input in a joint fit of 200 steps). The MLPs see position only through the
  // grid, so a missing table gradient leaves sigma* at 99 % and rgb* at 60 % of its variance
  // (measured); with correct gradients they reach 0.01 % and 0.2 %.
  Context& ctx = test_context();
  HashFieldConfig c;
  c.grid.levels = 8;
  c.grid.log2_table_size = 14;
  c.grid.base_resolution = 4;
  c.grid.finest_resolution = 64;
  const std::size_t n = 2048;
  DeviceBuffer<float> pts(ctx, 3 * n, "fit.points"), dirs(ctx, 3 * n, "fit.dirs");
  DeviceBuffer<float> raw(ctx, n, "fit.raw"), rgb(ctx, 3 * n, "fit.rgb");
  DeviceBuffer<float> ga(ctx, n, "fit.grad_raw"), gb(ctx, 3 * n, "fit.grad_rgb");
  std::vector<float> target_raw(n), target_rgb(3 * n);
  auto batch = [&](std::uint32_t seed) {
    const Samples s = make_samples(n, seed, 0.0f);
    for (std::size_t i = 0; i < n; ++i) {
      double u[3];
      for (int a = 0; a < 3; ++a) u[a] = (s.points[3 * i + a] - kLo[a]) / (kHi[a] - kLo[a]);
      target_raw[i] = float(2 * std::sin(2 * M_PI * u[0]) * std::cos(2 * M_PI * u[1]) + 4 * (u[2] - 0.5));
      for (int k = 0; k < 3; ++k)
        target_rgb[3 * i + k] = float(0.5 + 0.2 * std::sin(2 * M_PI * u[k]) + 0.2 * s.dirs[3 * i + k]);
    }
    pts.upload(s.points);
    dirs.upload(s.dirs);
  };
  // Trains a fresh field for steps on L = ws · mean (raw - raw*)² + wc · mean_3n (rgb - rgb*)² and
  // returns the held-out mean squared errors {raw, rgb}.
  auto fit = [&](std::size_t steps, float ws, float wc) {
    HashField field(ctx, c, kLo, kHi, n, 7);
    double mse_raw = 0.0, mse_rgb = 0.0;
    auto evaluate = [&](bool gradients) {
      field.forward(pts, dirs, n, raw, rgb);
      const std::vector<float> r = raw.download(), col = rgb.download();
      std::vector<float> gr(n), gc(3 * n);
      mse_raw = mse_rgb = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        mse_raw += double(r[i] - target_raw[i]) * (r[i] - target_raw[i]) / n;
        gr[i] = ws * 2.0f * (r[i] - target_raw[i]) / n;
      }
      for (std::size_t i = 0; i < 3 * n; ++i) {
        mse_rgb += double(col[i] - target_rgb[i]) * (col[i] - target_rgb[i]) / (3 * n);
        gc[i] = wc * 2.0f * (col[i] - target_rgb[i]) / (3 * n);
      }
      if (!gradients) return;
      ga.upload(gr);
      gb.upload(gc);
      field.backward(ga, gb, n);
    };
    for (std::size_t step = 0; step < steps; ++step) {
      batch(std::uint32_t(step));
      evaluate(true);
      field.optimizer_step(step);
    }
    batch(999);  // held-out points
    evaluate(false);
    return std::make_pair(mse_raw, mse_rgb);
  };
  const auto density = fit(150, 1.0f, 0.0f);
  INFO("density fit: raw sigma mse " << density.first << " (target variance 2.33)");
  CHECK(density.first < 0.01 * 2.33);  // measured 0.01 % of the variance; 1 %; no table gradient: 99 %
  const auto colour = fit(200, 0.0f, 1.0f);
  INFO("colour fit: rgb mse " << colour.second << " (target variance 0.033)");
  CHECK(colour.second < 0.02 * 0.0333);  // measured 0.2 % of the variance; 2 %; no table gradient: 60 %
}
