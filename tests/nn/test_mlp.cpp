// The NeRF MLP against the double reference of nn_reference.h: the vanilla model and the
// no-view-dirs variant, forward and every gradient, at 1, 7, 1000 and 4096·64 rows; plus config,
// layout, inference path, GEMM shape listing, parameter I/O and determinism.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <random>

#include "nerfcl/nn/mlp.h"
#include "nn_reference.h"
#include "support/test_context.h"

using namespace nerfcl;
using testing::kPoison;

namespace {

struct MlpInputs {
  std::vector<float> pos, dir, gs, gr;
};

MlpInputs make_inputs(const MlpConfig& c, std::size_t n, const std::vector<std::size_t>& grad_rows,
                      std::uint32_t seed) {
  MlpInputs in;
  // Encoded inputs look like gamma(x): sines and cosines in [-1, 1].
  in.pos = testing::random_floats(n * c.position_dim, -1.0f, 1.0f, seed);
  in.dir = testing::random_floats(n * c.direction_dim, -1.0f, 1.0f, seed + 1);
  in.gs.assign(n, 0.0f);
  in.gr.assign(3 * n, 0.0f);
  const std::vector<float> gs = testing::random_floats(grad_rows.size(), -1.0f, 1.0f, seed + 2);
  const std::vector<float> gr = testing::random_floats(3 * grad_rows.size(), -1.0f, 1.0f, seed + 3);
  for (std::size_t q = 0; q < grad_rows.size(); ++q) {
    in.gs[grad_rows[q]] = gs[q];
    for (int k = 0; k < 3; ++k) in.gr[3 * grad_rows[q] + k] = gr[3 * q + k];
  }
  return in;
}

// The rows of in whose reference ReLU inputs all lie at least 1e-5 from 0 keep their upstream gradient;
// the others get none. The device's fp32 pre-activations are off by ~1e-7 (see kTolerance), so a unit
// closer to its kink than that may fall on the other side, which changes the row's gradient by O(1) and
// no tolerance covers; 1e-5 is 100x that error and drops ~2% of the rows (P(|z| < 1e-5) per unit times
// ~2000 units per row).
MlpInputs away_from_kinks(const NerfMlp& net, MlpInputs in, const std::vector<std::size_t>& rows) {
  const MlpConfig& c = net.config();
  const testing::RefMlp ref(c);
  const std::vector<double> p = testing::to_double(net.download_parameters());
  for (std::size_t r : rows) {
    const std::vector<double> pos(in.pos.begin() + r * c.position_dim, in.pos.begin() + (r + 1) * c.position_dim);
    const std::vector<double> dir(in.dir.begin() + r * c.direction_dim, in.dir.begin() + (r + 1) * c.direction_dim);
    std::vector<double> z;
    double sigma = 0, rgb[3];
    ref.row(p, pos.data(), dir.data(), sigma, rgb, 0, nullptr, nullptr, nullptr, nullptr, nullptr, &z);
    bool near_kink = false;
    for (double v : z) near_kink = near_kink || std::fabs(v) < 1e-5;
    if (!near_kink) continue;
    in.gs[r] = 0;
    for (int k = 0; k < 3; ++k) in.gr[3 * r + k] = 0;
  }
  return in;
}

struct MlpOutputs {
  std::vector<float> sigma, rgb, grads, gpos, gdir;
};

MlpOutputs run_device(NerfMlp& net, const MlpInputs& in, std::size_t n, bool input_grads) {
  Context& ctx = testing::test_context();
  const MlpConfig& c = net.config();
  const std::size_t guard = 9;
  DeviceBuffer<float> pos(ctx, in.pos, "t.pos"), dir(ctx, in.dir, "t.dir");
  DeviceBuffer<float> sigma(ctx, n + guard, "t.sigma"), rgb(ctx, 3 * n + guard, "t.rgb");
  sigma.fill(kPoison);
  rgb.fill(kPoison);
  net.gradients().fill(kPoison);  // backward must overwrite every gradient
  net.forward(pos, dir, n, sigma, rgb);
  DeviceBuffer<float> gs(ctx, in.gs, "t.gs"), gr(ctx, in.gr, "t.gr");
  DeviceBuffer<float> gpos(ctx, n * c.position_dim + guard, "t.gpos"), gdir(ctx, n * c.direction_dim + guard, "t.gdir");
  gpos.fill(kPoison);
  gdir.fill(kPoison);
  net.backward(gs, gr, n, input_grads ? &gpos : nullptr, input_grads ? &gdir : nullptr);
  MlpOutputs out{sigma.download(), rgb.download(), net.gradients().download(), gpos.download(), gdir.download()};
  for (std::size_t i = 0; i < guard; ++i) {  // guard cells are never written: bit-exact
    REQUIRE(out.sigma[n + i] == kPoison);
    REQUIRE(out.rgb[3 * n + i] == kPoison);
    REQUIRE(out.gpos[n * c.position_dim + i] == kPoison);
    REQUIRE(out.gdir[n * c.direction_dim + i] == kPoison);
  }
  return out;
}

// Compares the device run with the reference on rows (all rows carrying gradient are in rows).
void check_against_reference(const NerfMlp& net, const MlpInputs& in, const MlpOutputs& dev,
                             const std::vector<std::size_t>& rows, bool input_grads, double tol) {
  const MlpConfig& c = net.config();
  const testing::RefMlp ref(c);
  REQUIRE(ref.parameter_count() == net.parameter_count());
  const std::vector<double> p = testing::to_double(net.download_parameters());
  std::vector<double> grads(p.size(), 0.0), ref_sigma, ref_rgb, ref_gpos, ref_gdir;
  std::vector<float> dev_sigma, dev_rgb, dev_gpos, dev_gdir;
  std::vector<double> gpos(c.position_dim), gdir(c.direction_dim);
  for (std::size_t r : rows) {
    const std::vector<double> pos(in.pos.begin() + r * c.position_dim, in.pos.begin() + (r + 1) * c.position_dim);
    const std::vector<double> dir(in.dir.begin() + r * c.direction_dim, in.dir.begin() + (r + 1) * c.direction_dim);
    const double gr[3] = {in.gr[3 * r], in.gr[3 * r + 1], in.gr[3 * r + 2]};
    double sigma = 0, rgb[3];
    ref.row(p, pos.data(), dir.data(), sigma, rgb, in.gs[r], gr, &grads, gpos.data(), gdir.data());
    ref_sigma.push_back(sigma);
    dev_sigma.push_back(dev.sigma[r]);
    for (int k = 0; k < 3; ++k) {
      ref_rgb.push_back(rgb[k]);
      dev_rgb.push_back(dev.rgb[3 * r + k]);
    }
    for (int k = 0; k < c.position_dim; ++k) {
      ref_gpos.push_back(gpos[k]);
      dev_gpos.push_back(dev.gpos[r * c.position_dim + k]);
    }
    for (int k = 0; k < c.direction_dim; ++k) {
      ref_gdir.push_back(gdir[k]);
      dev_gdir.push_back(dev.gdir[r * c.direction_dim + k]);
    }
  }
  CHECK(testing::max_scaled_error(dev_sigma, ref_sigma) < tol);
  CHECK(testing::max_scaled_error(dev_rgb, ref_rgb) < tol);
  // Per layer, so a wrong small layer is not hidden by a large one.
  for (std::size_t L = 0; L < ref.layers().size(); ++L) {
    const auto& l = ref.layers()[L];
    const std::size_t begin = l.w, end = l.b + l.out;
    INFO("layer " << net.layer_names()[L]);
    CHECK(testing::max_scaled_error(std::vector<float>(dev.grads.begin() + begin, dev.grads.begin() + end),
                                    std::vector<double>(grads.begin() + begin, grads.begin() + end)) < tol);
  }
  if (input_grads) {
    CHECK(testing::max_scaled_error(dev_gpos, ref_gpos) < tol);
    if (c.use_view_dirs) CHECK(testing::max_scaled_error(dev_gdir, ref_gdir) < tol);
  }
}

std::vector<std::size_t> all_rows(std::size_t n) {
  std::vector<std::size_t> r(n);
  for (std::size_t i = 0; i < n; ++i) r[i] = i;
  return r;
}

std::vector<std::size_t> sample_rows(std::size_t n, std::size_t count, std::uint32_t seed) {
  std::mt19937 pick(seed);
  std::vector<std::size_t> r = {0, n - 1};
  while (r.size() < count) r.push_back(pick() % n);
  std::sort(r.begin(), r.end());
  r.erase(std::unique(r.begin(), r.end()), r.end());
  return r;
}

// Error bound of the device (fp32, CLBlast) against the double reference, relative to the largest
// value of each tensor: 8 chained layers of ≤ 319-term fp32 inner products, whose random-sign rounding errors grow
// like √k·2^-24 (~1e-6 in practice), plus sigmoid's 6 ulp; parameter gradients sum ≤ 1000 rows on top. 2e-5 keeps
// 10x for another device's summation order and FMA without hiding a wrong term (a wrong gradient is off by O(1)).
// No tolerance covers a ReLU input within that rounding of 0 flipping sides (it changes one row's gradient by
// O(1)): the reference comparisons drop the gradient of such rows (away_from_kinks).
constexpr double kTolerance = 2e-5;

}  // namespace

