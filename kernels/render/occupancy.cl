// Occupancy grid updates (instant-ngp / nerfacc): pick the cells to probe, place one jittered probe
// point per cell, fold the network's density into a decayed running maximum, threshold it into
// occupied/empty bytes and derive the coarse level. Cell (ix, iy, iz) of an R^3 grid is ix + R (iy + R iz).

// Densities are the compositor's: sigma = density_activation(raw) (kernels/common/density.cl).

// occupancy_select: flags[c] = 1 when all_cells, or occupied[c], or U_c < fraction, with
// U_c = uniform01(word x of nerfcl_random4(seed, OCCUPANCY, step, c, 0, 0)); else 0. Shapes: [cells].
__kernel void occupancy_select(__global const uchar* occupied, const uint cells, const int all_cells, const float fraction,
                               const uint seed, const uint step_index, __global uint* flags) {
  const uint c = get_global_id(0);
  if (c >= cells) return;
  uint pick = all_cells || occupied[c] != 0;
  if (!pick) pick = nerfcl_uniform01(nerfcl_random4(seed, NERFCL_STREAM_OCCUPANCY, step_index, c, 0u, 0u).x) < fraction;
  flags[c] = pick;
}

// occupancy_compact: list[offsets[c]] = c for every c with flags[c] = 1 (offsets = exclusive scan of
// flags), so list holds the picked cells in increasing order. Shapes: flags, offsets [cells], list [picked].
__kernel void occupancy_compact(__global const uint* flags, __global const uint* offsets, const uint cells,
                                __global uint* list) {
  const uint c = get_global_id(0);
  if (c >= cells) return;
  if (flags[c]) list[offsets[c]] = c;
}

// Cell of probe j: first + j when identity (every cell is probed), else list[first + j].
static inline uint occupancy_probe_cell(__global const uint* list, const int identity, const uint first, const uint j) {
  return identity ? first + j : list[first + j];
}

// occupancy_probe_points: for probes j < n of cell c: points[3j + a] = lo_a + (i_a + U_a) size_a with
// (i_x, i_y, i_z) the cell's coordinates, size_a = (hi_a - lo_a) / R and U = uniform01 of words y, z, w of
// nerfcl_random4(seed, OCCUPANCY, step, c, 0, 0). Shapes: list [first + n] (unless identity), points [n*3].
__kernel void occupancy_probe_points(__global const uint* list, const int identity, const uint first, const uint n,
                                     const uint res, const float lo_x, const float lo_y, const float lo_z,
                                     const float hi_x, const float hi_y, const float hi_z, const uint seed,
                                     const uint step_index, __global float* points) {
  const uint j = get_global_id(0);
  if (j >= n) return;
  const uint c = occupancy_probe_cell(list, identity, first, j);
  const uint ix = c % res, iy = (c / res) % res, iz = c / (res * res);
  const nerfcl_u32x4 r = nerfcl_random4(seed, NERFCL_STREAM_OCCUPANCY, step_index, c, 0u, 0u);
  const float fres = (float)res;
  points[3 * j + 0] = lo_x + ((float)ix + nerfcl_uniform01(r.y)) * ((hi_x - lo_x) / fres);
  points[3 * j + 1] = lo_y + ((float)iy + nerfcl_uniform01(r.z)) * ((hi_y - lo_y) / fres);
  points[3 * j + 2] = lo_z + ((float)iz + nerfcl_uniform01(r.w)) * ((hi_z - lo_z) / fres);
}

// The weight of a cell's density: 1, or in a contracted grid (box = contracted space, see
// kernels/common/contraction.cl) the march's step there relative to its inner step,
// nerfcl_contracted_step(r) at the normalised radius r of the cell centre's contracted radius
// rho = max_a |centre_a|. Then density x weight is the density per inner step, and one threshold means the
// same opacity per marching step in every cell.
static inline float occupancy_weight(const uint c, const int contracted, const uint res, const float lo_x,
                                     const float lo_y, const float lo_z, const float hi_x, const float hi_y,
                                     const float hi_z) {
  if (!contracted) return 1.0f;
  const uint index[3] = {c % res, (c / res) % res, c / (res * res)};
  const float lo[3] = {lo_x, lo_y, lo_z}, hi[3] = {hi_x, hi_y, hi_z};
  float rho = 0.0f;
  for (int a = 0; a < 3; ++a) rho = fmax(rho, fabs(lo[a] + ((float)index[a] + 0.5f) * ((hi[a] - lo[a]) / (float)res)));
  return nerfcl_contracted_step(nerfcl_uncontract_radius(rho));
}

