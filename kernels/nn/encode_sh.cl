// Real spherical harmonics Y_l^m(d), l < degree (<= 4), of unit directions d = (x, y, z): the
// direction encoding of Instant-NGP. Orthonormal on the sphere, Condon-Shortley phase, column
// l² + l + m. Constants are √((2l+1)/4π · (l-|m|)!/(l+|m|)!) times √2 for m != 0 and the
// polynomial factors of P_l^|m| and cos/sin(|m|φ) (checked against the associated-Legendre
// construction in tests/nn/test_encode_sh.cpp):
//   l = 0: 1/(2√π)
//   l = 1: -c1 y, c1 z, -c1 x                             c1 = √(3/4π)
//   l = 2: c2 xy, -c2 yz, 3c4 z² - c4, -c2 xz, c2/2 (x² - y²)
//                                                        c2 = 3√(5/12π), c4 = √(5/4π)/2
//   l = 3: c6 y(y² - 3x²), 2c10 xyz, c8 y(1 - 5z²), c9 z(5z² - 3), c8 x(1 - 5z²), c10 z(x² - y²),
//          c6 x(3y² - x²)                                 c6 = 15√(7/1440π), c8 = 1.5√(7/24π),
//                                                        c9 = √(7/4π)/2, c10 = 15√(7/240π)
// One work-item per direction. Shapes: dirs [n*3], out [≥ (n-1)*ld + col + degree²]. Unitless.
__kernel void encode_sh(__global const float* dirs, const uint n, const uint degree, __global float* out,
                        const uint ld, const uint col) {
  const uint i = get_global_id(0);
  if (i >= n) return;
  const float x = dirs[3 * i], y = dirs[3 * i + 1], z = dirs[3 * i + 2];
  __global float* o = out + i * ld + col;
  o[0] = 0.28209479177387814f;
  if (degree <= 1u) return;
  o[1] = -0.48860251190291992f * y;
  o[2] = 0.48860251190291992f * z;
  o[3] = -0.48860251190291992f * x;
  if (degree <= 2u) return;
  const float xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
  o[4] = 1.0925484305920792f * xy;
  o[5] = -1.0925484305920792f * yz;
  o[6] = 0.94617469575756008f * zz - 0.31539156525252005f;
  o[7] = -1.0925484305920792f * xz;
  o[8] = 0.54627421529603959f * (xx - yy);
  if (degree <= 3u) return;
  o[9] = 0.59004358992664352f * y * (yy - 3.0f * xx);
  o[10] = 2.8906114426405543f * xy * z;
  o[11] = 0.45704579946446572f * y * (1.0f - 5.0f * zz);
  o[12] = 0.37317633259011540f * z * (5.0f * zz - 3.0f);
  o[13] = 0.45704579946446572f * x * (1.0f - 5.0f * zz);
  o[14] = 1.4453057213202771f * z * (xx - yy);
  o[15] = 0.59004358992664352f * x * (3.0f * yy - xx);
}
