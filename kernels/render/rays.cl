// Camera rays of pinhole cameras with optional OpenCV distortion (nerfcl_camera, OpenGL convention: x right,
// y up, looking down -z). Pixel (row, col) of camera c: d_cam = ((col + 0.5 - cx)/fx, -(row + 0.5 - cy)/fy, -1)
// (undistorted first when c has distortion), d = R d_cam, o = camera origin. d is not normalised. Invalid pixels get NaN rays so the error is visible.

static inline void rays_write(__global float* origins, __global float* directions, const uint i, const float3 o,
                       const float3 d) {
  origins[3 * i + 0] = o.x;
  origins[3 * i + 1] = o.y;
  origins[3 * i + 2] = o.z;
  directions[3 * i + 0] = d.x;
  directions[3 * i + 1] = d.y;
  directions[3 * i + 2] = d.z;
}

// Undistorts the normalised point (x_d, y_d) (OpenCV axes, y down) in place: Newton's method on
//   x_d = x g + 2 p1 x y + p2 (r2 + 2 x^2),  y_d = y g + p1 (r2 + 2 y^2) + 2 p2 x y,  g = 1 + k1 r2 + k2 r2^2
// (conventions.h, with the Jacobian written out there) from (x, y) = (x_d, y_d). A fixed 10 steps
// (kLensNewtonSteps): the loaders refuse a lens unless, at every point of a lattice over the image, this
// iteration in double reaches a residual of 1e-9 within those 10 steps (validate_distortion), so float
// runs end at float rounding. A zero Jacobian determinant (never within the checked region) gives NaN,
// not a wrong ray.
static inline void rays_undistort(__global const nerfcl_camera* cam, float* x, float* y) {
  const float xd = *x, yd = *y;
  float u = xd, v = yd;
  for (int iteration = 0; iteration < 10; ++iteration) {
    const float r2 = u * u + v * v;
    const float g = 1.0f + r2 * (cam->k1 + cam->k2 * r2);
    const float ex = u * g + 2.0f * cam->p1 * u * v + cam->p2 * (r2 + 2.0f * u * u) - xd;
    const float ey = v * g + cam->p1 * (r2 + 2.0f * v * v) + 2.0f * cam->p2 * u * v - yd;
    const float dg = 2.0f * cam->k1 + 4.0f * cam->k2 * r2;  // g_x = dg u, g_y = dg v
    const float a = g + dg * u * u + 2.0f * cam->p1 * v + 6.0f * cam->p2 * u;
    const float b = dg * u * v + 2.0f * cam->p1 * u + 2.0f * cam->p2 * v;
    const float d = g + dg * v * v + 6.0f * cam->p1 * v + 2.0f * cam->p2 * u;
    const float det = a * d - b * b;  // the Jacobian is symmetric: its off-diagonal entries are equal
    u -= (d * ex - b * ey) / det;
    v -= (a * ey - b * ex) / det;
  }
  *x = u;
  *y = v;
}

// Ray through the image point (u, v) of camera cam, in pixels from the image's top-left corner (pixel
// (row, col) spans [col, col + 1) x [row, row + 1); its centre is (col + 0.5, row + 0.5)); units: o in
// world units, d in world units per unit depth (t measured along the camera's -z axis). A camera with all
// four distortion coefficients 0 takes the pinhole path unchanged.
static inline void rays_point(__global const nerfcl_camera* cam, const float u, const float v, float3* o, float3* d) {
  float x = (u - cam->cx) / cam->fx;
  float y_down = (v - cam->cy) / cam->fy;
  if (cam->k1 != 0.0f || cam->k2 != 0.0f || cam->p1 != 0.0f || cam->p2 != 0.0f) rays_undistort(cam, &x, &y_down);
  const float y = -y_down;
  const float z = -1.0f;
  __global const float* r = cam->rotation;
  *d = (float3)(r[0] * x + r[1] * y + r[2] * z, r[3] * x + r[4] * y + r[5] * z, r[6] * x + r[7] * y + r[8] * z);
  *o = (float3)(cam->origin[0], cam->origin[1], cam->origin[2]);
}