// occupancy_accumulate: density[c] = max(decay density[c], act(raw_sigma[j]) w_c) for the cell c of probe
// j < n, w_c = occupancy_weight (each cell appears at most once per update, so no two work-items share a
// cell). A NaN sigma leaves the cell at decay * old (the NaN shows in the loss, not in the grid). Shapes:
// raw_sigma [n], density [cells].
__kernel void occupancy_accumulate(__global const uint* list, const int identity, const uint first, const uint n,
                                   __global const float* raw_sigma, const int activation, const float decay,
                                   const int contracted, const uint res, const float lo_x, const float lo_y,
                                   const float lo_z, const float hi_x, const float hi_y, const float hi_z,
                                   __global float* density) {
  const uint j = get_global_id(0);
  if (j >= n) return;
  const uint c = occupancy_probe_cell(list, identity, first, j);
  const float sigma = density_activation(raw_sigma[j], activation) *
                      occupancy_weight(c, contracted, res, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z);
  const float kept = decay * density[c];
  density[c] = sigma > kept ? sigma : kept;
}

// occupancy_threshold: occupied[c] = 1 if seen[c] and (all_occupied or density[c] > sigma_threshold), else 0,
// where sigma_threshold = -ln(1 - opacity threshold) / step size (opacity 1 - exp(-sigma step) above
// threshold) and seen[c] = 0 marks a cell no training camera sees (render/grid_visibility.h). Shapes:
// density, seen, occupied [cells].
__kernel void occupancy_threshold(__global const float* density, const uint cells, const float sigma_threshold,
                                  const int all_occupied, __global const uchar* seen, __global uchar* occupied) {
  const uint c = get_global_id(0);
  if (c >= cells) return;
  occupied[c] = (seen[c] && (all_occupied || density[c] > sigma_threshold)) ? 1 : 0;
}

// occupancy_mean: mean[0] = (1/cells) sum_c density[c], by one work-group of NERFCL_MEAN_GROUP items
// (a power of two the host picks for the device; each sums a strided slice, then a tree in local memory):
// a fixed order, so the same on every run.
#ifndef NERFCL_MEAN_GROUP
#define NERFCL_MEAN_GROUP 64
#endif
__kernel __attribute__((reqd_work_group_size(NERFCL_MEAN_GROUP, 1, 1))) void occupancy_mean(
    __global const float* density, const uint cells, __global float* mean) {
  __local float partial[NERFCL_MEAN_GROUP];
  const uint lane = get_local_id(0);
  float sum = 0.0f;
  for (uint c = lane; c < cells; c += NERFCL_MEAN_GROUP) sum += density[c];
  partial[lane] = sum;
  barrier(CLK_LOCAL_MEM_FENCE);
  for (uint half_size = NERFCL_MEAN_GROUP / 2; half_size > 0; half_size >>= 1) {
    if (lane < half_size) partial[lane] += partial[lane + half_size];
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  if (lane == 0) mean[0] = cells > 0 ? partial[0] / (float)cells : 0.0f;  // guarded: no cells, mean 0
}

// occupancy_threshold_mean: as occupancy_threshold with the threshold min(sigma_threshold, mean[0]) (nerfacc:
// while the network is young its densities are all small, and the mean keeps the densest cells occupied).
__kernel void occupancy_threshold_mean(__global const float* density, const uint cells, const float sigma_threshold,
                                       const int all_occupied, __global const float* mean, __global const uchar* seen,
                                       __global uchar* occupied) {
  const uint c = get_global_id(0);
  if (c >= cells) return;
  const float threshold = min(sigma_threshold, mean[0]);
  occupied[c] = (seen[c] && (all_occupied || density[c] > threshold)) ? 1 : 0;
}

// occupancy_coarse: coarse[b] = 1 when any cell of block b = (bx, by, bz) is occupied, the block covering
// cells factor*b_a .. factor*b_a + factor - 1 (clipped to R) on each axis. Shapes: occupied [R^3],
// coarse [C^3] with C = ceil(R / factor).
__kernel void occupancy_coarse(__global const uchar* occupied, const uint res, const uint factor, const uint coarse_res,
                               __global uchar* coarse) {
  const uint b = get_global_id(0);
  if (b >= coarse_res * coarse_res * coarse_res) return;
  const uint bx = b % coarse_res, by = (b / coarse_res) % coarse_res, bz = b / (coarse_res * coarse_res);
  const uint x1 = min(res, factor * (bx + 1)), y1 = min(res, factor * (by + 1)), z1 = min(res, factor * (bz + 1));
  uchar any = 0;
  for (uint z = factor * bz; z < z1 && !any; ++z)
    for (uint y = factor * by; y < y1 && !any; ++y)
      for (uint x = factor * bx; x < x1; ++x)
        if (occupied[x + res * (y + res * z)]) {
          any = 1;
          break;
        }
  coarse[b] = any;
}
