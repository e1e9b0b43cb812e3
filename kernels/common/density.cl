// The density activation sigma = act(x) of a raw network output x, and its derivative, shared by the
// compositor, the march's visibility pass and the occupancy grid (one definition, so all three agree):
//   relu:     sigma = max(x, 0),                          sigma' = [x > 0]                  (the seed)
//   softplus: sigma = max(x, 0) + log1p(exp(-|x|)),       sigma' = sigmoid(x)               (never overflows)
//   exp:      sigma = exp(min(x, NERFCL_EXP_DENSITY_MAX)), sigma' = sigma for x < that bound, else 0
// exp is a truncated exponential after Instant-NGP's (which bounds only the gradient, exp(clamp(x, ., 15));
// here the forward value is bounded too, so the derivative above is exact and 0 past the bound): a density
// grows by a factor per unit of x, so opaque surfaces (sigma delta >> 1 for small steps delta) are a few
// units of x away instead of hundreds. The bound keeps sigma finite (e^15 = 3.3e6: at any step delta >= 1e-5 that is already an opacity of
// 1 - e^-33); min alone would turn NaN into the bound, so NaN is tested first and propagates in all three.

#ifndef NERFCL_DENSITY_CL
#define NERFCL_DENSITY_CL

#define NERFCL_ACTIVATION_RELU 0
#define NERFCL_ACTIVATION_SOFTPLUS 1
#define NERFCL_ACTIVATION_EXP 2
#define NERFCL_EXP_DENSITY_MAX 15.0f /* must equal kExpDensityMax on the host (render/composite.h) */

static inline float density_activation(const float x, const int activation) {
  if (activation == NERFCL_ACTIVATION_SOFTPLUS) return isnan(x) ? x : fmax(x, 0.0f) + log1p(exp(-fabs(x)));
  if (activation == NERFCL_ACTIVATION_EXP) return isnan(x) ? x : exp(fmin(x, NERFCL_EXP_DENSITY_MAX));
  return x < 0.0f ? 0.0f : x;
}

static inline float density_activation_derivative(const float x, const int activation) {
  if (activation == NERFCL_ACTIVATION_SOFTPLUS) {
    const float e = exp(-fabs(x));
    return x >= 0.0f ? 1.0f / (1.0f + e) : e / (1.0f + e);
  }
  if (activation == NERFCL_ACTIVATION_EXP) return x < NERFCL_EXP_DENSITY_MAX ? exp(x) : (isnan(x) ? x : 0.0f);
  return x > 0.0f ? 1.0f : 0.0f;
}

#endif
