// Camera rays of pinhole cameras (nerfcl_camera, OpenGL convention: x right, y up, looking down -z).
// Pixel (row, col) of camera c: d_cam = ((col + 0.5 - cx)/fx, -(row + 0.5 - cy)/fy, -1), d = R d_cam,
// o = camera origin. d is not normalised. Invalid pixels get NaN rays so the error is visible.

static inline void rays_write(__global float* origins, __global float* directions, const uint i, const float3 o,
                       const float3 d) {
  origins[3 * i + 0] = o.x;
  origins[3 * i + 1] = o.y;
  origins[3 * i + 2] = o.z;
  directions[3 * i + 0] = d.x;
  directions[3 * i + 1] = d.y;
  directions[3 * i + 2] = d.z;
}

// Ray of pixel (row, col) of camera cam; units: o in world units, d in world units per unit depth
// (t measured along the camera's -z axis).
static inline void rays_pixel(__global const nerfcl_camera* cam, const uint row, const uint col, float3* o, float3* d) {
  const float x = ((float)col + 0.5f - cam->cx) / cam->fx;
  const float y = -(((float)row + 0.5f - cam->cy) / cam->fy);
  const float z = -1.0f;
  __global const float* r = cam->rotation;
  *d = (float3)(r[0] * x + r[1] * y + r[2] * z, r[3] * x + r[4] * y + r[5] * z, r[6] * x + r[7] * y + r[8] * z);
  *o = (float3)(cam->origin[0], cam->origin[1], cam->origin[2]);
}

// rays_generate: ray i for global pixel id p = pixel_ids[i] = image*(W*H) + row*W + col, W and H those of
// cameras[0]. Shapes: cameras [n_cameras], pixel_ids [rays]; origins, directions [rays*3]; keys [rays] = p.
__kernel void rays_generate(__global const nerfcl_camera* cameras, const uint n_cameras, __global const uint* pixel_ids,
                            const uint rays, __global float* origins, __global float* directions, __global uint* keys) {
  const uint i = get_global_id(0);
  if (i >= rays) return;
  const uint p = pixel_ids[i];
  const uint width = (uint)max(cameras[0].width, 0);
  const uint height = (uint)max(cameras[0].height, 0);
  const uint per_image = width * height;
  keys[i] = p;
  if (per_image == 0 || p / per_image >= n_cameras) {
    rays_write(origins, directions, i, (float3)(NAN), (float3)(NAN));
    return;
  }
  const uint image = p / per_image, pixel = p % per_image;
  float3 o, d;
  rays_pixel(&cameras[image], pixel / width, pixel % width, &o, &d);
  rays_write(origins, directions, i, o, d);
}

// rays_generate_range: ray i for pixel first_pixel + i (row-major) of cameras[camera]; keys = camera*W*H +
// pixel. Shapes as rays_generate.
__kernel void rays_generate_range(__global const nerfcl_camera* cameras, const uint n_cameras, const uint camera,
                                  const uint first_pixel, const uint rays, __global float* origins,
                                  __global float* directions, __global uint* keys) {
  const uint i = get_global_id(0);
  if (i >= rays) return;
  const uint pixel = first_pixel + i;
  if (camera >= n_cameras) {
    keys[i] = pixel;
    rays_write(origins, directions, i, (float3)(NAN), (float3)(NAN));
    return;
  }
  __global const nerfcl_camera* cam = &cameras[camera];
  const uint width = (uint)max(cam->width, 0);
  const uint per_image = width * (uint)max(cam->height, 0);
  keys[i] = camera * per_image + pixel;
  if (pixel >= per_image || pixel < first_pixel) {  // second test: first_pixel + i wrapped around
    rays_write(origins, directions, i, (float3)(NAN), (float3)(NAN));
    return;
  }
  float3 o, d;
  rays_pixel(cam, pixel / width, pixel % width, &o, &d);
  rays_write(origins, directions, i, o, d);
}
