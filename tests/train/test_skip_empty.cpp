// The empty-space-skipping pipeline: with every cell occupied and no early termination it renders
// exactly the dense pipeline's samples, and composites them as the double reference does; trained on
// the lego it beats a measured PSNR with far fewer field evaluations per ray; its grid travels with
// the checkpoint.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>

#include "nerfcl/render/aabb.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/evaluate.h"
#include "nerfcl/train/march_pass.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/pipeline.h"
#include "nerfcl/train/scene_device.h"
#include "nerfcl/train/trainer.h"
#include "render/reference.h"
#include "support/test_context.h"
#include "support/tiny_network.h"

using namespace nerfcl;
using namespace nerfcl::testing::ref;
namespace fs = std::filesystem;

namespace {
// Measured on PoCL (README): 22.3 dB held-out after 150 steps (seed 5; "skipping trains the lego..."). 18 dB
// leaves 4.3 dB for another device's rounding (it changes the whole trajectory; not measured elsewhere) and
// sits 8.6 dB over the trivial predictor (the white background alone, 9.4 dB).
constexpr double kSkipThresholdPsnr = 18.0;
// The e2e run again with the distortion loss at this weight: its held-out rays' mean distortion must fall
// below this fraction of the run without it. Measured on PoCL: 0.0131 -> 0.0078 (0.59; at weight 0.1 only
// 0.94, the floor of a surface one march step deep, u / 3 per opaque ray, is most of it), PSNR about 21 dB, still
// past kSkipThresholdPsnr. 0.8 leaves room for another device's trajectory; a loss that does not reach the
// densities (or an unscaled one that wrecks the fit) fails one check or the other.
constexpr float kE2eDistortionWeight = 1.0f;
constexpr double kE2eDistortionRatio = 0.8;

using testing::tiny_network;

// Rays from random origins on a sphere of radius 4 towards random points near the centre, with
// unnormalised directions (|d| in [0.8, 1.3]) as pinhole rays have.
struct HostRays {
  std::vector<float> o, d;
  std::vector<cl_uint> keys;
};
HostRays make_rays(std::size_t n) {
  const std::vector<float> u = testing::random_floats(n * 6, -1.0f, 1.0f, 77);
  HostRays rays{std::vector<float>(n * 3), std::vector<float>(n * 3), std::vector<cl_uint>(n)};
  for (std::size_t r = 0; r < n; ++r) {
    double p[3] = {u[6 * r], u[6 * r + 1], u[6 * r + 2] + 0.1};
    const double len = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    double target[3] = {0.3 * u[6 * r + 3], 0.3 * u[6 * r + 4], 0.3 * u[6 * r + 5]};
    const double scale = 1.05 + 0.25 * u[6 * r + 3];
    double dir[3], dlen = 0;
    for (int a = 0; a < 3; ++a) {
      rays.o[3 * r + a] = float(4.0 * p[a] / len);
      dir[a] = target[a] - rays.o[3 * r + a];
      dlen += dir[a] * dir[a];
    }
    for (int a = 0; a < 3; ++a) rays.d[3 * r + a] = float(dir[a] / std::sqrt(dlen) * scale);
    rays.keys[r] = cl_uint(1000 + r);
  }
  return rays;
}
// The mean distortion (ref::distortion_loss, unit weight, linear over the model's [near, far]) of every ray of
// held-out view 0 as the model in dir renders it (in chunks, as render_view): how spread each ray's weight is.
double held_out_distortion(Context& ctx, const fs::path& dir) {
  LoadedModel model = load_model(ctx, dir.string(), {1, 1, 1});
  Scene scene = load_scene(model.config.data, scene_load_options(model.config, {"test"}));
  scene.test.resize(1);
  DeviceSplit split(ctx, scene.test, "test", false, scene.background);
  NerfPipeline& p = *model.pipeline;
  REQUIRE(p.render_subpixels() == 1);
  const std::size_t pixels = split.pixels_per_image();
  double sum = 0;
  for (std::size_t first = 0; first < pixels;) {
    const std::size_t want = std::min(p.render_capacity_pixels(), pixels - first);
    rays_generate_range(ctx, split.cameras, 0, static_cast<cl_uint>(first), want, p.rays());
    const std::size_t n = p.forward(want, /*training=*/false, RandomKey{});
    REQUIRE(n > 0);
    const PackedSamples& kept = p.march_pass()->kept();
    const std::vector<cl_uint> offset = kept.layout.ray_offset.download(), count = kept.layout.ray_count.download();
    const std::vector<float> t = kept.t.download(), delta = kept.delta.download();
    const std::vector<float> w = p.final_composite().weights.download(), d = p.rays().directions.download();
    for (std::size_t r = 0; r < n; ++r) {
      const std::vector<double> tr(t.begin() + offset[r], t.begin() + offset[r] + count[r]);
      const std::vector<double> dr(delta.begin() + offset[r], delta.begin() + offset[r] + count[r]);
      const std::vector<double> wr(w.begin() + offset[r], w.begin() + offset[r] + count[r]);
      const double norm = std::sqrt(double(d[3 * r]) * d[3 * r] + double(d[3 * r + 1]) * d[3 * r + 1] +
                                    double(d[3 * r + 2]) * d[3 * r + 2]);
      sum += testing::ref::distortion_loss(tr.data(), dr.data(), wr.data(), count[r], norm, false,
                                           model.config.near_plane, model.config.far_plane);
    }
    first += n;
  }
  return sum / double(pixels);
}

// Uploads rays [first, first + count) of host into the first slots of the device rays.
void upload_rays(const HostRays& host, std::size_t first, std::size_t count, RayBuffers& rays) {
  rays.origins.upload(host.o.data() + first * 3, count * 3);
  rays.directions.upload(host.d.data() + first * 3, count * 3);
  rays.keys.upload(host.keys.data() + first, count);
}
void random_rays(std::size_t n, RayBuffers& rays) { upload_rays(make_rays(n), 0, n, rays); }

// A skipping run on the bundled lego at 25 x 25 with one network of the given size; the tests set the rest.
TrainConfig lego_skip_config(int depth, int width, int skip_layer, int view_width) {
  TrainConfig c;
  c.data = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
  c.downscale = 4;  // 25 x 25
  c.depth = depth;
  c.width = width;
  c.skip_layer = skip_layer;
  c.view_width = view_width;
  c.hierarchical = false;
  c.skip_empty = true;
  c.eval_every_seconds = 0;
  c.checkpoint_every = 100000;
  return c;
}

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_skip_" + name);
  fs::remove_all(dir);
  return dir;
}

