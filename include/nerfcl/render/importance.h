// Hierarchical (importance) sampling of the seed: inverse-transform samples from the coarse
// weights, merged with the coarse depths into one sorted list per ray.
#pragma once

#include <cstddef>

#include "nerfcl/render/samplers.h"

namespace nerfcl {

// Padding added to every inner coarse weight before normalising (the seed's 1e-5).
constexpr float kImportanceWeightPadding = 1e-5f;
// CDF steps below this are treated as width 1 in the interpolation (the seed's guard).
constexpr float kImportanceMinCdfStep = 1e-5f;

// The seed's sample_pdf + merge, dense layouts: for each ray, bins = midpoints of coarse_t (nc-1 edges),
// pdf over the nc-2 inner weights coarse_weights[1..nc-2] + 1e-5, u_k = (k + U_k)/nf with U_k from
// (seed, NERFCL_STREAM_IMPORTANCE, step, keys[r], k, 0) or linspace(0, 1, nf) when deterministic,
// fine depths by inverse transform with linear interpolation, then merged_t[r*(nc+nf) ..] = the sorted
// union of the nc coarse and nf fine depths. Shapes: coarse_t, coarse_weights [R*nc]; merged_t
// [R*(nc+nf)]. Requires nc >= 3, nf >= 1, coarse_t sorted per ray. No gradient flows through depths.
void samples_importance(Context& context, const RayBuffers& rays_in, std::size_t rays,
                        const DeviceBuffer<float>& coarse_t, const DeviceBuffer<float>& coarse_weights,
                        std::size_t n_coarse, std::size_t n_fine, bool deterministic, RandomKey key,
                        DeviceBuffer<float>& merged_t);

}  // namespace nerfcl
