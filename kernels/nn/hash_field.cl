// Glue kernels of the hash-grid field (include/nerfcl/nn/hash_field.h): the scene-box mapping into
// the unit cube with its inside mask, the raw density taken from the density MLP's output 0, and
// that output's gradient. mask = 1 inside the box, 0 outside, NaN for a point with a NaN coordinate
// (so NaNs reach the trainer instead of being hidden as "outside").

// hash_field_normalize: unit[3i + a] = clamp((p[3i + a] - lo_a) · inv_extent_a, 0, 1) and
//   mask[i] = all_a (0 <= (p - lo)·inv <= 1) (NaN if any coordinate is NaN).
// Shapes: points, unit [n*3] (world units -> unitless), mask [n].
__kernel void hash_field_normalize(__global const float* points, const uint n, const float lo_x, const float lo_y,
                                   const float lo_z, const float inv_x, const float inv_y, const float inv_z,
                                   __global float* unit, __global float* mask) {
  const uint i = get_global_id(0);
  if (i >= n) return;
  const float u[3] = {(points[3 * i] - lo_x) * inv_x, (points[3 * i + 1] - lo_y) * inv_y,
                      (points[3 * i + 2] - lo_z) * inv_z};
  int inside = 1, has_nan = 0;
  for (int a = 0; a < 3; ++a) {
    has_nan |= isnan(u[a]);
    inside &= u[a] >= 0.0f && u[a] <= 1.0f;
    unit[3 * i + a] = fmin(fmax(u[a], 0.0f), 1.0f);
  }
  mask[i] = has_nan ? NAN : (inside ? 1.0f : 0.0f);
}

// hash_field_raw_sigma: raw_sigma[i] = mask[i] == 0 ? outside : mask[i] · density[i·ld] (i < n).
// Shapes: density [n*ld] (column 0 read), mask, raw_sigma [n].
__kernel void hash_field_raw_sigma(__global const float* density, const uint ld, __global const float* mask,
                                   const float outside, const uint n, __global float* raw_sigma) {
  const uint i = get_global_id(0);
  if (i >= n) return;
  const float m = mask[i];
  raw_sigma[i] = m == 0.0f ? outside : m * density[i * ld];
}

// hash_field_density_grad: grad_density[i·ld] += mask[i] == 0 ? 0 : mask[i] · grad_raw_sigma[i],
// the derivative of hash_field_raw_sigma added to what the colour MLP sent back (i < n).
__kernel void hash_field_density_grad(__global const float* grad_raw_sigma, __global const float* mask, const uint n,
                                      __global float* grad_density, const uint ld) {
  const uint i = get_global_id(0);
  if (i >= n) return;
  const float m = mask[i];
  if (m != 0.0f) grad_density[i * ld] += m * grad_raw_sigma[i];
}