// A 12-step skipping run small enough to train three times in a test.
TrainConfig small_resume_config() {
  TrainConfig c = lego_skip_config(2, 32, 0, 16);
  c.occupancy_resolution = 16;
  c.march_samples = 64;
  c.march_budget = 24;
  c.occupancy_update_interval = 4;  // updates at steps 0, 4, 8: one after the resume point
  c.occupancy_warmup = 4;           // and the random-subset probing from step 4 on
  c.batch_rays = 128;
  c.steps = 12;
  c.eval_views = 0;
  c.seed = 9;
  return c;
}

// config with `change` applied is refused by validate(), naming `field`.
void check_refused(TrainConfig config, const char* field, const std::function<void(TrainConfig&)>& change) {
  change(config);
  INFO(field);
  CHECK_THROWS_WITH(config.validate(), Catch::Contains(field));
}

// Trains c straight into `straight`, and into `resumed` interrupted after step 6 (then runs `between`)
// and resumed to the end.
void train_straight_and_resumed(Context& ctx, const TrainConfig& c, const fs::path& straight, const fs::path& resumed,
                                const std::function<void()>& between) {
  TrainOptions options;
  options.progress_bar = false;
  options.out_dir = straight.string();
  REQUIRE(train(ctx, c, options).status == TrainStatus::Finished);
  options.out_dir = resumed.string();
  options.interrupt_after = 6;
  REQUIRE(train(ctx, c, options).status == TrainStatus::Interrupted);
  between();
  options.interrupt_after = -1;
  options.resume = true;
  REQUIRE(train(ctx, read_model_config(resumed.string()), options).status == TrainStatus::Finished);
}
}  // namespace

TEST_CASE("skipping with every cell occupied and no termination equals the dense path on the same samples",
          "[skip][dense]") {
  Context& ctx = testing::test_context();
  const std::size_t rays = 48, n = 16;
  TrainConfig dense = tiny_network();
  dense.coarse_samples = int(n);
  TrainConfig skip = dense;
  skip.skip_empty = true;
  skip.early_termination = 0;
  skip.march_budget = int(n);
  skip.occupancy_resolution = 16;
  skip.march_samples = 512;
  // A cube whose diagonal / march_samples is the dense bin (far - near) / n, holding every ray's [near,
  // far] segment: clipping keeps [near, far] and the march visits the dense bins' midpoints.
  const float side = (skip.far_plane - skip.near_plane) / float(n) * float(skip.march_samples) / std::sqrt(3.0f);
  skip.scene_box = {-side / 2, -side / 2, -side / 2, side / 2, side / 2, side / 2};
  const std::array<float, 3> background{0.2f, 0.5f, 0.9f};
  NerfPipeline dense_pipeline(ctx, dense, rays, background);
  NerfPipeline skip_pipeline(ctx, skip, rays, background);
  random_rays(rays, dense_pipeline.rays());
  random_rays(rays, skip_pipeline.rays());
  skip_pipeline.final_composite().rgb.fill(testing::kPoison);
  REQUIRE(dense_pipeline.forward(rays, false, RandomKey{}) == rays);
  REQUIRE(skip_pipeline.forward(rays, false, RandomKey{}) == rays);

  // Counts are exact on any device: the last candidate t = 5.875 and the next 6.125 sit 0.125 from far = 6,
  // far beyond the ~1e-6 rounding of t below, and every cell is occupied.
  const MarchPass& march = *skip_pipeline.march_pass();
  REQUIRE(march.kept_samples() == rays * n);
  const PackedSamples& kept = march.kept();
  const std::vector<cl_uint> offset = kept.layout.ray_offset.download(), count = kept.layout.ray_count.download();
  const std::vector<float> t_skip = kept.t.download(), t_dense = dense_pipeline.coarse_pass().t.download();
  const std::vector<float> sigma_skip = march.raw_sigma().download(),
                           sigma_dense = dense_pipeline.coarse_pass().raw_sigma.download();
  const std::vector<float> rgb_skip = march.sample_rgb().download(),
                           rgb_dense = dense_pipeline.coarse_pass().sample_rgb.download();
  const std::vector<float> delta_skip = kept.delta.download(), d = skip_pipeline.rays().directions.download();
  PackedRays reference;
  reference.samples = rays * n;
  for (std::size_t r = 0; r < rays; ++r) {
    REQUIRE(count[r] == n);
    REQUIRE(offset[r] == r * n);
    const double dnorm = std::sqrt(double(d[3 * r]) * d[3 * r] + double(d[3 * r + 1]) * d[3 * r + 1] +
                                   double(d[3 * r + 2]) * d[3 * r + 2]);
    reference.offset.push_back(cl_uint(r * n));
    reference.count.push_back(cl_uint(n));
    reference.keys.push_back(cl_uint(1000 + r));
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t s = r * n + k;
      INFO("ray " << r << " sample " << k);
      // Dense t = 2 + (k + 0.5) / 4 is exact. The march's t_near + (k + 0.5) dt_min carries dt_min's 3 host
      // roundings (sqrt(3), a divide, the float diagonal: 1.8e-7 relative) and its own 2: <= 1.1e-6 at t >= 2,
      // 5e-7 relative; 1e-5 leaves 20x.
      CHECK(t_skip[s] == Approx(t_dense[s]).epsilon(1e-5));
      // Points differ by <= ~2.4e-6 (1.1e-6 |d| plus each path's rounding of |p| <= 12); x8 at the top frequency
      // (L = 4) and sin/cos <= 4 ulp: |d gamma| <= ~5.4e-5. PyTorch-init layers (spectral norms ~1.2, heads
      // ~0.6) bound raw sigma's change by ~4e-5 and the colour's (view branch, sigmoid slope <= 1/4) by ~1.5e-5 in
      // the worst alignment; random directions give 10-100x less. Estimates, not measured maxima.
      CHECK(sigma_skip[s] == Approx(sigma_dense[s]).margin(1e-4));
      for (int c = 0; c < 3; ++c) CHECK(rgb_skip[3 * s + c] == Approx(rgb_dense[3 * s + c]).margin(1e-5));
      // The march's delta is its step times |d| for every sample (the dense path's last is 1e10 |d|): dt_min's
      // 1.8e-7, |d|'s sum of squares (3e-7, halved by the root) and sqrt <= 3 ulp (3.6e-7), the product 6e-8:
      // <= 7.5e-7 relative; 1e-5 leaves 13x.
      CHECK(delta_skip[s] == Approx((skip.far_plane - skip.near_plane) / double(n) * dnorm).epsilon(1e-5));
      // The reference composites the DENSE field outputs on the marched deltas.
      reference.raw_sigma.push_back(sigma_dense[s]);
      reference.t.push_back(t_dense[s]);
      reference.delta.push_back((skip.far_plane - skip.near_plane) / double(n) * dnorm);
      for (int c = 0; c < 3; ++c) reference.rgb.push_back(rgb_dense[3 * s + c]);
    }
  }
  CompositeSettings settings;
  for (int c = 0; c < 3; ++c) settings.background[c] = background[c];
  const CompositeResult expected = composite(reference, settings);
  const std::vector<float> rgb = skip_pipeline.final_composite().rgb.download(),
                           depth = skip_pipeline.final_composite().depth.download(),
                           acc = skip_pipeline.final_composite().acc.download();
  // The kernel composites the march's own sigma, colour and delta; the reference the dense ones in double.
  // Field differences enter as sum w_i dc_i (sum w <= 1) and sum delta_i T_i+1 dsigma_i (sum delta <= 4 |d| <=
  // 5.2); 16 exp/expm1 at <= 3 ulp add ~1e-6. The worst-case field bounds above would allow ~2e-4, so 1e-4
  // rests on the real differences being far smaller (margin not measured). Depth sums w_i t_i, t <= 6: 1e-3.
  for (std::size_t r = 0; r < rays; ++r) {
    INFO("ray " << r);
    for (int c = 0; c < 3; ++c) CHECK(rgb[3 * r + c] == Approx(expected.rgb[3 * r + c]).margin(1e-4));
    CHECK(depth[r] == Approx(expected.depth[r]).margin(1e-3));
    CHECK(acc[r] == Approx(expected.acc[r]).margin(1e-4));
    REQUIRE(std::isfinite(rgb[3 * r]));
  }
}