TEST_CASE("MlpConfig validates, compares and round-trips through JSON", "[nn][mlp]") {
  MlpConfig c;
  CHECK_NOTHROW(c.validate());
  CHECK(MlpConfig::from_json(c.to_json()) == c);
  MlpConfig d = c;
  d.width = 128;
  d.skips = {2, 4};
  CHECK(c != d);
  CHECK(c.difference(d) == "width 256 vs 128; skips [4] vs [2,4]");
  MlpConfig bad = c;
  bad.skips = {7};
  CHECK_THROWS_WITH(bad.validate(), Catch::Contains("skip 7"));
  bad.skips = {4, 4};
  CHECK_THROWS_WITH(bad.validate(), Catch::Contains("twice"));
  bad = c;
  bad.depth = 0;
  CHECK_THROWS_AS(bad.validate(), Error);
  CHECK_THROWS_WITH(MlpConfig::from_json({{"widht", 3}}), Catch::Contains("unknown key 'widht'"));
  CHECK_THROWS_WITH(MlpConfig::from_json({{"width", "wide"}}), Catch::Contains("width"));
  const MlpConfig partial = MlpConfig::from_json({{"width", 64}, {"use_view_dirs", false}});
  CHECK(partial.width == 64);
  CHECK(partial.depth == 8);
  CHECK_FALSE(partial.use_view_dirs);
  // Without the view branch its settings do not matter.
  MlpConfig a = partial, b = partial;
  b.view_width = 7;
  CHECK(a == b);
}

