/* Philox4x32-10 counter-based generator (Salmon et al., SC'11), shared verbatim by host C++ and
 * OpenCL C so that a random number depends only on (seed, stream, step, ray, sample), never on the
 * device or on how rays are batched. This file compiles as C++17 and as OpenCL C 1.2. */
#ifndef NERFCL_SHARED_PHILOX_H
#define NERFCL_SHARED_PHILOX_H

#ifdef __OPENCL_VERSION__
typedef uint nerfcl_uint;
#define NERFCL_FN inline
#define NERFCL_MULHI(a, b) mul_hi((a), (b))
#else
#include <cstdint>
typedef std::uint32_t nerfcl_uint;
#define NERFCL_FN inline
#define NERFCL_MULHI(a, b) ((nerfcl_uint)(((std::uint64_t)(a) * (std::uint64_t)(b)) >> 32))
#endif

/* Streams keep the purposes of random numbers independent: same (seed, step, ray, sample), different stream. */
#define NERFCL_STREAM_STRATIFIED 1u    /* per-bin jitter of stratified depths */
#define NERFCL_STREAM_IMPORTANCE 2u    /* uniform u of inverse-transform sampling */
#define NERFCL_STREAM_DENSITY_NOISE 3u /* Gaussian noise on raw density */
#define NERFCL_STREAM_RAY_SHUFFLE 4u   /* ray batch permutation */
#define NERFCL_STREAM_INIT 5u          /* network initialisation */
#define NERFCL_STREAM_OCCUPANCY 6u     /* occupancy-grid probe points */
#define NERFCL_STREAM_BACKGROUND 7u    /* random background colour of a training ray */
#define NERFCL_STREAM_PIXEL_JITTER 8u  /* sub-pixel position of a training ray */
#define NERFCL_STREAM_SUBPIXEL 9u      /* point in its sub-pixel cell of a supersampled training ray */

typedef struct {
  nerfcl_uint x, y, z, w;
} nerfcl_u32x4;

/* Ten Philox rounds: counter (c0..c3) under key (k0, k1); constants from the paper (M0, M1 multipliers,
 * W0, W1 Weyl key increments). */
NERFCL_FN nerfcl_u32x4 nerfcl_philox4x32_10(nerfcl_uint c0, nerfcl_uint c1, nerfcl_uint c2, nerfcl_uint c3,
                                            nerfcl_uint k0, nerfcl_uint k1) {
  const nerfcl_uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u, W0 = 0x9E3779B9u, W1 = 0xBB67AE85u;
  for (int round = 0; round < 10; ++round) {
    const nerfcl_uint hi0 = NERFCL_MULHI(M0, c0), lo0 = M0 * c0;
    const nerfcl_uint hi1 = NERFCL_MULHI(M1, c2), lo1 = M1 * c2;
    const nerfcl_uint n0 = hi1 ^ c1 ^ k0, n2 = hi0 ^ c3 ^ k1;
    c0 = n0;
    c1 = lo1;
    c2 = n2;
    c3 = lo0;
    k0 += W0;
    k1 += W1;
  }
  nerfcl_u32x4 out;
  out.x = c0;
  out.y = c1;
  out.z = c2;
  out.w = c3;
  return out;
}

/* Four random words for (seed, stream; step, ray, sample, lane): key = (seed, stream),
 * counter = (step, ray, sample, lane). */
NERFCL_FN nerfcl_u32x4 nerfcl_random4(nerfcl_uint seed, nerfcl_uint stream, nerfcl_uint step, nerfcl_uint ray,
                                      nerfcl_uint sample, nerfcl_uint lane) {
  return nerfcl_philox4x32_10(step, ray, sample, lane, seed, stream);
}

/* Uniform in [0, 1): the top 24 bits scaled by 2^-24, exact in float; never returns 1. */
NERFCL_FN float nerfcl_uniform01(nerfcl_uint bits) { return (float)(bits >> 8) * (1.0f / 16777216.0f); }

/* Uniform in (0, 1]: for logarithms (Box-Muller) that must never see 0. */
NERFCL_FN float nerfcl_uniform01_open0(nerfcl_uint bits) { return ((float)(bits >> 8) + 1.0f) * (1.0f / 16777216.0f); }

#endif /* NERFCL_SHARED_PHILOX_H */