namespace {
// The tiny network skipping through a fully occupied 16^3 grid over a 3-unit cube, no termination: every
// ray of make_rays marches far more samples than a few, for the chunk and sample-cap tests.
TrainConfig chunk_test_config() {
  TrainConfig skip = tiny_network();
  skip.skip_empty = true;
  skip.early_termination = 0;
  skip.occupancy_resolution = 16;
  skip.march_samples = 64;
  skip.scene_box = {-1.5f, -1.5f, -1.5f, 1.5f, 1.5f, 1.5f};
  return skip;
}
}  // namespace

TEST_CASE("skipping renders rays that overflow the sample budget in later chunks, never dropping one",
          "[skip][chunks]") {
  Context& ctx = testing::test_context();
  const std::size_t rays = 40;
  TrainConfig skip = chunk_test_config();
  const HostRays host = make_rays(rays);
  // One pass with room for everything...
  skip.march_budget = 128;
  NerfPipeline roomy(ctx, skip, rays, {1, 1, 1});
  upload_rays(host, 0, rays, roomy.rays());
  REQUIRE(roomy.forward(rays, false, RandomKey{}) == rays);
  const std::vector<float> expected = roomy.final_composite().rgb.download();
  // ... and with far fewer samples than a ray marches through the fully occupied grid: prefixes.
  skip.march_budget = 6;
  NerfPipeline tight(ctx, skip, rays, {1, 1, 1});
  std::vector<float> rgb(rays * 3, testing::kPoison);
  std::size_t first = 0, chunks = 0;
  while (first < rays) {
    upload_rays(host, first, rays - first, tight.rays());
    const std::size_t done = tight.forward(rays - first, false, RandomKey{});
    REQUIRE(done >= 1);
    const MarchPass& march = *tight.march_pass();
    CHECK(march.marched_samples() <= rays * 6);  // the capacity: budget 6 x rays (integers, exact)
    const std::vector<cl_uint> offset = march.kept().layout.ray_offset.download(),
                               count = march.kept().layout.ray_count.download();
    CHECK(offset[done - 1] + count[done - 1] == march.marched_samples());  // nothing past the prefix
    tight.final_composite().rgb.download(rgb.data() + first * 3, done * 3);
    first += done;
    REQUIRE(++chunks < 100);  // a loop guard: each chunk renders >= 1 of the 40 rays
  }
  CHECK(chunks > 1);  // a ray crosses far more than 6 steps of the full grid, so 6 x 40 samples cannot hold all
  // The same network (same seed), the same samples: the chunked render equals the one-pass render. Same device,
  // same per-ray march and composite; only the field's GEMM row counts differ, which may switch CLBlast's kernel
  // and its k-summation order: a few ulp per layer, ~1e-6 at the colour; 1e-5 leaves ~10x.
  for (std::size_t i = 0; i < rays * 3; ++i) CHECK(rgb[i] == Approx(expected[i]).margin(1e-5));
}

