// Double-precision host references for the nn tests, written from the formulas (not from the
// kernels): activations with derivatives taken from the pre-activation z, and the NeRF MLP of
// include/nerfcl/nn/mlp.h evaluated one row at a time with explicit concatenation vectors.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "nerfcl/nn/activation.h"
#include "nerfcl/nn/mlp.h"

namespace nerfcl::testing {

inline double ref_activate(Activation a, double z) {
  switch (a) {
    case Activation::ReLU:
      return z > 0 ? z : (std::isnan(z) ? z : 0.0);
    case Activation::Sigmoid:
      return 1.0 / (1.0 + std::exp(-z));
    case Activation::Softplus:
      return z > 30 ? z + std::log1p(std::exp(-z)) : std::log1p(std::exp(z));
    default:
      return z;
  }
}

// d act / dz evaluated at z.
inline double ref_derivative(Activation a, double z) {
  switch (a) {
    case Activation::ReLU:
      return z > 0 ? 1.0 : 0.0;
    case Activation::Sigmoid: {
      const double s = 1.0 / (1.0 + std::exp(-z));
      return s * (1.0 - s);
    }
    case Activation::Softplus:
      return 1.0 / (1.0 + std::exp(-z));
    default:
      return 1.0;
  }
}

// Worst normalised error of device values against a double reference: max_i |d_i - r_i| / scale,
// scale = max(max_i |r_i|, floor). NaN in the device values gives +inf (never passes).
inline double max_scaled_error(const std::vector<float>& device, const std::vector<double>& ref, double floor = 1e-30) {
  double scale = floor;
  for (double r : ref) scale = std::max(scale, std::fabs(r));
  double worst = 0.0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const double e = std::fabs(double(device[i]) - ref[i]) / scale;
    if (!(e == e)) return std::numeric_limits<double>::infinity();
    worst = std::max(worst, e);
  }
  return worst;
}

// The NeRF MLP in double, from the layout documented in mlp.h.
class RefMlp {
 public:
  struct Layer {
    int in = 0, out = 0;
    Activation act = Activation::None;
    std::size_t w = 0, b = 0;  // offsets of W [out, in] and b [out]
  };

  explicit RefMlp(const MlpConfig& c) : c_(c), skips_(c.skips.begin(), c.skips.end()) {
    std::size_t offset = 0;
    auto add = [&](int in, int out, Activation act) {
      Layer l{in, out, act, offset, offset + std::size_t(in) * out};
      offset += std::size_t(in + 1) * out;
      layers_.push_back(l);
    };
    for (int i = 0; i < c.depth; ++i) {
      const int in = i == 0 ? c.position_dim : (skips_.count(i - 1) ? c.position_dim + c.width : c.width);
      add(in, c.width, Activation::ReLU);
    }
    add(c.width, 1, Activation::None);  // sigma
    if (c.use_view_dirs) {
      add(c.width, c.width, Activation::None);                         // feature
      add(c.width + c.direction_dim, c.view_width, Activation::ReLU);  // view: [feature, gamma(d)]
      add(c.view_width, 3, Activation::Sigmoid);                       // rgb
    } else {
      add(c.width, 3, Activation::Sigmoid);
    }
    count_ = offset;
  }

  std::size_t parameter_count() const { return count_; }
  const std::vector<Layer>& layers() const { return layers_; }