// Ray through the centre of pixel (row, col).
static inline void rays_pixel(__global const nerfcl_camera* cam, const uint row, const uint col, float3* o, float3* d) {
  rays_point(cam, (float)col + 0.5f, (float)row + 0.5f, o, d);
}

// Global pixel id p = image*(W*H) + row*W + col (W, H those of cameras[0]) into its image, row and column;
// 0 when p lies past the last image (or the cameras have no pixels).
static inline int rays_decode_pixel(__global const nerfcl_camera* cameras, const uint n_cameras, const uint p,
                                    uint* image, uint* row, uint* col) {
  const uint width = (uint)max(cameras[0].width, 0);
  const uint per_image = width * (uint)max(cameras[0].height, 0);
  if (per_image == 0 || p / per_image >= n_cameras) return 0;
  *image = p / per_image;
  *row = (p % per_image) / width;
  *col = (p % per_image) % width;
  return 1;
}

// rays_generate: ray i for global pixel id p = pixel_ids[i], through the pixel's centre (jitter = 0) or,
// with jitter = 1, through a uniformly random point of the pixel:
//   (u, v) = (col + j_x, row + j_y),  (j_x, j_y) = U[0, 1)^2 from Philox (seed, NERFCL_STREAM_PIXEL_JITTER,
//   step, first_ray + i, 0, 0): keyed by the ray's index in the step's global batch, as the random background
//   (seed, step_index and first_ray are unused without jitter).
// A pixel's stored colour is the mean over its footprint (the box filter of a render or a sensor's area), so
// rays spread over the footprint fit that mean, where centre rays alone leave the field between them
// unconstrained (Instant-NGP trains this way). A pixel id past the last image gives NaN origin and direction.
// Shapes: cameras [n_cameras], pixel_ids [rays]; origins, directions [rays*3]; keys [rays] = p.
__kernel void rays_generate(__global const nerfcl_camera* cameras, const uint n_cameras, __global const uint* pixel_ids,
                            const uint rays, const int jitter, const uint first_ray, const uint seed,
                            const uint step_index, __global float* origins, __global float* directions,
                            __global uint* keys) {
  const uint i = get_global_id(0);
  if (i >= rays) return;
  const uint p = pixel_ids[i];
  keys[i] = p;
  uint image, row, col;
  float3 o = (float3)(NAN), d = (float3)(NAN);
  if (rays_decode_pixel(cameras, n_cameras, p, &image, &row, &col)) {
    if (jitter) {
      const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_PIXEL_JITTER, step_index, first_ray + i, 0u, 0u);
      rays_point(&cameras[image], (float)col + nerfcl_uniform01(bits.x), (float)row + nerfcl_uniform01(bits.y), &o, &d);
    } else {
      rays_pixel(&cameras[image], row, col, &o, &d);
    }
  }
  rays_write(origins, directions, i, o, d);
}

// Ray through the point at offset (o_x, o_y) in [0, 1)^2 of sub-pixel cell i = (c_x, c_y) = (i mod s, i div s) of
// pixel (row, col), side s: (u, v) = (col + (c_x + o_x) / s, row + (c_y + o_y) / s).
static inline void rays_subpixel(__global const nerfcl_camera* cam, const uint row, const uint col, const uint side,
                                 const uint i, const float o_x, const float o_y, float3* o, float3* d) {
  const float inv_side = 1.0f / (float)side;
  rays_point(cam, (float)col + ((float)(i % side) + o_x) * inv_side, (float)row + ((float)(i / side) + o_y) * inv_side,
             o, d);
}

