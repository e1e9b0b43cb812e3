// The training loop (see trainer.h). Per step, everything runs on the device; the host schedules
// kernels and reads one loss value back to detect NaN and to log.
#include "nerfcl/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>

#include "nerfcl/data/image_io.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/nn/loss.h"
#include "nerfcl/render/grid_visibility.h"
#include "nerfcl/train/evaluate.h"
#include "nerfcl/train/image_metrics.h"
#include "nerfcl/train/metrics_log.h"
#include "nerfcl/train/model_cameras.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/progress.h"
#include "nerfcl/train/rank_sync.h"
#include "nerfcl/train/run_description.h"
#include "nerfcl/train/run_lock.h"
#include "nerfcl/train/scene_scale.h"
#include "nerfcl/train/train_step.h"
#include "nerfcl/util/stop_signals.h"

namespace nerfcl {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

std::string step_name(std::int64_t step) {
  char text[32];
  std::snprintf(text, sizeof(text), "step_%08lld", static_cast<long long>(step));
  return text;
}

Image to_image(const std::vector<float>& rgb, int width, int height) {
  Image image;
  image.width = width;
  image.height = height;
  image.channels = 3;
  image.data = rgb;
  return image;
}

// Test hook: replaces the field's weights by NaN, as a diverging run would.
void inject_nan(RadianceField& field) {
  auto arrays = field.state(false);
  for (auto& entry : arrays) std::fill(entry.second.begin(), entry.second.end(), std::nanf(""));
  field.load_state(arrays, {}, false);
}

// Test hook: NaN Adam moments (an overflowed optimiser state); the weights stay finite until the next update.
void inject_nan_moments(RadianceField& field) {
  auto arrays = field.state(true);
  for (auto& [name, values] : arrays)
    if (name.find("adam") != std::string::npos) std::fill(values.begin(), values.end(), std::nanf(""));
  field.load_state(arrays, field.optimizer_steps(), true);
}

// Speed balancing: every rank's measured rays per second become the batch weights (kept equal if a
// share would come out empty).
void rebalance(Communicator& comm, DataParallel& parallel, BatchSource& batches, double rays_per_second) {
  std::vector<double> rates(static_cast<std::size_t>(comm.size()), 0.0);
  rates[static_cast<std::size_t>(comm.rank())] = rays_per_second;
  comm.sum_in_rank_order(rates);
  for (int r = 0; r < comm.size(); ++r)
    if (split_by_rank(batches.global_batch(), r, comm.size(), rates).count == 0) return;
  parallel.set_weights(rates);
  batches.set_share(parallel.batch_share(batches.global_batch()));
}

std::string weights_text(const std::vector<double>& weights) {
  double sum = 0;
  for (double w : weights) sum += w;
  std::ostringstream text;
  text.precision(3);
  for (std::size_t r = 0; r < weights.size(); ++r)
    text << (r ? ", " : "") << "rank " << r << " " << 100.0 * weights[r] / sum << "%";
  return weights.empty() ? std::string("equal") : text.str();
}

// Test hook: a replica that drifted (its first weight moved by 1e-3).
void inject_drift(RadianceField& field) {
  auto arrays = field.state(false);
  arrays.begin()->second.front() += 1e-3f;
  field.load_state(arrays, {}, false);
}

// The first array of a checkpoint holding a NaN or inf, or "" when every value is finite.
std::string first_non_finite_array(const Checkpoint& checkpoint) {
  for (const auto& [name, values] : checkpoint.arrays)
    for (float v : values)
      if (!std::isfinite(v)) return name;
  return "";
}

}  // namespace