TEST_CASE("batch_samples caps a training step's samples at its share of the target; rendering keeps the capacity",
          "[skip][chunks]") {
  Context& ctx = testing::test_context();
  const std::size_t rays = 40;
  TrainConfig skip = chunk_test_config();
  skip.march_budget = 128;  // room for every ray's samples through the fully occupied grid
  skip.batch_rays = int(rays);
  skip.batch_samples = 150;  // a few rays' worth
  const HostRays host = make_rays(rays);
  NerfPipeline pipeline(ctx, skip, rays, {1, 1, 1});
  upload_rays(host, 0, rays, pipeline.rays());
  const MarchPass& march = *pipeline.march_pass();
  // Rendering: every ray in one pass (the capacity, 128 x 40, holds them).
  REQUIRE(pipeline.forward(rays, false, RandomKey{}) == rays);
  const std::size_t all_samples = march.marched_samples();
  REQUIRE(all_samples > 150);
  // Training: the prefix of rays whose samples fit 150, nothing packed past it.
  const std::size_t done = pipeline.forward(rays, true, RandomKey{3, 7});
  REQUIRE(done >= 1);
  CHECK(done < rays);
  CHECK(march.marched_samples() <= 150);
  const std::vector<cl_uint> offset = march.kept().layout.ray_offset.download(),
                             count = march.kept().layout.ray_count.download();
  CHECK(offset[done - 1] + count[done - 1] == march.marched_samples());
  // A rank holding 20 of the 40 rays gets half the target: 75 samples (integer share, exact).
  upload_rays(host, 0, rays / 2, pipeline.rays());
  const std::size_t half = pipeline.forward(rays / 2, true, RandomKey{3, 7});
  CHECK(march.marched_samples() <= 75);
  CHECK(half >= 1);
  CHECK(half <= done);  // the same rays, jittered alike (keys by ray), in half the room
  // Rendering after training forwards still renders every ray in one pass: the cap is the training step's.
  upload_rays(host, 0, rays, pipeline.rays());
  CHECK(pipeline.forward(rays, false, RandomKey{}) == rays);
  CHECK(march.marched_samples() == all_samples);
  // A target below one ray's samples trains that ray alone and whole (never cut short, never an error):
  // as many samples as the same ray marches uncapped under the same key.
  TrainConfig uncapped = skip;
  uncapped.batch_samples = 0;
  NerfPipeline uncapped_pipeline(ctx, uncapped, rays, {1, 1, 1});
  upload_rays(host, 0, rays, uncapped_pipeline.rays());
  REQUIRE(uncapped_pipeline.forward(rays, true, RandomKey{3, 7}) == rays);
  const cl_uint first_ray_samples = uncapped_pipeline.march_pass()->kept().layout.ray_count.download()[0];
  REQUIRE(first_ray_samples > 5);
  TrainConfig tiny_target = skip;
  tiny_target.batch_samples = 5;
  NerfPipeline tiny_pipeline(ctx, tiny_target, rays, {1, 1, 1});
  upload_rays(host, 0, rays, tiny_pipeline.rays());
  CHECK(tiny_pipeline.forward(rays, true, RandomKey{3, 7}) == 1);
  CHECK(tiny_pipeline.march_pass()->marched_samples() == first_ray_samples);
  CHECK(tiny_pipeline.march_pass()->kept().layout.ray_count.download()[0] == first_ray_samples);
  // A target above what the buffers hold is the capacity: every ray again.
  TrainConfig roomy = skip;
  roomy.batch_samples = int(rays) * 128 + 1;
  NerfPipeline roomy_pipeline(ctx, roomy, rays, {1, 1, 1});
  upload_rays(host, 0, rays, roomy_pipeline.rays());
  CHECK(roomy_pipeline.forward(rays, true, RandomKey{3, 7}) == rays);
  // Negative targets are refused.
  skip.batch_samples = -1;
  CHECK_THROWS_WITH(skip.validate(), Catch::Contains("batch_samples"));
}

TEST_CASE("a capped training march counts a prefix sized by its last step and trains what a whole march trains",
          "[skip][chunks]") {
  Context& ctx = testing::test_context();
  const std::size_t rays = 400;
  TrainConfig skip = chunk_test_config();
  skip.march_budget = 64;  // room for any ray's samples (step diagonal / 64); three pipelines fit Oclgrind's 128 MiB
  skip.batch_rays = int(rays);
  skip.batch_samples = 900;  // ~1/20 of what the batch marches through the fully occupied grid
  const HostRays host = make_rays(rays);
  // The second batch: the first 300 rays turned away from the box march nothing, so a prefix sized by the first
  // batch's samples per ray cannot fill the cap and the march must count all 400.
  HostRays sparse = host;
  for (std::size_t k = 0; k < 300 * 3; ++k) sparse.d[k] = -sparse.d[k];
  // What one pipeline draws at a step against a fresh pipeline (no estimate: it counts every ray) at the same step.
  struct Result {
    std::size_t done, counted, samples;
    std::vector<float> t, rgb;
    std::vector<cl_uint> count;
  };
  auto run = [&](NerfPipeline& pipeline, const HostRays& batch, RandomKey key) {
    upload_rays(batch, 0, rays, pipeline.rays());
    const std::size_t done = pipeline.forward(rays, true, key);
    const MarchPass& march = *pipeline.march_pass();
    std::vector<float> t = march.kept().t.download(), rgb = pipeline.final_composite().rgb.download();
    t.resize(march.marched_samples());
    rgb.resize(done * 3);
    std::vector<cl_uint> count = march.kept().layout.ray_count.download();
    count.resize(done);
    return Result{done, march.rays_counted(), march.marched_samples(), t, rgb, count};
  };
  auto same = [](const Result& a, const Result& b) {
    CHECK(a.done == b.done);
    CHECK(a.samples == b.samples);
    CHECK(a.t == b.t);  // bit for bit: the same rays, keys and grid give the same candidates
    CHECK(a.count == b.count);
    CHECK(std::memcmp(a.rgb.data(), b.rgb.data(), a.rgb.size() * sizeof(float)) == 0);
  };
  NerfPipeline pipeline(ctx, skip, rays, {1, 1, 1});
  const Result first = run(pipeline, host, RandomKey{3, 1});
  CHECK(first.counted == rays);  // no estimate yet
  REQUIRE(first.done < rays / 4);
  // The next step counts a prefix (1.5x the rays its samples per ray say fill 900) and trains what all 400 give.
  const Result second = run(pipeline, host, RandomKey{3, 2});
  CHECK(second.counted < rays / 2);
  CHECK(second.counted > second.done);
  {
    NerfPipeline fresh(ctx, skip, rays, {1, 1, 1});
    same(second, run(fresh, host, RandomKey{3, 2}));
  }
  // A batch whose prefix falls short of the cap is counted whole, and trains what a fresh pipeline trains.
  const Result third = run(pipeline, sparse, RandomKey{3, 3});
  CHECK(third.counted == rays);
  CHECK(third.done > 300);
  {
    NerfPipeline fresh(ctx, skip, rays, {1, 1, 1});
    same(third, run(fresh, sparse, RandomKey{3, 3}));
  }
  // Rendering counts every ray whatever training estimated.
  upload_rays(host, 0, rays, pipeline.rays());
  CHECK(pipeline.forward(rays, false, RandomKey{}) == rays);
  CHECK(pipeline.march_pass()->rays_counted() == rays);
}