TEST_CASE("the vanilla NeRF MLP has bmild/nerf's layout and parameter count", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  NerfMlp net(ctx, MlpConfig{}, 16, 1);
  // 63·256+256 + 4·(256·256+256) + (319·256+256) + 2·(256·256+256) + 257 + (256·256+256) + (283·128+128) + 387
  CHECK(net.parameter_count() == 595844);
  REQUIRE(net.layers().size() == 12);
  CHECK(net.layers()[5].input_widths() == std::vector<std::size_t>{63, 256});   // [gamma(x), h4]
  CHECK(net.layers()[10].input_widths() == std::vector<std::size_t>{256, 27});  // view: [feature, gamma(d)]
  CHECK(net.layer_names()[8] == "sigma");
  CHECK(net.flops_per_sample_forward() == 2.0 * (595844 - (8 * 256 + 1 + 256 + 128 + 3)));
  MlpConfig tiny;
  tiny.use_view_dirs = false;
  NerfMlp tiny_net(ctx, tiny, 16, 1);
  CHECK(tiny_net.parameter_count() == 595844 - 257 - 65792 - 36352 - 387 + 257 + (256 * 3 + 3));
  CHECK(testing::RefMlp(tiny).parameter_count() == tiny_net.parameter_count());
}

TEST_CASE("vanilla MLP forward and gradients match the reference at 1, 7 and 1000 rows", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  NerfMlp net(ctx, MlpConfig{}, 1000, 42);
  for (std::size_t n : {1, 7, 1000}) {
    INFO("rows " << n);
    const MlpInputs in =
        away_from_kinks(net, make_inputs(net.config(), n, all_rows(n), 500 + std::uint32_t(n)), all_rows(n));
    const MlpOutputs dev = run_device(net, in, n, true);
    check_against_reference(net, in, dev, all_rows(n), true, kTolerance);
  }
}

