// Rendering whole views with a trained pipeline (in chunks of its capacity) and scoring them.
#pragma once

#include <functional>
#include <vector>

#include "nerfcl/distributed/communicator.h"
#include "nerfcl/train/pipeline.h"
#include "nerfcl/train/scene_device.h"

namespace nerfcl {

struct RenderedView {
  int width = 0, height = 0;
  std::vector<float> rgb;    // [H*W*3] composited colour (background included)
  std::vector<float> depth;  // [H*W] expected depth sum w t
  std::vector<float> acc;    // [H*W] opacity sum w
  double seconds = 0.0;      // wall time of the render, device work included
};

// Renders view `index` of cameras (all W x H), deterministically (no jitter, no noise). With stride s > 1 only
// the lattice of pixels (s·i + s/2, s·j + s/2) is rendered, each as it is in the whole view: a
// ceil(W / s) x ceil(H / s) image (pixel_lattice gives the same pixels of a stored image).
RenderedView render_view(Context& ctx, NerfPipeline& pipeline, const DeviceBuffer<nerfcl_camera>& cameras,
                         cl_uint index, int width, int height, int stride = 1);

// The lattice render_view renders at stride s, taken from a W x H image of `channels` values per pixel.
std::vector<float> pixel_lattice(const std::vector<float>& image, int width, int height, int channels, int stride);
// The smallest stride whose lattice of a W x H view holds at most max_pixels pixels (1 when max_pixels <= 0
// or the whole view fits): a fixed subset of a large view that costs a bounded render.
int lattice_stride(int width, int height, std::size_t max_pixels);

struct ViewScore {
  int index = 0;
  std::string name;
  double psnr = 0.0, ssim = 0.0, seconds = 0.0;
};

// Renders views [0, count) of split and scores them against their images (count <= 0: all), calling
// on_view after each. Stops early, returning the views scored so far, once a stop signal has been
// requested (util/stop_signals.h; checked before each view, so a Ctrl-C waits for one view at most).
std::vector<ViewScore> evaluate_views(Context& ctx, NerfPipeline& pipeline, const std::vector<View>& views,
                                      const DeviceSplit& split, int count, bool with_ssim,
                                      std::vector<RenderedView>* renders = nullptr,
                                      const std::function<void(const ViewScore&)>& on_view = {});

// evaluate_views shared by the ranks of comm: rank r renders views r, r + N, r + 2N, ... of the first
// count, and every rank returns every scored view's score, in view order. renders gets this rank's own
// renders (rank 0 holds view 0's); on_view is called for this rank's views. stop_signal is any rank's
// stop signal (views a stopped rank did not reach are missing from scores); one process: evaluate_views.
struct SharedScores {
  std::vector<ViewScore> scores;
  int stop_signal = 0;
};
// stride > 1 renders and scores each view's pixel lattice alone (render_view).
SharedScores evaluate_views_across(Communicator& comm, Context& ctx, NerfPipeline& pipeline,
                                   const std::vector<View>& views, const DeviceSplit& split, int count, bool with_ssim,
                                   std::vector<RenderedView>* renders = nullptr,
                                   const std::function<void(const ViewScore&)>& on_view = {}, int stride = 1);

// Mean PSNR of scores (identical images count as +inf only if all are).
double mean_psnr(const std::vector<ViewScore>& scores);

}  // namespace nerfcl