  // One row: pos [position_dim], dir [direction_dim]; outputs sigma and rgb[3]. When grads is not
  // null, also back-propagates dL/dsigma = gs and dL/drgb = gr, adding dL/dθ into grads and writing
  // dL/dpos, dL/ddir (if given). relu_pattern (if given) gets z > 0 of every ReLU unit appended, so
  // finite differences can tell when a step crossed a kink; relu_inputs (if given) gets every ReLU's z.
  void row(const std::vector<double>& p, const double* pos, const double* dir, double& sigma, double rgb[3],
           double gs = 0, const double* gr = nullptr, std::vector<double>* grads = nullptr, double* gpos = nullptr,
           double* gdir = nullptr, std::vector<char>* relu_pattern = nullptr,
           std::vector<double>* relu_inputs = nullptr) const {
    const int depth = c_.depth;
    // Forward, keeping each layer's input vector and pre-activation.
    std::vector<std::vector<double>> inputs(layers_.size()), z(layers_.size());
    auto apply = [&](std::size_t li, const std::vector<double>& x) {
      const Layer& l = layers_[li];
      inputs[li] = x;
      z[li].assign(l.out, 0.0);
      std::vector<double> y(l.out);
      for (int o = 0; o < l.out; ++o) {
        double s = p[l.b + o];
        for (int i = 0; i < l.in; ++i) s += p[l.w + std::size_t(o) * l.in + i] * x[i];
        z[li][o] = s;
        y[o] = ref_activate(l.act, s);
        if (relu_pattern && l.act == Activation::ReLU) relu_pattern->push_back(s > 0);
        if (relu_inputs && l.act == Activation::ReLU) relu_inputs->push_back(s);
      }
      return y;
    };
    std::vector<double> h(pos, pos + c_.position_dim);
    for (int i = 0; i < depth; ++i) {
      h = apply(i, h);
      if (skips_.count(i)) {
        std::vector<double> cat(pos, pos + c_.position_dim);
        cat.insert(cat.end(), h.begin(), h.end());
        h = cat;
      }
    }
    const std::size_t sigma_layer = depth;
    sigma = apply(sigma_layer, h)[0];
    std::vector<double> out;
    if (c_.use_view_dirs) {
      std::vector<double> feature = apply(depth + 1, h);
      feature.insert(feature.end(), dir, dir + c_.direction_dim);
      out = apply(depth + 3, apply(depth + 2, feature));
    } else {
      out = apply(depth + 1, h);
    }
    for (int k = 0; k < 3; ++k) rgb[k] = out[k];
    if (!grads) return;

    // Backward: dy of a layer -> dz -> (dW, db, dx).
    auto back = [&](std::size_t li, const std::vector<double>& dy) {
      const Layer& l = layers_[li];
      std::vector<double> dx(l.in, 0.0);
      for (int o = 0; o < l.out; ++o) {
        const double dz = dy[o] * ref_derivative(l.act, z[li][o]);
        (*grads)[l.b + o] += dz;
        for (int i = 0; i < l.in; ++i) {
          (*grads)[l.w + std::size_t(o) * l.in + i] += dz * inputs[li][i];
          dx[i] += dz * p[l.w + std::size_t(o) * l.in + i];
        }
      }
      return dx;
    };
    std::vector<double> dh(c_.width, 0.0);  // dL/d(trunk output)
    std::vector<double> dpos(c_.position_dim, 0.0);
    if (c_.use_view_dirs) {
      const std::vector<double> dview = back(depth + 3, std::vector<double>(gr, gr + 3));
      const std::vector<double> dcat = back(depth + 2, dview);
      if (gdir)
        for (int k = 0; k < c_.direction_dim; ++k) gdir[k] = dcat[c_.width + k];
      const std::vector<double> dfeat(dcat.begin(), dcat.begin() + c_.width);
      const std::vector<double> d = back(depth + 1, dfeat);
      for (int k = 0; k < c_.width; ++k) dh[k] += d[k];
    } else {
      const std::vector<double> d = back(depth + 1, std::vector<double>(gr, gr + 3));
      for (int k = 0; k < c_.width; ++k) dh[k] += d[k];
    }
    {
      const std::vector<double> d = back(sigma_layer, std::vector<double>{gs});
      for (int k = 0; k < c_.width; ++k) dh[k] += d[k];
    }
    // Trunk, last to first: dh is dL/dy of layer i; a layer after a skip gets [dpos part, dh part].
    for (int i = depth - 1; i >= 0; --i) {
      const std::vector<double> dx = back(i, dh);
      if (i == 0) {
        for (int k = 0; k < c_.position_dim; ++k) dpos[k] += dx[k];
      } else if (skips_.count(i - 1)) {
        for (int k = 0; k < c_.position_dim; ++k) dpos[k] += dx[k];
        dh.assign(dx.begin() + c_.position_dim, dx.end());
      } else {
        dh = dx;
      }
    }
    if (gpos)
      for (int k = 0; k < c_.position_dim; ++k) gpos[k] = dpos[k];
  }

 private:
  MlpConfig c_;
  std::set<int> skips_;
  std::vector<Layer> layers_;
  std::size_t count_ = 0;
};

inline std::vector<double> to_double(const std::vector<float>& v) { return std::vector<double>(v.begin(), v.end()); }

}  // namespace nerfcl::testing