TEST_CASE("skipping trains the lego past a measured PSNR with few samples per ray; its grid is saved", "[skip][e2e]") {
  TrainConfig c = lego_skip_config(4, 64, 2, 32);
  c.occupancy_resolution = 32;
  c.march_samples = 128;
  c.march_budget = 48;
  c.occupancy_warmup = 64;
  c.occupancy_update_interval = 8;
  c.batch_rays = 512;
  c.learning_rate = 5e-3f;
  c.steps = 150;
  c.eval_views = 2;
  c.max_test_views = 2;
  c.log_every = 50;
  c.seed = 5;
  const fs::path dir = fresh_dir("e2e");
  TrainOptions options;
  options.out_dir = dir.string();
  options.progress_bar = false;
  Context& ctx = testing::test_context();
  const TrainResult result = train(ctx, c, options);
  REQUIRE(result.status == TrainStatus::Finished);
  INFO(result.message);
  CHECK(result.test_psnr > kSkipThresholdPsnr);
  // The trivial predictor (the white background alone, computed on the first held-out view) scores
  // far below the threshold (measured 9.4 dB), so a model that learned nothing cannot pass.
  REQUIRE_FALSE(result.evaluations.empty());
  INFO("background alone " << result.evaluations.back().background_psnr << " dB");
  CHECK(kSkipThresholdPsnr > result.evaluations.back().background_psnr + 4.0);
  // The box diagonal holds 128 marching steps and a ray crosses ~70 of them; the grid skips more than
  // half of those (measured: 31.4 marched and kept per ray, 28% of the cells occupied at step 150). 40 leaves
  // 8.6 samples (27%) for another device's trajectory; > 0.5 only says the grid did not empty itself; kept <=
  // marched holds by construction. Not measured on other devices; NaN fails all three.
  CHECK(result.kept_per_ray > 0.5);
  CHECK(result.kept_per_ray <= result.marched_per_ray);
  CHECK(result.marched_per_ray < 40.0);

  // eval rebuilds the grid from the checkpoint and renders the same held-out PSNR.
  const Checkpoint checkpoint = load_checkpoint((dir / kCheckpointFile).string());
  CHECK(checkpoint.bytes.count("occupancy_grid") == 1);
  LoadedModel model = load_model(ctx, dir.string(), {1, 1, 1});
  Scene scene = load_scene(model.config.data, scene_load_options(model.config, {"test"}));
  scene.test.resize(2);
  DeviceSplit split(ctx, scene.test, "test", false, scene.background);
  const double psnr = mean_psnr(evaluate_views(ctx, *model.pipeline, scene.test, split, 2, false, nullptr));
  // Same device, same evaluate_views, weights and grid restored bit for bit: expected equal. 1e-3 dB is slack
  // for a GEMM summation-order change (~1e-6 per pixel moves ~22 dB by ~1e-4 dB); margin not measured.
  CHECK(psnr == Approx(result.test_psnr).margin(1e-3));

  // A checkpoint without its grid is refused with a clear message.
  Checkpoint stripped = checkpoint;
  stripped.bytes.clear();
  CHECK_THROWS_WITH(restore_checkpoint(stripped, *model.pipeline, false), Catch::Contains("occupancy grid"));

  // The same run with the distortion loss (kernels/render/distortion.cl): the held-out rays' weights end less
  // spread along them, at a PSNR still past the threshold.
  c.distortion_weight = kE2eDistortionWeight;
  const fs::path with_loss = fresh_dir("e2e_distortion");
  options.out_dir = with_loss.string();
  const TrainResult distorted = train(ctx, c, options);
  REQUIRE(distorted.status == TrainStatus::Finished);
  const double spread = held_out_distortion(ctx, dir), tighter = held_out_distortion(ctx, with_loss);
  INFO("held-out distortion " << spread << " without the loss, " << tighter << " with it; PSNR "
                              << distorted.test_psnr);
  CHECK(distorted.test_psnr > kSkipThresholdPsnr);
  CHECK(tighter < kE2eDistortionRatio * spread);
}

