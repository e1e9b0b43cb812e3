// NDC rays for forward-facing scenes (render/ndc.h states the map). In the average camera's frame a ray
// o + s d is moved to the near plane z = -n, then projected:
//   o' = (-a o_x / o_z, -b o_y / o_z, 1 + 2 n / o_z),  d' = (-a (d_x/d_z - o_x/o_z), -b (d_y/d_z - o_y/o_z), -2 n / o_z).
// d_z >= 0 (the ray never meets the near plane in front): o' = (0, 0, 1), d' = 0 (the point at infinity),
// so no division by zero and no NaN from a valid ray; NaN input stays NaN.
// Shapes: origins_in, directions_in, origins_out, directions_out [rays*3]; keys_in, keys_out [rays].

__kernel void rays_to_ndc(__global const float* origins_in, __global const float* directions_in,
                          __global const uint* keys_in, const uint rays, const float r0, const float r1, const float r2,
                          const float r3, const float r4, const float r5, const float r6, const float r7,
                          const float r8, const float cx, const float cy, const float cz, const float near,
                          const float scale_x, const float scale_y, __global float* origins_out,
                          __global float* directions_out, __global uint* keys_out) {
  const uint i = get_global_id(0);
  if (i >= rays) return;
  const float3 rel = (float3)(origins_in[3 * i] - cx, origins_in[3 * i + 1] - cy, origins_in[3 * i + 2] - cz);
  const float3 dw = (float3)(directions_in[3 * i], directions_in[3 * i + 1], directions_in[3 * i + 2]);
  // R^T v: the rows of R^T are R's columns (r0 r3 r6), (r1 r4 r7), (r2 r5 r8).
  float3 o = (float3)(r0 * rel.x + r3 * rel.y + r6 * rel.z, r1 * rel.x + r4 * rel.y + r7 * rel.z,
                      r2 * rel.x + r5 * rel.y + r8 * rel.z);
  const float3 d = (float3)(r0 * dw.x + r3 * dw.y + r6 * dw.z, r1 * dw.x + r4 * dw.y + r7 * dw.z,
                            r2 * dw.x + r5 * dw.y + r8 * dw.z);
  float3 o_ndc = (float3)(0.0f, 0.0f, 1.0f), d_ndc = (float3)(0.0f, 0.0f, 0.0f);
  if (d.z < 0.0f) {
    const float t = -(near + o.z) / d.z;
    o += t * d;  // now o.z = -near (to rounding)
    o_ndc = (float3)(-scale_x * o.x / o.z, -scale_y * o.y / o.z, 1.0f + 2.0f * near / o.z);
    d_ndc = (float3)(-scale_x * (d.x / d.z - o.x / o.z), -scale_y * (d.y / d.z - o.y / o.z), -2.0f * near / o.z);
  } else if (isnan(d.z)) {
    o_ndc = d_ndc = (float3)(NAN);
  }
  origins_out[3 * i] = o_ndc.x;
  origins_out[3 * i + 1] = o_ndc.y;
  origins_out[3 * i + 2] = o_ndc.z;
  directions_out[3 * i] = d_ndc.x;
  directions_out[3 * i + 1] = d_ndc.y;
  directions_out[3 * i + 2] = d_ndc.z;
  keys_out[i] = keys_in[i];
}
