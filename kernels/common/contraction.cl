// The contraction of unbounded space for 360-degree captures (mip-NeRF 360, eq. 10), with the max-norm
// in place of the 2-norm so that all of space lands in the cube [-2, 2]^3 a grid covers exactly (the
// variant nerfacc and nerfstudio call the "inf" contraction). A world point x is first normalised,
// y = (x - centre) scale, so that the inner cube |y|_inf <= 1 (render/contraction.h says how the centre
// and scale are chosen) is kept as it is; beyond it
//   contract(y) = (2 - 1 / r) y / r,   r = |y|_inf,
// which is continuous at r = 1 (contract = y there, and equal to y to second order: (2r - 1) / r^2 =
// 1 - (r - 1)^2 / r^2), maps 1 < r < inf onto 1 < |contract(y)|_inf < 2, and infinity onto the cube's
// faces. Along a ray the contracted radius rho = 2 - 1 / r moves at d rho / dr = 1 / r^2, so a march whose
// step grows as r^2 crosses about the same contracted length per step everywhere (nerfcl_contracted_step).
// NaN in y gives NaN (r is NaN, the comparison fails, the product is NaN).

#ifndef NERFCL_CONTRACTION_CL
#define NERFCL_CONTRACTION_CL

// |y|_inf = max(|y_x|, |y_y|, |y_z|).
static inline float nerfcl_max_norm(const float y0, const float y1, const float y2) {
  return fmax(fabs(y0), fmax(fabs(y1), fabs(y2)));
}

// The factor f with contract(y) = f y: 1 for r <= 1, (2 - 1 / r) / r = (2 r - 1) / r^2 beyond.
static inline float nerfcl_contract_factor(const float r) { return r <= 1.0f ? 1.0f : (2.0f * r - 1.0f) / (r * r); }

// The normalised radius r a contracted radius rho came from: rho for rho <= 1, 1 / (2 - rho) for
// 1 < rho < 2; +inf for rho >= 2 (the cube's faces are infinity).
static inline float nerfcl_uncontract_radius(const float rho) {
  if (rho <= 1.0f) return rho;
  return rho < 2.0f ? 1.0f / (2.0f - rho) : INFINITY;
}

// The march's step at normalised radius r relative to its inner step: max(1, r^2) (see above).
static inline float nerfcl_contracted_step(const float r) { return r > 1.0f ? r * r : 1.0f; }

#endif