TEST_CASE("a skipping run resumed after an interruption ends bit-exact, occupancy grid included", "[skip][resume]") {
  const TrainConfig c = small_resume_config();
  Context& ctx = testing::test_context();
  const fs::path straight = fresh_dir("straight"), resumed = fresh_dir("resumed");
  train_straight_and_resumed(ctx, c, straight, resumed, [] {});
  const Checkpoint a = load_checkpoint((straight / kCheckpointFile).string());
  const Checkpoint b = load_checkpoint((resumed / kCheckpointFile).string());
  // Bit-exact, because it is one deterministic run compared with itself on one device: no float atomics, grid
  // updates keyed by step, Philox randomness keyed by (seed, step, ray), and the resume starts from the
  // checkpoint's exact bits (grid included). Not a cross-device guarantee.
  for (const auto& [name, values] : a.arrays) {
    INFO(name);
    CHECK(values == b.array(name));
  }
  REQUIRE(a.bytes.count("occupancy_grid") == 1);
  REQUIRE(b.bytes.count("occupancy_grid") == 1);
  CHECK(a.bytes.at("occupancy_grid") == b.bytes.at("occupancy_grid"));
}

TEST_CASE("a refined march step applies from its step on, across a resume, and in the model it leaves",
          "[skip][resume]") {
  TrainConfig c = small_resume_config();
  c.march_refine_after = 8;  // after the interruption at 6: the resumed part crosses it
  c.march_refined_samples = 128;
  Context& ctx = testing::test_context();
  {  // The rule itself: box diagonal / march_samples before step 8, / march_refined_samples from it on.
    TrainConfig resolved = c;
    resolved.scene_box = {-1, -2, -1, 1, 2, 3};
    const double diagonal = std::sqrt(4.0 + 16.0 + 16.0);
    CHECK(march_step_at(resolved, 0) == Approx(diagonal / 64).epsilon(1e-6));
    CHECK(march_step_at(resolved, 7) == Approx(diagonal / 64).epsilon(1e-6));
    CHECK(march_step_at(resolved, 8) == Approx(diagonal / 128).epsilon(1e-6));
    resolved.march_refined_samples = 0;  // no refinement
    CHECK(march_step_at(resolved, 100) == Approx(diagonal / 64).epsilon(1e-6));
  }
  const fs::path straight = fresh_dir("refine_straight"), resumed = fresh_dir("refine_resumed"),
                 unrefined = fresh_dir("refine_none");
  train_straight_and_resumed(ctx, c, straight, resumed, [&] {
    // The interrupted model (step 6) still renders with the initial step.
    LoadedModel model = load_model(ctx, resumed.string(), {1, 1, 1});
    REQUIRE(model.pipeline->march_pass() != nullptr);
    CHECK(model.pipeline->march_pass()->step_size() == march_step_at(model.config, 0));
  });
  const Checkpoint a = load_checkpoint((straight / kCheckpointFile).string());
  const Checkpoint b = load_checkpoint((resumed / kCheckpointFile).string());
  for (const auto& [name, values] : a.arrays) {
    INFO(name);
    CHECK(values == b.array(name));  // bit-exact, as the plain resume test argues
  }
  LoadedModel model = load_model(ctx, straight.string(), {1, 1, 1});
  REQUIRE(model.pipeline->march_pass() != nullptr);
  CHECK(model.pipeline->march_pass()->step_size() == march_step_at(model.config, 8));
  CHECK(model.pipeline->march_pass()->render_step_size() == march_step_at(model.config, 8));  // renders as trained
  CHECK(march_step_at(model.config, 8) < 0.51f * march_step_at(model.config, 0));
  // eval / render / view --render-march-samples 256: the same model renders with box diagonal / 256.
  RenderSettings finer;
  finer.march_samples = 256;
  LoadedModel finer_model = load_model(ctx, straight.string(), {1, 1, 1}, 0, finer);
  CHECK(finer_model.config.render_march_samples == 256);
  CHECK(finer_model.pipeline->march_pass()->step_size() == march_step_at(model.config, 8));
  CHECK(finer_model.pipeline->march_pass()->render_step_size() ==
        Approx(march_step_at(model.config, 8) / 2).epsilon(1e-6));  // / 256 against the refined / 128
  finer.march_samples = 3;
  CHECK_THROWS_WITH(load_model(ctx, straight.string(), {1, 1, 1}, 0, finer), Catch::Contains("render_march_samples"));
  // The refinement changes what is trained: the same run without it ends elsewhere.
  TrainConfig plain = c;
  plain.march_refined_samples = 0;
  TrainOptions options;
  options.progress_bar = false;
  options.out_dir = unrefined.string();
  REQUIRE(train(ctx, plain, options).status == TrainStatus::Finished);
  const Checkpoint u = load_checkpoint((unrefined / kCheckpointFile).string());
  bool differs = false;
  for (const auto& [name, values] : a.arrays) differs = differs || values != u.array(name);
  CHECK(differs);
}