// rays_generate_subpixels: s x s rays per pixel (K = s^2), ray j = K q + i for pixel p = pixel_ids[q] and sub-pixel
// cell i = (c_x, c_y) = (i mod s, i div s), through a uniformly random point of that cell (stratified over the
// pixel's footprint) when jitter, else through the cell's centre as rendering does (rays_generate_range):
//   (u, v) = (col + (c_x + j_x) / s, row + (c_y + j_y) / s),  (j_x, j_y) = U[0, 1)^2 from Philox
//   (seed, NERFCL_STREAM_SUBPIXEL, step, first_pixel + q, i, 0), or (0.5, 0.5) without jitter: keyed by the
//   pixel's index in the step's global batch and the cell, so any batch split or rank draws the same rays.
// keys[j] = K p + i (distinct per ray: the march jitter of each sub-ray is its own; wraps modulo 2^32 past
// 2^32 / K pixels, which only correlates noise streams). A stored pixel is the mean over its footprint, and
// the pixel's colour is its K rays' mean (kernels/render/supersample.cl), so K rays fit that mean.
// Shapes: pixel_ids [pixels]; origins, directions [pixels*K*3]; keys [pixels*K]. NaN rays past the last image.
__kernel void rays_generate_subpixels(__global const nerfcl_camera* cameras, const uint n_cameras,
                                      __global const uint* pixel_ids, const uint pixels, const uint side,
                                      const uint first_pixel, const uint seed, const uint step_index,
                                      const int jitter, __global float* origins, __global float* directions,
                                      __global uint* keys) {
  const uint j = get_global_id(0);
  const uint per_pixel = side * side;
  if (j >= pixels * per_pixel) return;
  const uint q = j / per_pixel, i = j % per_pixel;
  const uint p = pixel_ids[q];
  keys[j] = p * per_pixel + i;
  uint image, row, col;
  float3 o = (float3)(NAN), d = (float3)(NAN);
  if (rays_decode_pixel(cameras, n_cameras, p, &image, &row, &col)) {
    const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_SUBPIXEL, step_index, first_pixel + q, i, 0u);
    const float j_x = jitter ? nerfcl_uniform01(bits.x) : 0.5f, j_y = jitter ? nerfcl_uniform01(bits.y) : 0.5f;
    rays_subpixel(&cameras[image], row, col, side, i, j_x, j_y, &o, &d);
  }
  rays_write(origins, directions, j, o, d);
}

// rays_generate_range: s x s rays per pixel (K = s^2; s = 1: one ray through the centre) for the contiguous
// pixels first_pixel + q (row-major) of cameras[camera]: ray j = K q + i through the centre of sub-pixel cell
// i = (i mod s, i div s): (u, v) = (col + (c_x + 0.5) / s, row + (c_y + 0.5) / s) (for s = 1 exactly the
// pixel centre, in the same float operations). keys = K (camera*W*H + pixel) + i. Rendering averages the K rays
// (subpixel_mean), the deterministic twin of rays_generate_subpixels. Shapes: origins, directions
// [pixels*K*3]; keys [pixels*K]. Pixels past W*H give NaN rays.
__kernel void rays_generate_range(__global const nerfcl_camera* cameras, const uint n_cameras, const uint camera,
                                  const uint first_pixel, const uint pixels, const uint side,
                                  __global float* origins, __global float* directions, __global uint* keys) {
  const uint j = get_global_id(0);
  const uint per_pixel = side * side;
  if (j >= pixels * per_pixel) return;
  const uint q = j / per_pixel, i = j % per_pixel;
  const uint pixel = first_pixel + q;
  if (camera >= n_cameras) {
    keys[j] = pixel * per_pixel + i;
    rays_write(origins, directions, j, (float3)(NAN), (float3)(NAN));
    return;
  }
  __global const nerfcl_camera* cam = &cameras[camera];
  const uint width = (uint)max(cam->width, 0);
  const uint per_image = width * (uint)max(cam->height, 0);
  keys[j] = (camera * per_image + pixel) * per_pixel + i;
  if (pixel >= per_image || pixel < first_pixel) {  // second test: first_pixel + q wrapped around
    rays_write(origins, directions, j, (float3)(NAN), (float3)(NAN));
    return;
  }
  float3 o, d;
  rays_subpixel(cam, pixel / width, pixel % width, side, i, 0.5f, 0.5f, &o, &d);
  rays_write(origins, directions, j, o, d);
}