TEST_CASE("no-view-dirs MLP forward and gradients match the reference", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  MlpConfig c;
  c.use_view_dirs = false;
  c.depth = 6;
  c.skips = {1, 3};
  c.width = 128;
  c.position_dim = 60;
  NerfMlp net(ctx, c, 1000, 43);
  for (std::size_t n : {7, 1000}) {
    INFO("rows " << n);
    const MlpInputs in = away_from_kinks(net, make_inputs(c, n, all_rows(n), 600 + std::uint32_t(n)), all_rows(n));
    const MlpOutputs dev = run_device(net, in, n, true);
    check_against_reference(net, in, dev, all_rows(n), true, kTolerance);
  }
}

namespace {
// 4096 rays x 64 samples: forward on sampled rows; upstream gradients only on those rows, so the
// reference needs them alone while the device runs every GEMM at full size.
void check_big_batch(const MlpConfig& c) {
  Context& ctx = testing::test_context();
  const std::size_t n = testing::lane_size(4096 * 64, 1024);  // the simulator: every GEMM, smaller
  NerfMlp net(ctx, c, n, 44);
  const std::vector<std::size_t> rows = sample_rows(n, 40, 9);
  const MlpInputs in = away_from_kinks(net, make_inputs(c, n, rows, 700), rows);
  const MlpOutputs dev = run_device(net, in, n, true);
  check_against_reference(net, in, dev, rows, true, kTolerance);
  // Rows without upstream gradient get exactly zero input gradient (bit-exact: 0·x = 0 and sums of zeros are 0).
  for (std::size_t r = 1; r < n; r += 9973) {
    if (std::binary_search(rows.begin(), rows.end(), r)) continue;
    for (int k = 0; k < c.position_dim; ++k) REQUIRE(dev.gpos[r * c.position_dim + k] == 0.0f);
  }
}
}  // namespace

TEST_CASE("MLP with the vanilla topology at 4096x64 rows matches the reference on sampled rows", "[nn][mlp]") {
  // Width 64 keeps this at ~35 GFLOP for the 2-core CI machine; the full-width run is the hidden
  // test below ("[nn-slow]").
  MlpConfig c;
  c.width = 64;
  c.view_width = 32;
  check_big_batch(c);
}

TEST_CASE("vanilla MLP at 4096x64 rows matches the reference on sampled rows", "[.][nn-slow]") {
  check_big_batch(MlpConfig{});
}

TEST_CASE("forward_inference equals forward bit for bit, with or without training buffers", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  MlpConfig c;
  c.width = 64;
  c.view_width = 32;
  const std::size_t capacity = 300, n = 257;
  NerfMlp train(ctx, c, capacity, 5), infer(ctx, c, capacity, 5);
  const MlpInputs in = make_inputs(c, n, {}, 800);
  DeviceBuffer<float> pos(ctx, in.pos, "inf.pos"), dir(ctx, in.dir, "inf.dir");
  DeviceBuffer<float> s1(ctx, n, "inf.s1"), r1(ctx, 3 * n, "inf.r1"), s2(ctx, n, "inf.s2"), r2(ctx, 3 * n, "inf.r2");
  DeviceBuffer<float> s3(ctx, n, "inf.s3"), r3(ctx, 3 * n, "inf.r3");
  // Bit-exact on one device: both paths make the same Linear::forward calls (same GEMM shapes and leading
  // dimensions, same kernels) on the same values; only the buffers holding the activations differ.
  train.forward(pos, dir, n, s1, r1);
  train.forward_inference(pos, dir, n, s2, r2);
  infer.forward_inference(pos, dir, n, s3, r3);
  CHECK(s1.download() == s2.download());
  CHECK(r1.download() == r2.download());
  CHECK(s1.download() == s3.download());
  CHECK(r1.download() == r3.download());
  // Inference keeps 2 [capacity, width] buffers; training one per layer plus 2 gradient slots.
  CHECK(infer.activation_bytes() == 2 * capacity * 64 * sizeof(float));
  CHECK(infer.activation_bytes() < train.activation_bytes() / 3);
  // forward_inference invalidates the saved forward.
  CHECK_THROWS_WITH(train.backward(s1, r1, n), Catch::Contains("no saved forward"));
  CHECK_THROWS_WITH(train.forward(pos, dir, capacity + 1, s1, r1), Catch::Contains("capacity"));
}