TEST_CASE("a supersampled pipeline's loss is its pixels' mean colours against the targets; cuts keep whole pixels",
          "[skip][supersample]") {
  // supersample 2 from step 0: K = 4 consecutive rays per pixel. The loss is the MSE of each pixel's 4-ray mean
  // colour, and every ray's colour gradient 1/4 of its pixel's 2 (m - t) / (3 P) (double sums of the pipeline's
  // own ray colours: the chain itself is tested against central differences in [render][supersample]).
  Context& ctx = testing::test_context();
  // Oclgrind: 10 pixels (the cap of 600 samples still cuts: ~160 per pixel through the occupied grid).
  const std::size_t pixels = testing::lane_size(30, 10), per_pixel = 4, rays = pixels * per_pixel;
  TrainConfig skip = chunk_test_config();
  skip.march_budget = 128;
  skip.supersample = 2;
  skip.batch_rays = int(pixels);
  skip.batch_samples = 0;
  const HostRays host = make_rays(rays);
  const std::vector<float> target = testing::random_floats(pixels * 3, 0.0f, 1.0f, 31);
  DeviceBuffer<float> target_dev(ctx, target, "test.target");
  NerfPipeline pipeline(ctx, skip, pixels, {1, 1, 1});
  REQUIRE(pipeline.subpixels() == per_pixel);
  REQUIRE(pipeline.capacity_rays() == rays);
  upload_rays(host, 0, rays, pipeline.rays());
  REQUIRE(pipeline.forward(rays, true, RandomKey{3, 7}) == rays);
  pipeline.march_pass()->grad_ray_rgb().fill(testing::kPoison);
  pipeline.loss(rays, target_dev);
  const double loss = pipeline.read_loss().first;
  const std::vector<float> rgb = pipeline.final_composite().rgb.download(),
                           grad = pipeline.march_pass()->grad_ray_rgb().download();
  double want = 0;
  for (std::size_t q = 0; q < pixels; ++q)
    for (std::size_t c = 0; c < 3; ++c) {
      double mean = 0;
      for (std::size_t i = 0; i < per_pixel; ++i) mean += rgb[(q * per_pixel + i) * 3 + c];
      mean /= double(per_pixel);
      const double d = mean - target[q * 3 + c];
      want += d * d / double(3 * pixels);
      for (std::size_t i = 0; i < per_pixel; ++i)  // float rounding of |d| <= 1 over a few operations
        REQUIRE(std::fabs(grad[(q * per_pixel + i) * 3 + c] - 2.0 * d / double(3 * pixels * per_pixel)) <= 1e-8);
    }
  CHECK(loss == Approx(want).epsilon(1e-5));  // float tree sum of 90 squares (see test_supersample.cpp)
  // A supersampled render is the mean of its rays' colours (the pipeline's pixel values).
  REQUIRE(pipeline.forward(rays, false, RandomKey{}) == rays);
  const std::vector<float> ray_rgb = pipeline.final_composite().rgb.download();
  const std::vector<float> pixel_rgb = pipeline.pixel_values(pixels).rgb.download();
  for (std::size_t q = 0; q < pixels; ++q)
    for (std::size_t c = 0; c < 3; ++c) {
      double mean = 0;
      for (std::size_t i = 0; i < per_pixel; ++i) mean += ray_rgb[(q * per_pixel + i) * 3 + c];
      REQUIRE(std::fabs(pixel_rgb[q * 3 + c] - mean / double(per_pixel)) <= 1e-6);
    }
  // A sample cap cuts between pixels, never inside one; a first pixel over the cap is marched alone and whole.
  for (int cap : {600, 1}) {  // 600: a few pixels of ~40 samples per ray
    INFO("batch_samples " << cap);
    TrainConfig capped = skip;
    capped.batch_samples = cap;
    NerfPipeline cut(ctx, capped, pixels, {1, 1, 1});
    upload_rays(host, 0, rays, cut.rays());
    const std::size_t done = cut.forward(rays, true, RandomKey{3, 7});
    CHECK(done % per_pixel == 0);
    CHECK(done >= per_pixel);
    CHECK(done < rays);
    if (cap == 1) CHECK(done == per_pixel);
    const std::vector<cl_uint> count = cut.march_pass()->kept().layout.ray_count.download();
    std::size_t samples = 0;
    for (std::size_t r = 0; r < done; ++r) samples += count[r];
    CHECK(cut.march_pass()->marched_samples() == samples);
    if (cap == 600) CHECK(samples <= 600);
    if (cap == 600) CHECK(done > per_pixel);
  }
  // Forwards of partial pixels are refused.
  CHECK_THROWS_WITH(pipeline.forward(rays - 1, false, RandomKey{}), Catch::Contains("not whole pixels"));
}

TEST_CASE("supersampling starts at its step: bit-identical before, elsewhere after, across a resume and in the model",
          "[skip][supersample][resume]") {
  Context& ctx = testing::test_context();
  TrainConfig single = small_resume_config();  // 12 steps, interrupted after 6 when resumed
  // A sample target above what 128 single rays hold (128 x 24): the capacity caps it, in the supersampled
  // config's 4x buffers as well.
  single.batch_samples = 4000;
  TrainConfig later = single;
  later.supersample = 2;
  later.supersample_after = 8;  // crossed by the resumed part
  TrainConfig never = later;
  never.supersample_after = 1000;
  const fs::path single_dir = fresh_dir("ss_single"), never_dir = fresh_dir("ss_never"),
                 straight = fresh_dir("ss_straight"), resumed = fresh_dir("ss_resumed");
  TrainOptions options;
  options.progress_bar = false;
  options.out_dir = single_dir.string();
  REQUIRE(train(ctx, single, options).status == TrainStatus::Finished);
  options.out_dir = never_dir.string();
  REQUIRE(train(ctx, never, options).status == TrainStatus::Finished);
  train_straight_and_resumed(ctx, later, straight, resumed, [&] {
    // The interrupted model (6 steps, all one ray per pixel) renders one ray per pixel.
    LoadedModel model = load_model(ctx, resumed.string(), {1, 1, 1});
    CHECK(model.pipeline->subpixels() == 1);
  });
  const Checkpoint a = load_checkpoint((single_dir / kCheckpointFile).string());
  const Checkpoint b = load_checkpoint((never_dir / kCheckpointFile).string());
  const Checkpoint s = load_checkpoint((straight / kCheckpointFile).string());
  const Checkpoint r = load_checkpoint((resumed / kCheckpointFile).string());
  bool differs = false;
  for (const auto& [name, values] : a.arrays) {
    INFO(name);
    // Before its step a supersampled config trains exactly what one ray per pixel trains (its 4x buffers, the
    // grid's probe chunk and the march's room per ray change nothing), so never switching is bit-identical.
    CHECK(values == b.array(name));
    CHECK(s.array(name) == r.array(name));  // bit-exact across the resume, as the plain resume test argues
    differs = differs || values != s.array(name);
  }
  CHECK(a.bytes.at("occupancy_grid") == b.bytes.at("occupancy_grid"));
  CHECK(differs);  // steps 8..11 traced 4 rays per pixel: the run ends elsewhere
  LoadedModel model = load_model(ctx, straight.string(), {1, 1, 1});
  CHECK(model.pipeline->subpixels() == 4);  // trained to step 12 >= 8: renders 2 x 2 rays per pixel
  CHECK(model.pipeline->capacity_pixels() == std::size_t(single.batch_rays));
  // Config errors.
  check_refused(later, "supersample", [](TrainConfig& c) { c.supersample = 5; });
  check_refused(later, "supersample_after", [](TrainConfig& c) { c.supersample_after = -1; });
  check_refused(later, "pixel_jitter", [](TrainConfig& c) { c.pixel_jitter = true; });
}