TrainResult train(Context& ctx, TrainConfig config, const TrainOptions& options) {
  require(!options.out_dir.empty(), "train needs an output folder");
  std::unique_ptr<Communicator> single;
  Communicator& comm = options.comm ? *options.comm : *(single = make_single_process());
  const bool writer = comm.writer();  // rank 0: the folder, the log and the messages are its alone
  namespace fs = std::filesystem;
  const fs::path out(options.out_dir);
  const fs::path checkpoint_path = out / kCheckpointFile;
  if (!options.resume && fs::exists(checkpoint_path))
    throw Error("'" + options.out_dir +
                "' already holds a trained model; pass --resume to continue it or choose another --out");
  if (options.resume && !fs::exists(checkpoint_path) && !fs::exists(previous_checkpoint_path(checkpoint_path.string())))
    throw Error("cannot resume: '" + checkpoint_path.string() + "' does not exist");

  // Scene: train split decoded fully, held-out views as configured.
  Scene scene = load_scene(config.data, scene_load_options(config, {"train", "test"}));
  require(!scene.train.empty(), "scene '" + config.data + "' has no training views");
  if (config.max_test_views > 0 && scene.test.size() > static_cast<std::size_t>(config.max_test_views))
    scene.test.resize(static_cast<std::size_t>(config.max_test_views));
  if (options.resume && config.scene_space == "auto" && fs::exists(out / kConfigFile)) {
    // A resumed run keeps its space; a model from before NDC existed has "auto" there, which meant world.
    const std::string earlier = read_model_config(out.string()).scene_space;
    config.scene_space = earlier == "auto" ? "world" : earlier;
  }
  resolve_config_from_scene(config, scene);
  if (options.on_start) options.on_start(describe_training(config, scene));
  require(config.batch_rays >= comm.size(), "batch_rays = " + std::to_string(config.batch_rays) +
                                                " gives some of the " + std::to_string(comm.size()) + " ranks no rays");

  std::unique_ptr<RunLock> lock;  // held until the run returns: no second trainer in this folder
  if (writer) {
    fs::create_directories(out);
    lock = std::make_unique<RunLock>(out.string());
    if (const int stale = lock->remove_stale_temporaries(); stale > 0)
      std::cerr << "nerfcl: removed " << stale << " unfinished temporary file(s) a killed run left in " << out.string()
                << "\n";
  }
  // A resume is the same run: checked before anything in the folder is rewritten.
  std::optional<Checkpoint> resumed;
  if (options.resume) {
    resumed = load_checkpoint_or_previous(checkpoint_path.string(), &std::cerr);
    if (!options.resume_override && resumed->meta.contains("config")) {
      const std::vector<std::string> changed =
          config.result_differences(TrainConfig::from_json(resumed->meta.at("config")));
      if (!changed.empty()) {
        std::string names;
        for (const std::string& name : changed) names += (names.empty() ? "" : ", ") + name;
        throw Error("--resume with options that change the result (" + names + " differ from the checkpoint's); " +
                    "it would not be the same run: drop them, or pass --resume-override to continue anyway");
      }
    }
  }
  DeviceSplit train_split(ctx, scene.train, "train", true, scene.background);
  std::unique_ptr<DeviceSplit> test_split;
  if (!scene.test.empty()) test_split = std::make_unique<DeviceSplit>(ctx, scene.test, "test", false, scene.background);
  // This rank's share of each global batch; with speed balancing its share may grow up to the batch.
  DataParallel parallel(comm);
  // Ranks on different kinds of device may round in the last bit differently: their grids follow rank 0's.
  parallel.set_mixed_devices(!replicas_agree(comm, text_digest(ctx.info().cache_key())));
  BatchSource batches(ctx, train_split, config, parallel.batch_share(static_cast<std::size_t>(config.batch_rays)));
  const bool balance = options.balance_by_speed && comm.size() > 1;
  const std::size_t batch = balance ? batches.global_batch() : batches.batch();  // buffers' capacity in rays
  const std::int64_t total_steps =
      config.steps > 0    ? config.steps
      : config.epochs > 0 ? static_cast<std::int64_t>(std::ceil(config.epochs * double(batches.batches_per_epoch())))
                          : std::int64_t(1) << 40;  // only the time budget ends the run

  const std::unique_ptr<NerfPipeline> owned_pipeline = make_training_pipeline(ctx, config, batch, scene.background);
  NerfPipeline& pipeline = *owned_pipeline;
  if (MarchPass* march = pipeline.march_pass(); march && config.scene_space == "contract") {
    // A contracted capture's grid spans all of space, most of it behind or beside every camera: those
    // cells never get a training ray, so they stay empty instead of holding unconstrained fog.
    OccupancyGrid& grid = march->grid();
    grid.set_seen(
        cells_seen(scene.train, grid.box(), grid.resolution(), config.near_plane, config_contraction(config)));
  }
  pipeline.set_data_parallel(&parallel);
  // Written once the device holds everything a step needs: a batch too big leaves no config behind.
  // The cameras first: a viewer that sees config.json finds the cameras beside it (train/model_cameras.h).
  if (writer) {
    // An NDC run's near/far are NDC's 0/1 and a contracted run's far is at infinity; the viewer's orbit
    // frame needs the scene's depths.
    const bool ndc = config.scene_space == "ndc" || config.scene_space == "contract";
    write_model_cameras(out.string(), model_cameras_from_scene(scene, ndc ? scene.near_plane : config.near_plane,
                                                               ndc ? scene.far_plane : config.far_plane));
    write_file_atomic((out / kConfigFile).string(), config.to_json().dump(2) + "\n");
    fs::create_directories(out / "renders");
  }

  TrainingProgress progress;
  int stop_signal = 0;  // a stop signal every rank has seen: the loop stops on it
  MetricsLog metrics((out / kMetricsFile).string());
  if (resumed) {
    progress = restore_checkpoint(*resumed, pipeline, true);
    resumed.reset();
    metrics.load_existing(progress.step);
  }

  TrainStepBuffers step_buffers(ctx, batch);

  // A periodic evaluation renders a fixed pixel lattice of each view (eval_pixels), the final one whole views.
  auto evaluate = [&](std::int64_t step, bool final) -> EvalPoint {
    EvalPoint point{step, progress.elapsed_seconds, std::nan("")};
    if (!test_split || config.eval_views == 0) return point;
    const int stride =
        final ? 1 : lattice_stride(test_split->width, test_split->height, std::size_t(config.eval_pixels));
    std::vector<RenderedView> renders;  // this rank's views: rank 0 holds the first
    const SharedScores shared = evaluate_views_across(comm, ctx, pipeline, scene.test, *test_split, config.eval_views,
                                                      false, &renders, {}, stride);
    if (shared.stop_signal != 0) {  // interrupted mid-evaluation: no score; the loop stops
      stop_signal = shared.stop_signal;
      return point;
    }
    const std::vector<ViewScore>& scores = shared.scores;
    if (writer && !renders.empty())
      write_image((out / "renders" / (step_name(step) + ".png")).string(),
                  to_image(renders.front().rgb, renders.front().width, renders.front().height));
    point.psnr = mean_psnr(scores);
    if (writer && !renders.empty()) {
      point.constant_image = is_constant_render(
          renders.front().rgb, pixel_lattice(scene.test.front().rgb, test_split->width, test_split->height, 3, stride));
      point.background_psnr = constant_image_psnr(scene.test.front().rgb, scene.background);
    }
    return point;
  };
  // "step N: held-out PSNR X dB", and while the model renders one flat image, that it does.
  auto eval_line = [&](const EvalPoint& point) {
    std::ostringstream text;
    text.precision(4);
    text << "step " << point.step << ": held-out PSNR " << point.psnr << " dB";
    if (point.constant_image)
      text << " - still a constant image (the background alone scores " << point.background_psnr << " dB)";
    return text.str();
  };
  TrainResult result;
  // Writes a checkpoint unless it holds a non-finite value; returns the array that does ("" = saved).
  // With several ranks, every rank first checks that its replica's state equals the others' (repairing
  // a drift from rank 0's), and rank 0 alone writes.
  auto repair_drift = [&](Checkpoint& state) {
    if (comm.size() == 1 || replicas_agree(comm, checkpoint_digest(state))) return;
    adopt_writer_state(comm, state);
    restore_checkpoint(state, pipeline, true);
    ++result.replica_repairs;
    if (writer)
      std::cerr << "nerfcl: the ranks' weights drifted apart by step " << progress.step
                << "; every rank now continues from rank 0's\n";
  };
  auto save = [&]() -> std::string {
    Checkpoint checkpoint = make_checkpoint(pipeline, config, progress, true);
    repair_drift(checkpoint);
    const std::string bad = first_non_finite_array(checkpoint);  // the same on every rank now
    if (writer && bad.empty()) save_checkpoint(checkpoint_path.string(), checkpoint);
    return bad;
  };
  auto write_metrics = [&]() {
    if (writer) metrics.write();
  };

  StopSignals signals;
  ProgressDisplay display(config.steps > 0 || config.epochs > 0 ? total_steps : 0, config.time_budget,
                          options.progress_bar, /*silent=*/!writer);
  double last_loss = 0, last_psnr = 0, last_eval_time = progress.elapsed_seconds;
  std::int64_t last_checkpoint_step = progress.step;
  // A checkpoint that would hold a non-finite value is not written: the run stops, naming the array.
  auto refuse_non_finite = [&](const std::string& array, std::int64_t step) {
    result.status = TrainStatus::NonFinite;
    result.message = "'" + array + "' became non-finite by step " + std::to_string(step) +
                     " (the loss was still finite); stopped. The last good checkpoint (step " +
                     std::to_string(last_checkpoint_step) + ") is kept in " + checkpoint_path.string();
  };
  std::vector<double> eval_marks = options.eval_at_seconds;
  std::sort(eval_marks.begin(), eval_marks.end());
  std::size_t next_mark = 0;
  while (next_mark < eval_marks.size() && eval_marks[next_mark] <= progress.elapsed_seconds) ++next_mark;
  double skip_rays = 0, skip_marched = 0, skip_kept = 0;  // skip_empty sample statistics of this run
  auto skip_summary = [&]() {
    std::ostringstream text;
    text.precision(3);
    if (skip_rays > 0)
      text << "; " << skip_kept / skip_rays << " samples/ray evaluated (" << skip_marched / skip_rays << " marched, "
           << double(pipeline.march_pass()->probes()) / skip_rays << " grid probes), grid "
           << 100.0 * pipeline.march_pass()->grid().occupied_fraction() << "% occupied";
    return text.str();
  };
  auto window_start = Clock::now();
  double window_rays = 0;  // rays rendered since window_start (skipping may render a prefix of a batch)

  const std::int64_t first_step = progress.step;  // of this process (a resumed run starts later)
  double balance_rays = 0, balance_seconds = 0;   // this rank's work and compute time for balance_by_speed
  while (progress.step < total_steps) {
    // A signal to any rank, at any point of the last step, stops every rank here, at the same step.
    stop_signal = std::max(stop_signal, agree_max(comm, StopSignals::requested()));
    if (stop_signal != 0 || (options.interrupt_after >= 0 && progress.step >= options.interrupt_after)) {
      result.status = TrainStatus::Interrupted;
      result.stop_signal = stop_signal;
      break;
    }
    if (config.time_budget > 0 && progress.elapsed_seconds >= config.time_budget) break;
    const auto step_start = Clock::now();
    const std::int64_t step = progress.step;

    if (step == options.inject_nan_at) inject_nan(pipeline.coarse_field());
    if (step == options.inject_nan_moments_at) inject_nan_moments(pipeline.coarse_field());
    if (step == options.inject_drift_at && comm.rank() == 1) inject_drift(pipeline.coarse_field());
    pipeline.set_loss_gradient_scale(step == options.inject_gradient_overflow_at ? 1e30f : 1.0f);
    const double sync_before = parallel.sync_seconds();
    enqueue_train_step(ctx, pipeline, train_split, batches, step_buffers, step, config.seed);
    const auto [local_loss, local_mse] = pipeline.read_loss();  // the step's one host sync
    // The loss belongs to the parameters before this step's update; the optimiser's flags say whether
    // the gradients and the updated parameters are finite.
    const std::string non_finite = std::isfinite(local_loss) ? pipeline.non_finite_parameters() : std::string();
    const std::size_t rendered = pipeline.march_pass() ? pipeline.march_pass()->rays_done() : batches.batch();
    // Every rank's step in one: the loss over the global batch, the slowest clock, any rank's flag.
    const StepLocal total =
        reduce_step(comm, {local_loss, local_mse, rendered, seconds_since(step_start), !non_finite.empty()});
    const double loss = total.loss, mse = total.mse;
    // This process's first step builds the kernels: not timed. (A resumed run measures again.)
    if (balance && step - first_step >= 1 && step - first_step <= kBalanceSteps) {
      balance_rays += double(rendered);
      balance_seconds += seconds_since(step_start) - (parallel.sync_seconds() - sync_before);
      if (step - first_step == kBalanceSteps) {
        rebalance(comm, parallel, batches, balance_rays / std::max(balance_seconds, 1e-9));
        if (writer) std::cerr << "nerfcl: batch split by measured speed: " << weights_text(parallel.weights()) << "\n";
      }
    }
    if (const MarchPass* march = pipeline.march_pass()) {
      skip_rays += double(march->rays_done());
      skip_marched += double(march->marched_samples());
      skip_kept += double(march->kept_samples());
    }

    if (!std::isfinite(loss)) {
      result.status = TrainStatus::NonFinite;
      result.message = "loss became " + std::string(std::isnan(loss) ? "NaN" : "inf") + " at step " +
                       std::to_string(step) + "; stopped. The last good checkpoint (step " +
                       std::to_string(last_checkpoint_step) + ") is kept in " + checkpoint_path.string();
      break;
    }
    if (total.non_finite) {
      result.status = TrainStatus::NonFinite;
      result.message = (non_finite.empty() ? "another rank's optimiser found a non-finite value" : non_finite) +
                       " at step " + std::to_string(step) + " (the loss was still finite); stopped. " +
                       "The last good checkpoint (step " + std::to_string(last_checkpoint_step) + ") is kept in " +
                       checkpoint_path.string();
      break;
    }
    progress.step = step + 1;
    progress.elapsed_seconds += total.seconds;  // the same on every rank, so every rank decides alike
    last_loss = loss;
    last_psnr = psnr_from_mse(mse);
    window_rays += double(total.rays);
    const double window_seconds = seconds_since(window_start);
    const double rays_per_second = window_seconds > 0 ? window_rays / window_seconds : 0;
    if (window_seconds > 5.0) {
      window_start = Clock::now();
      window_rays = 0;
    }
    display.update(progress.step, progress.elapsed_seconds, rays_per_second, loss, last_psnr, config.log_every);

    bool mark_due = false;
    while (next_mark < eval_marks.size() && progress.elapsed_seconds >= eval_marks[next_mark]) {
      mark_due = true;
      ++next_mark;
    }
    const bool eval_due =
        mark_due || (config.eval_every > 0 && progress.step % config.eval_every == 0) ||
        (config.eval_every_seconds > 0 && progress.elapsed_seconds - last_eval_time >= config.eval_every_seconds);
    const bool log_due = progress.step % config.log_every == 0;
    if (eval_due || log_due) {
      MetricsRow row{progress.step, progress.elapsed_seconds, loss, last_psnr, -1.0};
      if (eval_due) {
        const EvalPoint point = evaluate(progress.step, false);
        row.test_psnr = point.psnr;
        last_eval_time = progress.elapsed_seconds;
        result.evaluations.push_back(point);
        if (std::isfinite(row.test_psnr)) display.message(eval_line(point) + skip_summary());
        if (!std::isfinite(row.test_psnr)) row.test_psnr = -1.0;
      }
      metrics.upsert(row);
      write_metrics();
    }
    if (comm.size() > 1 && options.replica_check_every > 0 && progress.step % options.replica_check_every == 0 &&
        progress.step % config.checkpoint_every != 0) {  // (a checkpoint checks anyway)
      Checkpoint state = make_checkpoint(pipeline, config, progress, true);
      repair_drift(state);
    }
    if (progress.step % config.checkpoint_every == 0) {
      if (const std::string bad = save(); !bad.empty()) {
        refuse_non_finite(bad, step);
        break;
      }
      last_checkpoint_step = progress.step;
    }
  }
  display.finish();

  if (skip_rays > 0) {
    result.marched_per_ray = skip_marched / skip_rays;
    result.kept_per_ray = skip_kept / skip_rays;
    result.probes_per_ray = double(pipeline.march_pass()->probes()) / skip_rays;
  }
  result.steps = progress.step;
  result.elapsed_seconds = progress.elapsed_seconds;
  result.ranks = comm.size();
  result.sync_seconds = parallel.sync_seconds();
  result.wait_seconds = parallel.wait_seconds();
  result.gradient_bytes_per_step =
      parallel.gradient_bytes_sent() / double(std::max<std::int64_t>(1, progress.step - first_step));
  result.batch_weights = parallel.weights();
  result.final_train_psnr = last_psnr;
  if (result.status == TrainStatus::NonFinite) {
    write_metrics();
    return result;
  }
  // The final checkpoint, unless the loop just wrote this very step's (which would only push the older
  // one out of checkpoint.prev.bin).
  const std::string bad = last_checkpoint_step == progress.step ? std::string() : save();
  if (!bad.empty()) {
    refuse_non_finite(bad, progress.step - 1);
    write_metrics();
    return result;
  }
  if (result.status == TrainStatus::Interrupted) {
    result.test_psnr = std::nan("");
    result.message = "interrupted at step " + std::to_string(progress.step) + "; checkpoint saved to " +
                     checkpoint_path.string() + " (continue with --resume)";
    write_metrics();
    return result;
  }
  const EvalPoint final_point = evaluate(progress.step, true);
  stop_signal = std::max(stop_signal, agree_max(comm, StopSignals::requested()));
  if (const int signal = stop_signal) {
    result.status = TrainStatus::Interrupted;
    result.stop_signal = signal;
    result.test_psnr = std::nan("");
    result.message = "interrupted during the final evaluation; the trained model (step " +
                     std::to_string(progress.step) + ") is saved in " + checkpoint_path.string() +
                     " (score it with nerfcl eval)";
    write_metrics();
    return result;
  }
  result.test_psnr = final_point.psnr;
  result.evaluations.push_back(final_point);
  metrics.upsert(MetricsRow{progress.step, progress.elapsed_seconds, last_loss, last_psnr,
                            std::isfinite(result.test_psnr) ? result.test_psnr : -1.0});
  write_metrics();
  std::ostringstream text;
  text.precision(4);
  text << "trained " << progress.step << " steps in " << format_duration(progress.elapsed_seconds) << "; held-out PSNR "
       << result.test_psnr << " dB over " << config.eval_views << " view(s)" << skip_summary();
  if (final_point.constant_image)
    text << "; WARNING: it still renders a constant image (the background alone scores " << final_point.background_psnr
         << " dB): the model has not found the object";
  result.message = text.str();
  return result;
}

}  // namespace nerfcl
