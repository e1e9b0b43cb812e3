// random_uniform_fill: out[i] = uniform [0,1) from Philox keyed by (seed, stream; step, i, 0, 0),
// lane x. Used to fill buffers reproducibly and to prove host and device generators agree.
// Shapes: out float[n].
__kernel void random_uniform_fill(__global float* out, const uint n, const uint seed, const uint stream,
                                  const uint step_index) {
  const uint i = get_global_id(0);
  if (i >= n) return;
  const nerfcl_u32x4 r = nerfcl_random4(seed, stream, step_index, i, 0u, 0u);
  out[i] = nerfcl_uniform01(r.x);
}