TEST_CASE("rendering's own settings: s x s centre rays per pixel and a finer march step; training unchanged",
          "[skip][supersample][render]") {
  // supersample 2 from step 0 (training: 4 rays per pixel, step diagonal / 64); rendering with render_supersample
  // 3 (9 rays per pixel) and render_march_samples 128 (step diagonal / 128). Against a pipeline without the render
  // settings: the same training step bit for bit, and its renders as trained.
  Context& ctx = testing::test_context();
  // Oclgrind: 9 pixels (36 training rays, renders of 4 pixels of 9 rays), every check kept.
  const std::size_t pixels = testing::lane_size(18, 9), train_rays = pixels * 4;
  TrainConfig trained = chunk_test_config();
  trained.march_budget = 160;  // a ray crosses the fully occupied box in at most ~128 steps of diagonal / 128
  trained.supersample = 2;
  trained.batch_rays = int(pixels);
  trained.batch_samples = 0;
  TrainConfig rendered = trained;
  rendered.render_supersample = 3;
  rendered.render_march_samples = 128;
  CHECK(rendered.result_differences(trained).empty());  // a resume may change how a model renders
  NerfPipeline plain(ctx, trained, pixels, {1, 1, 1}), fine(ctx, rendered, pixels, {1, 1, 1});
  REQUIRE(fine.subpixels() == 4);
  REQUIRE(fine.render_subpixels() == 9);
  CHECK(plain.render_subpixels() == 4);
  CHECK(fine.capacity_rays() == train_rays);
  CHECK(fine.render_capacity_pixels() == train_rays / 9);
  const float coarse_step = march_step_at(trained, 0);
  CHECK(fine.march_pass()->step_size() == coarse_step);
  CHECK(fine.march_pass()->render_step_size() == Approx(coarse_step / 2).epsilon(1e-6));
  CHECK(plain.march_pass()->render_step_size() == coarse_step);

  // Training: one step on both, bit-identical parameters after it.
  const HostRays host = make_rays(train_rays);
  const std::vector<float> target = testing::random_floats(pixels * 3, 0.0f, 1.0f, 41);
  DeviceBuffer<float> target_dev(ctx, target, "test.target");
  for (NerfPipeline* p : {&plain, &fine}) {
    upload_rays(host, 0, train_rays, p->rays());
    REQUIRE(p->forward(train_rays, true, RandomKey{5, 1}) == train_rays);
    p->loss(train_rays, target_dev);
    p->backward_and_step(train_rays, 1);
  }
  CHECK(plain.coarse_field().state(true) == fine.coarse_field().state(true));

  // A sample's delta is dt |d| (ray_march.h): rendering marches with diagonal / 128, training with / 64.
  auto check_steps = [&](NerfPipeline& p, std::size_t rays, float dt) {
    const MarchPass& march = *p.march_pass();
    const std::vector<float> delta = march.kept().delta.download();
    const std::vector<cl_uint> owner = march.kept().sample_ray.download();
    REQUIRE(march.kept_samples() > rays);
    for (std::size_t i = 0; i < march.kept_samples(); ++i) {
      const float* d = &host.d[3 * owner[i]];
      const double length = std::sqrt(double(d[0]) * d[0] + double(d[1]) * d[1] + double(d[2]) * d[2]);
      REQUIRE(delta[i] == Approx(dt * length).epsilon(1e-5));  // float dt times a float norm
    }
  };
  check_steps(fine, train_rays, coarse_step);  // the training forward above
  const std::size_t render_pixels = fine.render_capacity_pixels(), render_rays = render_pixels * 9;
  upload_rays(host, 0, render_rays, fine.rays());
  REQUIRE(fine.forward(render_rays, false, RandomKey{}) == render_rays);
  check_steps(fine, render_rays, fine.march_pass()->render_step_size());
  // A pixel is the mean of its 9 rays' colours (double sum of the pipeline's own ray colours; float rounding
  // of a mean of 9 values in [0, 1]: a few 1e-7).
  const std::vector<float> ray_rgb = fine.final_composite().rgb.download();
  const std::vector<float> pixel_rgb = fine.pixel_values(render_pixels).rgb.download();
  for (std::size_t q = 0; q < render_pixels; ++q)
    for (std::size_t c = 0; c < 3; ++c) {
      double mean = 0;
      for (std::size_t i = 0; i < 9; ++i) mean += ray_rgb[(q * 9 + i) * 3 + c];
      REQUIRE(std::fabs(pixel_rgb[q * 3 + c] - mean / 9.0) <= 1e-6);
    }
  // Renders take whole pixels of 9 rays (68 rays are 17 training pixels, not whole render pixels); the plain
  // pipeline still renders 4 per pixel with the training step.
  CHECK_THROWS_WITH(fine.forward(train_rays - 4, false, RandomKey{}), Catch::Contains("not whole pixels"));
  upload_rays(host, 0, train_rays, plain.rays());
  REQUIRE(plain.forward(train_rays, false, RandomKey{}) == train_rays);
  check_steps(plain, train_rays, coarse_step);
  // A model that traces one ray per pixel renders one (the default preset with --supersample 1).
  TrainConfig single = rendered;
  single.supersample = 1;
  NerfPipeline one_ray(ctx, single, pixels, {1, 1, 1});
  CHECK(one_ray.render_subpixels() == 1);
  // Config errors.
  check_refused(rendered, "render_supersample", [](TrainConfig& c) { c.render_supersample = 5; });
  check_refused(rendered, "render_supersample", [](TrainConfig& c) { c.render_supersample = -2; });  // -1: by the scene
  check_refused(rendered, "render_march_samples", [](TrainConfig& c) { c.render_march_samples = 4; });
}
