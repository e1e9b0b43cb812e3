// Full-view rendering in chunks, and per-view PSNR / SSIM.
#include "nerfcl/train/evaluate.h"

#include <chrono>
#include <cmath>

#include "nerfcl/train/image_metrics.h"
#include "nerfcl/util/stop_signals.h"

namespace nerfcl {

namespace {
int lattice_side(int size, int stride) { return (size + stride - 1) / stride; }
}  // namespace

std::vector<float> pixel_lattice(const std::vector<float>& image, int width, int height, int channels, int stride) {
  require(stride >= 1, "pixel_lattice: stride must be >= 1");
  require(image.size() == std::size_t(width) * std::size_t(height) * std::size_t(channels),
          "pixel_lattice: the image holds " + std::to_string(image.size()) + " values, not " +
              std::to_string(std::size_t(width) * height * channels));
  const int w = lattice_side(width, stride), h = lattice_side(height, stride), off = stride / 2;
  std::vector<float> out;
  out.reserve(std::size_t(w) * h * channels);
  for (int j = 0; j < h; ++j) {
    const int y = std::min(height - 1, j * stride + off);
    for (int i = 0; i < w; ++i) {
      const int x = std::min(width - 1, i * stride + off);
      const std::size_t at = (std::size_t(y) * width + x) * std::size_t(channels);
      out.insert(out.end(), image.begin() + std::ptrdiff_t(at), image.begin() + std::ptrdiff_t(at + channels));
    }
  }
  return out;
}

int lattice_stride(int width, int height, std::size_t max_pixels) {
  if (max_pixels == 0) return 1;
  int stride = 1;
  while (std::size_t(lattice_side(width, stride)) * std::size_t(lattice_side(height, stride)) > max_pixels) ++stride;
  return stride;
}

RenderedView render_view(Context& ctx, NerfPipeline& pipeline, const DeviceBuffer<nerfcl_camera>& cameras,
                         cl_uint index, int width, int height, int stride) {
  require(stride >= 1, "render_view: stride must be >= 1");
  const auto start = std::chrono::steady_clock::now();
  RenderedView view;
  view.width = lattice_side(width, stride);
  view.height = lattice_side(height, stride);
  std::vector<cl_uint> lattice;  // the global pixel ids of a strided render (empty for a whole view)
  if (stride > 1) {
    const std::size_t base = std::size_t(index) * std::size_t(width) * std::size_t(height);
    require(base + std::size_t(width) * height <= std::numeric_limits<cl_uint>::max(),
            "render_view: the split's pixel ids exceed 32 bits");
    for (int j = 0; j < view.height; ++j)
      for (int i = 0; i < view.width; ++i) {
        const std::size_t x = std::min(width - 1, i * stride + stride / 2),
                          y = std::min(height - 1, j * stride + stride / 2);
        lattice.push_back(static_cast<cl_uint>(base + y * std::size_t(width) + x));
      }
  }
  const std::size_t pixels = static_cast<std::size_t>(view.width) * view.height;
  view.rgb.resize(pixels * 3);
  view.depth.resize(pixels);
  view.acc.resize(pixels);
  // A supersampled model's pixel is the mean of its sub-pixel cells' centre rays (as it trained at its step, or
  // render_supersample's).
  const std::size_t chunk = pipeline.render_capacity_pixels(), per_pixel = pipeline.render_subpixels();
  DeviceBuffer<cl_uint> ids;
  if (!lattice.empty()) ids = DeviceBuffer<cl_uint>(ctx, std::min(chunk, pixels), "render.lattice_ids");
  for (std::size_t first = 0; first < pixels;) {
    const std::size_t want = std::min(chunk, pixels - first);
    if (lattice.empty()) {
      rays_generate_range(ctx, cameras, index, static_cast<cl_uint>(first), want, pipeline.rays(),
                          pipeline.render_subpixel_side());
    } else {
      ids.upload(lattice.data() + first, want);
      rays_generate_subpixels(ctx, cameras, ids, want, pipeline.render_subpixel_side(), 0, 0, 0, pipeline.rays(),
                              /*jitter=*/false);
    }
    // With skipping, a chunk whose samples overflow renders a prefix; the rest starts the next chunk.
    const std::size_t n = pipeline.forward(want * per_pixel, /*training=*/false, RandomKey{}) / per_pixel;
    require(n > 0, "render_view: a chunk rendered no pixels");
    const NerfPipeline::PixelValues out = pipeline.pixel_values(n);
    out.rgb.download(view.rgb.data() + first * 3, n * 3);
    out.depth.download(view.depth.data() + first, n);
    out.acc.download(view.acc.data() + first, n);
    first += n;
  }
  view.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return view;
}

SharedScores evaluate_views_across(Communicator& comm, Context& ctx, NerfPipeline& pipeline,
                                   const std::vector<View>& views, const DeviceSplit& split, int count, bool with_ssim,
                                   std::vector<RenderedView>* renders,
                                   const std::function<void(const ViewScore&)>& on_view, int stride) {
  const std::size_t n = count <= 0 ? views.size() : std::min(views.size(), static_cast<std::size_t>(count));
  const std::size_t ranks = static_cast<std::size_t>(comm.size()), rank = static_cast<std::size_t>(comm.rank());
  // Per view: [scored, psnr, ssim, seconds], filled by its rank and zero elsewhere, so a rank-ordered
  // sum gathers them exactly (x + 0 = x).
  std::vector<double> table(n * 4, 0.0);
  for (std::size_t i = rank; i < n; i += ranks) {
    if (StopSignals::requested() != 0) break;
    RenderedView render =
        render_view(ctx, pipeline, split.cameras, static_cast<cl_uint>(i), split.width, split.height, stride);
    const std::vector<float> truth =
        stride > 1 ? pixel_lattice(views[i].rgb, split.width, split.height, 3, stride) : views[i].rgb;
    ViewScore score{static_cast<int>(i), views[i].name, psnr_from_mse_value(mean_squared_error(render.rgb, truth)),
                    with_ssim ? ssim(render.rgb, truth, render.width, render.height, 3) : 0.0, render.seconds};
    table[4 * i] = 1.0;
    table[4 * i + 1] = score.psnr;
    table[4 * i + 2] = score.ssim;
    table[4 * i + 3] = score.seconds;
    if (renders) renders->push_back(std::move(render));
    if (on_view) on_view(score);
  }
  const double signal = double(StopSignals::requested());
  comm.sum_in_rank_order(table);
  std::vector<double> stop{signal};
  comm.max(stop);
  SharedScores shared;
  shared.stop_signal = static_cast<int>(stop[0]);
  for (std::size_t i = 0; i < n; ++i)
    if (table[4 * i] != 0.0)
      shared.scores.push_back(
          {static_cast<int>(i), views[i].name, table[4 * i + 1], table[4 * i + 2], table[4 * i + 3]});
  return shared;
}

std::vector<ViewScore> evaluate_views(Context& ctx, NerfPipeline& pipeline, const std::vector<View>& views,
                                      const DeviceSplit& split, int count, bool with_ssim,
                                      std::vector<RenderedView>* renders,
                                      const std::function<void(const ViewScore&)>& on_view) {
  const auto alone = make_single_process();  // one rank renders every view
  return evaluate_views_across(*alone, ctx, pipeline, views, split, count, with_ssim, renders, on_view).scores;
}

double mean_psnr(const std::vector<ViewScore>& scores) {
  if (scores.empty()) return std::nan("");
  double sum = 0.0;
  for (const ViewScore& s : scores) sum += s.psnr;
  return sum / static_cast<double>(scores.size());
}

}  // namespace nerfcl
