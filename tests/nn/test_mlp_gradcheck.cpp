// Central finite differences in double through the host reference MLP (width 16, same topology as
// the vanilla model: skip + view branch, and the no-view-dirs variant): reference gradients vs FD
// for every parameter and input, and device gradients vs reference gradients.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/nn/mlp.h"
#include "nn_reference.h"
#include "support/test_context.h"

using namespace nerfcl;

namespace {

struct Problem {
  std::size_t n = 3;
  std::vector<double> pos, dir, gs, gr;
};

// L = Σ_r gs_r·sigma_r + Σ_r gr_r·rgb_r: its gradient is the backward of (gs, gr). pattern gets the
// ReLU sign pattern of every row.
double loss(const testing::RefMlp& ref, const MlpConfig& c, const std::vector<double>& p, const Problem& q,
            std::vector<char>& pattern) {
  double total = 0.0;
  pattern.clear();
  for (std::size_t r = 0; r < q.n; ++r) {
    double sigma = 0, rgb[3];
    ref.row(p, &q.pos[r * c.position_dim], &q.dir[r * c.direction_dim], sigma, rgb, 0, nullptr, nullptr, nullptr,
            nullptr, &pattern);
    total += q.gs[r] * sigma;
    for (int k = 0; k < 3; ++k) total += q.gr[3 * r + k] * rgb[k];
  }
  return total;
}

// max |a - b| / max |a| over a range.
double rel_error(const std::vector<double>& a, const std::vector<double>& b, std::size_t begin, std::size_t end) {
  double scale = 1e-300, worst = 0.0;
  for (std::size_t i = begin; i < end; ++i) scale = std::max(scale, std::fabs(a[i]));
  for (std::size_t i = begin; i < end; ++i) {
    const double e = std::fabs(a[i] - b[i]);
    if (!(e == e)) return INFINITY;
    worst = std::max(worst, e);
  }
  return worst / scale;
}

void gradcheck(const MlpConfig& c, std::uint32_t seed) {
  Context& ctx = testing::test_context();
  Problem q;
  auto randoms = [&](std::size_t count, float lo, float hi, std::uint32_t s) {
    return testing::to_double(testing::random_floats(count, lo, hi, s));
  };
  q.pos = randoms(q.n * c.position_dim, -1, 1, seed);
  q.dir = randoms(q.n * c.direction_dim, -1, 1, seed + 1);
  q.gs = randoms(q.n, -1, 1, seed + 2);
  q.gr = randoms(3 * q.n, -1, 1, seed + 3);

  NerfMlp net(ctx, c, q.n, seed);
  const testing::RefMlp ref(c);
  REQUIRE(ref.parameter_count() == net.parameter_count());
  std::vector<double> p = testing::to_double(net.download_parameters());

  // Reference analytic gradients.
  std::vector<double> grads(p.size(), 0.0), gpos(q.pos.size()), gdir(q.dir.size());
  for (std::size_t r = 0; r < q.n; ++r) {
    double sigma = 0, rgb[3];
    ref.row(p, &q.pos[r * c.position_dim], &q.dir[r * c.direction_dim], sigma, rgb, q.gs[r], &q.gr[3 * r], &grads,
            &gpos[r * c.position_dim], &gdir[r * c.direction_dim]);
  }

  // Central differences, all in double on the host (the same on every device). Round-off ~ 1e-16·|L|/h = 1e-12
  // must stay small against the smallest layer's gradients (~5e-5 in trunk0 of this deep, narrow net): 2e-8;
  // truncation h²·L'''/6 is negligible (L is piecewise linear in a weight but for the sigmoid: L''' ~ σ'''·(∂z/∂θ)³).
  // h = 1e-4 gives ~3e-8 relative error, so 1e-6 keeps 30x. A step whose ReLU sign pattern differs from
  // the unperturbed one crossed a kink, where FD is wrong by construction: such entries take the
  // analytic value and are counted (a handful at most; ≤ 1 % is allowed).
  const double h = 1e-4;
  std::vector<char> base_pattern, up_pattern, down_pattern;
  loss(ref, c, p, q, base_pattern);
  std::size_t kinks = 0;
  auto central = [&](double& x, double analytic) {
    const double keep = x;
    x = keep + h;
    const double up = loss(ref, c, p, q, up_pattern);
    x = keep - h;
    const double down = loss(ref, c, p, q, down_pattern);
    x = keep;
    if (up_pattern != base_pattern || down_pattern != base_pattern) {
      ++kinks;
      return analytic;
    }
    return (up - down) / (2 * h);
  };
  std::vector<double> fd(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) fd[i] = central(p[i], grads[i]);
  for (std::size_t L = 0; L < ref.layers().size(); ++L) {
    const auto& l = ref.layers()[L];
    INFO("layer " << net.layer_names()[L]);
    CHECK(rel_error(grads, fd, l.w, l.b + l.out) < 1e-6);
  }
  auto input_fd = [&](std::vector<double>& x, const std::vector<double>& analytic) {
    std::vector<double> out(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) out[i] = central(x[i], analytic[i]);
    return out;
  };
  const std::vector<double> fd_pos = input_fd(q.pos, gpos);
  CHECK(rel_error(gpos, fd_pos, 0, gpos.size()) < 1e-6);
  if (c.use_view_dirs) {
    const std::vector<double> fd_dir = input_fd(q.dir, gdir);
    CHECK(rel_error(gdir, fd_dir, 0, gdir.size()) < 1e-6);
  }
  INFO("finite differences that crossed a ReLU kink: " << kinks << " of " << p.size() + q.pos.size() + q.dir.size());
  CHECK(kinks <= (p.size() + q.pos.size() + q.dir.size()) / 100);

  // Device gradients vs reference gradients (fp32 vs double, the bound of test_mlp.cpp; with 3 rows and width 16
  // the sums are short, so errors are ~1e-7 of each tensor's largest value and 2e-5 keeps a wide margin).
  std::vector<float> pf(p.begin(), p.end());
  net.upload_parameters(pf);
  auto to_float = [](const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); };
  DeviceBuffer<float> pos(ctx, to_float(q.pos), "gc.pos"), dir(ctx, to_float(q.dir), "gc.dir");
  DeviceBuffer<float> sigma(ctx, q.n, "gc.sigma"), rgb(ctx, 3 * q.n, "gc.rgb");
  DeviceBuffer<float> gs(ctx, to_float(q.gs), "gc.gs"), gr(ctx, to_float(q.gr), "gc.gr");
  DeviceBuffer<float> dpos(ctx, q.pos.size(), "gc.dpos"), ddir(ctx, q.dir.size(), "gc.ddir");
  net.forward(pos, dir, q.n, sigma, rgb);
  net.backward(gs, gr, q.n, &dpos, &ddir);
  const std::vector<double> dev = testing::to_double(net.gradients().download());
  // The reference used double parameters; the device float ones: re-run the reference on those.
  std::vector<double> grads_f(p.size(), 0.0), gpos_f(q.pos.size()), gdir_f(q.dir.size());
  const std::vector<double> pd(pf.begin(), pf.end());
  const std::vector<double> posf = testing::to_double(to_float(q.pos)), dirf = testing::to_double(to_float(q.dir));
  for (std::size_t r = 0; r < q.n; ++r) {
    double s = 0, col[3];
    const std::vector<double> gsf = testing::to_double(to_float(q.gs)), grf = testing::to_double(to_float(q.gr));
    ref.row(pd, &posf[r * c.position_dim], &dirf[r * c.direction_dim], s, col, gsf[r], &grf[3 * r], &grads_f,
            &gpos_f[r * c.position_dim], &gdir_f[r * c.direction_dim]);
  }
  for (std::size_t L = 0; L < ref.layers().size(); ++L) {
    const auto& l = ref.layers()[L];
    INFO("device layer " << net.layer_names()[L]);
    CHECK(rel_error(grads_f, dev, l.w, l.b + l.out) < 2e-5);
  }
  CHECK(rel_error(gpos_f, testing::to_double(dpos.download()), 0, gpos_f.size()) < 2e-5);
  if (c.use_view_dirs) CHECK(rel_error(gdir_f, testing::to_double(ddir.download()), 0, gdir_f.size()) < 2e-5);
}

}  // namespace

TEST_CASE("finite differences confirm the MLP gradients with skip and view branch", "[nn][gradcheck]") {
  MlpConfig c;
  c.width = 16;
  c.view_width = 8;
  gradcheck(c, 77);
}

TEST_CASE("finite differences confirm the MLP gradients without view dirs", "[nn][gradcheck]") {
  MlpConfig c;
  c.width = 16;
  c.depth = 4;
  c.skips = {1};
  c.use_view_dirs = false;
  c.position_dim = 21;
  gradcheck(c, 88);
}