TEST_CASE("gemm_shapes lists exactly the GEMMs forward and backward call", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  MlpConfig c;
  c.width = 32;
  c.view_width = 16;
  const std::size_t n = 33;
  NerfMlp net(ctx, c, n, 6);
  const MlpInputs in = make_inputs(c, n, all_rows(n), 900);
  DeviceBuffer<float> pos(ctx, in.pos, "gs.pos"), dir(ctx, in.dir, "gs.dir"), s(ctx, n, "gs.s"), r(ctx, 3 * n, "gs.r");
  std::vector<GemmShape> recorded;
  {
    GemmShapeRecorder recorder;
    net.forward(pos, dir, n, s, r);
    net.backward(s, r, n);
    recorded = recorder.shapes();
  }
  CHECK(recorded == net.gemm_shapes(n));
  // Forward, then dW / dX per layer: 2 + (shapes of [63|32] and [32|27] blocks) distinct ones at least.
  CHECK(net.gemm_shapes(n).size() >= 10);
}

TEST_CASE("MLP parameters download and upload bit-exactly, with a config check", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  MlpConfig c;
  c.width = 16;
  c.view_width = 8;
  NerfMlp a(ctx, c, 8, 10), b(ctx, c, 8, 11), same(ctx, c, 8, 10);
  // Bit-exact: host Philox initialisation and plain buffer copies, no arithmetic.
  const std::vector<float> pa = a.download_parameters();
  CHECK(pa == same.download_parameters());  // initialisation is a function of the seed alone
  CHECK(pa != b.download_parameters());
  std::vector<float> special = pa;
  special[0] = -0.0f;
  special[1] = 1e-42f;  // a denormal survives the round trip
  b.upload_parameters(c, special);
  const std::vector<float> back = b.download_parameters();
  CHECK(std::memcmp(back.data(), special.data(), special.size() * sizeof(float)) == 0);
  CHECK_THROWS_WITH(b.upload_parameters(std::vector<float>(3)), Catch::Contains("3 values"));
  MlpConfig other = c;
  other.width = 32;
  CHECK_THROWS_WITH(b.upload_parameters(other, special), Catch::Contains("width 32 vs 16"));
}

TEST_CASE("MLP backward is deterministic and accumulates exactly", "[nn][mlp]") {
  Context& ctx = testing::test_context();
  MlpConfig c;
  c.width = 64;
  c.view_width = 32;
  const std::size_t n = 1000;
  NerfMlp net(ctx, c, n, 12);
  const MlpInputs in = make_inputs(c, n, all_rows(n), 1000);
  DeviceBuffer<float> pos(ctx, in.pos, "det.pos"), dir(ctx, in.dir, "det.dir"), s(ctx, n, "det.s"),
      r(ctx, 3 * n, "det.r");
  DeviceBuffer<float> gs(ctx, in.gs, "det.gs"), gr(ctx, in.gr, "det.gr");
  net.forward(pos, dir, n, s, r);
  net.backward(gs, gr, n);
  const std::vector<float> first = net.gradients().download();
  // Bit-exact on one device: the same kernels in the same fixed order (no atomics) on the same data. Accumulating
  // repeats each sum bit for bit and adds it to an identical value; x + x = 2x is exact.
  net.forward(pos, dir, n, s, r);
  net.backward(gs, gr, n);
  CHECK(net.gradients().download() == first);
  net.backward(gs, gr, n, nullptr, nullptr, true);
  const std::vector<float> doubled = net.gradients().download();
  std::size_t bad = 0;
  for (std::size_t i = 0; i < first.size(); ++i) bad += doubled[i] != first[i] + first[i];
  CHECK(bad == 0);
  CHECK_THROWS_WITH(net.backward(gs, gr, n - 1), Catch::Contains("last forward had 1000"));
}
