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
#include "nerfcl/train/memory_plan.h"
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

// One run of train(), phase by phase: each member function below is one phase, in the order train() calls
// them. The state the phases share (the scene, the device's buffers, the progress) lives here.
class TrainingRun {
 public:
  TrainingRun(Context& ctx, TrainConfig config, const TrainOptions& options)
      : ctx_(ctx),
        options_(options),
        config_(std::move(config)),
        comm_(options.comm ? *options.comm : *(single_ = make_single_process())),
        writer_(comm_.writer()),
        out_(options.out_dir),
        checkpoint_path_(out_ / kCheckpointFile),
        metrics_((out_ / kMetricsFile).string()) {}

  void check_folder() const;
  void load_scene();
  void take_folder();
  void check_resume();
  void build_device_state();
  void write_model_description() const;
  void restore();
  void train_steps();
  TrainResult finish();

 private:
  Context& ctx_;
  const TrainOptions& options_;
  TrainConfig config_;
  std::unique_ptr<Communicator> single_;
  Communicator& comm_;
  const bool writer_;  // rank 0: the folder, the log and the messages are its alone
  const std::filesystem::path out_, checkpoint_path_;
  MetricsLog metrics_;
  Scene scene_;
  std::unique_ptr<RunLock> lock_;  // held until the run returns: no second trainer in this folder
  std::optional<Checkpoint> resumed_;
  std::unique_ptr<DeviceSplit> train_split_, test_split_;
  std::unique_ptr<DataParallel> parallel_;
  std::unique_ptr<BatchSource> batches_;
  bool balance_ = false;
  std::int64_t total_steps_ = 0;
  std::unique_ptr<NerfPipeline> pipeline_;
  std::unique_ptr<TrainStepBuffers> step_buffers_;
  TrainingProgress progress_;
  int stop_signal_ = 0;  // a stop signal every rank has seen: the loop stops on it
  TrainResult result_;
  std::int64_t first_step_ = 0;  // of this process (a resumed run starts later)
  std::int64_t last_checkpoint_step_ = 0;
  double last_loss_ = 0, last_psnr_ = 0, last_eval_time_ = 0;
  std::vector<double> eval_marks_;
  std::size_t next_mark_ = 0;
  double skip_rays_ = 0, skip_marched_ = 0, skip_kept_ = 0;  // skip_empty sample statistics of this run
  double balance_rays_ = 0, balance_seconds_ = 0;            // this rank's work and compute time for balance_by_speed

  bool train_one_step(ProgressDisplay& display, Clock::time_point& window_start, double& window_rays);
  void log_and_evaluate(ProgressDisplay& display, double loss);
  EvalPoint evaluate(std::int64_t step, bool final);
  std::string eval_line(const EvalPoint& point) const;
  std::string skip_summary() const;
  void repair_drift(Checkpoint& state);
  std::string save();
  void refuse_non_finite(const std::string& array, std::int64_t step);
  void write_metrics() {
    if (writer_) metrics_.write();
  }
};

void TrainingRun::check_folder() const {
  namespace fs = std::filesystem;
  require(!options_.out_dir.empty(), "train needs an output folder");
  if (!options_.resume && fs::exists(checkpoint_path_))
    throw Error("'" + options_.out_dir +
                "' already holds a trained model; pass --resume to continue it or choose another --out");
  if (options_.resume && !fs::exists(checkpoint_path_) &&
      !fs::exists(previous_checkpoint_path(checkpoint_path_.string())))
    throw Error("cannot resume: '" + checkpoint_path_.string() + "' does not exist");
}

// The scene (the train split decoded fully, held-out views as configured), the config resolved from it,
// the start line, and the device memory it needs checked before the device holds anything.
void TrainingRun::load_scene() {
  scene_ = nerfcl::load_scene(config_.data, scene_load_options(config_, {"train", "test"}));
  require(!scene_.train.empty(), "scene '" + config_.data + "' has no training views");
  if (config_.max_test_views > 0 && scene_.test.size() > static_cast<std::size_t>(config_.max_test_views))
    scene_.test.resize(static_cast<std::size_t>(config_.max_test_views));
  if (options_.resume && config_.scene_space == "auto" && std::filesystem::exists(out_ / kConfigFile)) {
    // A resumed run keeps its space; a model from before NDC existed has "auto" there, which meant world.
    const std::string earlier = read_model_config(out_.string()).scene_space;
    config_.scene_space = earlier == "auto" ? "world" : earlier;
  }
  resolve_config_from_scene(config_, scene_);
  const MemoryPlan memory = plan_training_memory(config_, scene_);
  if (options_.on_start)
    options_.on_start(describe_training(config_, scene_) + "; device memory about " + memory.describe());
  require_plan_fits(memory, ctx_.info(), config_);
  require(config_.batch_rays >= comm_.size(), "batch_rays = " + std::to_string(config_.batch_rays) +
                                                  " gives some of the " + std::to_string(comm_.size()) +
                                                  " ranks no rays");
}

void TrainingRun::take_folder() {
  if (!writer_) return;
  std::filesystem::create_directories(out_);
  lock_ = std::make_unique<RunLock>(out_.string());
  if (const int stale = lock_->remove_stale_temporaries(); stale > 0)
    std::cerr << "nerfcl: removed " << stale << " unfinished temporary file(s) a killed run left in " << out_.string()
              << "\n";
}

// A resume is the same run: checked before anything in the folder is rewritten.
void TrainingRun::check_resume() {
  if (!options_.resume) return;
  resumed_ = load_checkpoint_or_previous(checkpoint_path_.string(), &std::cerr);
  if (options_.resume_override || !resumed_->meta.contains("config")) return;
  const std::vector<std::string> changed =
      config_.result_differences(TrainConfig::from_json(resumed_->meta.at("config")));
  if (changed.empty()) return;
  std::string names;
  for (const std::string& name : changed) names += (names.empty() ? "" : ", ") + name;
  throw Error("--resume with options that change the result (" + names + " differ from the checkpoint's); " +
              "it would not be the same run: drop them, or pass --resume-override to continue anyway");
}

// The splits, this rank's share of the batches, the pipeline, and a contracted grid's unseen cells.
void TrainingRun::build_device_state() {
  train_split_ = std::make_unique<DeviceSplit>(ctx_, scene_.train, "train", true, scene_.background);
  if (!scene_.test.empty())
    test_split_ = std::make_unique<DeviceSplit>(ctx_, scene_.test, "test", false, scene_.background);
  // This rank's share of each global batch; with speed balancing its share may grow up to the batch.
  parallel_ = std::make_unique<DataParallel>(comm_);
  // Ranks on different kinds of device may round in the last bit differently: their grids follow rank 0's.
  parallel_->set_mixed_devices(!replicas_agree(comm_, text_digest(ctx_.info().cache_key())));
  batches_ = std::make_unique<BatchSource>(ctx_, *train_split_, config_,
                                           parallel_->batch_share(static_cast<std::size_t>(config_.batch_rays)));
  balance_ = options_.balance_by_speed && comm_.size() > 1;
  const std::size_t batch = balance_ ? batches_->global_batch() : batches_->batch();  // buffers' capacity in rays
  total_steps_ = config_.steps > 0 ? config_.steps
                 : config_.epochs > 0
                     ? static_cast<std::int64_t>(std::ceil(config_.epochs * double(batches_->batches_per_epoch())))
                     : std::int64_t(1) << 40;  // only the time budget ends the run
  pipeline_ = make_training_pipeline(ctx_, config_, batch, scene_.background);
  if (MarchPass* march = pipeline_->march_pass(); march && config_.scene_space == "contract") {
    // A contracted capture's grid spans all of space, most of it behind or beside every camera: those
    // cells never get a training ray, so they stay empty instead of holding unconstrained fog.
    OccupancyGrid& grid = march->grid();
    grid.set_seen(
        cells_seen(scene_.train, grid.box(), grid.resolution(), config_.near_plane, config_contraction(config_)));
  }
  pipeline_->set_data_parallel(parallel_.get());
  step_buffers_ = std::make_unique<TrainStepBuffers>(ctx_, batch);
}

// Written once the device holds everything a step needs: a batch too big leaves no config behind. The
// cameras first: a viewer that sees config.json finds the cameras beside it (train/model_cameras.h).
void TrainingRun::write_model_description() const {
  if (!writer_) return;
  // An NDC run's near/far are NDC's 0/1 and a contracted run's far is at infinity; the viewer's orbit
  // frame needs the scene's depths.
  const bool ndc = config_.scene_space == "ndc" || config_.scene_space == "contract";
  write_model_cameras(out_.string(), model_cameras_from_scene(scene_, ndc ? scene_.near_plane : config_.near_plane,
                                                              ndc ? scene_.far_plane : config_.far_plane));
  write_file_atomic((out_ / kConfigFile).string(), config_.to_json().dump(2) + "\n");
  std::filesystem::create_directories(out_ / "renders");
}

void TrainingRun::restore() {
  if (resumed_) {
    progress_ = restore_checkpoint(*resumed_, *pipeline_, true);
    resumed_.reset();
    metrics_.load_existing(progress_.step);
  }
  first_step_ = last_checkpoint_step_ = progress_.step;
  last_eval_time_ = progress_.elapsed_seconds;
  eval_marks_ = options_.eval_at_seconds;
  std::sort(eval_marks_.begin(), eval_marks_.end());
  while (next_mark_ < eval_marks_.size() && eval_marks_[next_mark_] <= progress_.elapsed_seconds) ++next_mark_;
}

// A periodic evaluation renders a fixed pixel lattice of each view (eval_pixels), the final one whole views.
EvalPoint TrainingRun::evaluate(std::int64_t step, bool final) {
  EvalPoint point{step, progress_.elapsed_seconds, std::nan("")};
  if (!test_split_ || config_.eval_views == 0) return point;
  const DeviceSplit& split = *test_split_;
  const int stride = final ? 1 : lattice_stride(split.width, split.height, std::size_t(config_.eval_pixels));
  std::vector<RenderedView> renders;  // this rank's views: rank 0 holds the first
  const SharedScores shared = evaluate_views_across(comm_, ctx_, *pipeline_, scene_.test, split, config_.eval_views,
                                                    false, &renders, {}, stride);
  if (shared.stop_signal != 0) {  // interrupted mid-evaluation: no score; the loop stops
    stop_signal_ = shared.stop_signal;
    return point;
  }
  if (writer_ && !renders.empty())
    write_image((out_ / "renders" / (step_name(step) + ".png")).string(),
                to_image(renders.front().rgb, renders.front().width, renders.front().height));
  point.psnr = mean_psnr(shared.scores);
  if (writer_ && !renders.empty()) {
    point.constant_image = is_constant_render(
        renders.front().rgb, pixel_lattice(scene_.test.front().rgb, split.width, split.height, 3, stride));
    point.background_psnr = constant_image_psnr(scene_.test.front().rgb, scene_.background);
  }
  return point;
}

// "step N: held-out PSNR X dB", and while the model renders one flat image, that it does.
std::string TrainingRun::eval_line(const EvalPoint& point) const {
  std::ostringstream text;
  text.precision(4);
  text << "step " << point.step << ": held-out PSNR " << point.psnr << " dB";
  if (point.constant_image)
    text << " - still a constant image (the background alone scores " << point.background_psnr << " dB)";
  return text.str();
}

std::string TrainingRun::skip_summary() const {
  std::ostringstream text;
  text.precision(3);
  if (skip_rays_ > 0)
    text << "; " << skip_kept_ / skip_rays_ << " samples/ray evaluated (" << skip_marched_ / skip_rays_ << " marched, "
         << double(pipeline_->march_pass()->probes()) / skip_rays_ << " grid probes), grid "
         << 100.0 * pipeline_->march_pass()->grid().occupied_fraction() << "% occupied";
  return text.str();
}

// With several ranks, every rank first checks that its replica's state equals the others' (repairing a
// drift from rank 0's).
void TrainingRun::repair_drift(Checkpoint& state) {
  if (comm_.size() == 1 || replicas_agree(comm_, checkpoint_digest(state))) return;
  adopt_writer_state(comm_, state);
  restore_checkpoint(state, *pipeline_, true);
  ++result_.replica_repairs;
  if (writer_)
    std::cerr << "nerfcl: the ranks' weights drifted apart by step " << progress_.step
              << "; every rank now continues from rank 0's\n";
}

// Writes a checkpoint unless it holds a non-finite value; returns the array that does ("" = saved). Rank 0
// alone writes.
std::string TrainingRun::save() {
  Checkpoint checkpoint = make_checkpoint(*pipeline_, config_, progress_, true);
  repair_drift(checkpoint);
  const std::string bad = first_non_finite_array(checkpoint);  // the same on every rank now
  if (writer_ && bad.empty()) save_checkpoint(checkpoint_path_.string(), checkpoint);
  return bad;
}

// A checkpoint that would hold a non-finite value is not written: the run stops, naming the array.
void TrainingRun::refuse_non_finite(const std::string& array, std::int64_t step) {
  result_.status = TrainStatus::NonFinite;
  result_.message = "'" + array + "' became non-finite by step " + std::to_string(step) +
                    " (the loss was still finite); stopped. The last good checkpoint (step " +
                    std::to_string(last_checkpoint_step_) + ") is kept in " + checkpoint_path_.string();
}

void TrainingRun::train_steps() {
  ProgressDisplay display(config_.steps > 0 || config_.epochs > 0 ? total_steps_ : 0, config_.time_budget,
                          options_.progress_bar, /*silent=*/!writer_);
  auto window_start = Clock::now();
  double window_rays = 0;  // rays rendered since window_start (skipping may render a prefix of a batch)
  while (progress_.step < total_steps_) {
    // A signal to any rank, at any point of the last step, stops every rank here, at the same step.
    stop_signal_ = std::max(stop_signal_, agree_max(comm_, StopSignals::requested()));
    if (stop_signal_ != 0 || (options_.interrupt_after >= 0 && progress_.step >= options_.interrupt_after)) {
      result_.status = TrainStatus::Interrupted;
      result_.stop_signal = stop_signal_;
      break;
    }
    if (config_.time_budget > 0 && progress_.elapsed_seconds >= config_.time_budget) break;
    if (!train_one_step(display, window_start, window_rays)) break;
  }
  display.finish();
}

// One step, its checks, its log line, evaluation and checkpoint; false when the run must stop.
bool TrainingRun::train_one_step(ProgressDisplay& display, Clock::time_point& window_start, double& window_rays) {
  const auto step_start = Clock::now();
  const std::int64_t step = progress_.step;
  NerfPipeline& pipeline = *pipeline_;
  if (step == options_.inject_nan_at) inject_nan(pipeline.coarse_field());
  if (step == options_.inject_nan_moments_at) inject_nan_moments(pipeline.coarse_field());
  if (step == options_.inject_drift_at && comm_.rank() == 1) inject_drift(pipeline.coarse_field());
  pipeline.set_loss_gradient_scale(step == options_.inject_gradient_overflow_at ? 1e30f : 1.0f);
  const double sync_before = parallel_->sync_seconds();
  enqueue_train_step(ctx_, pipeline, *train_split_, *batches_, *step_buffers_, step, config_.seed);
  const auto [local_loss, local_mse] = pipeline.read_loss();  // the step's one host sync
  // The loss belongs to the parameters before this step's update; the optimiser's flags say whether
  // the gradients and the updated parameters are finite.
  const std::string non_finite = std::isfinite(local_loss) ? pipeline.non_finite_parameters() : std::string();
  const std::size_t rendered = pipeline.march_pass() ? pipeline.march_pass()->rays_done() : batches_->batch();
  // Every rank's step in one: the loss over the global batch, the slowest clock, any rank's flag.
  const StepLocal total =
      reduce_step(comm_, {local_loss, local_mse, rendered, seconds_since(step_start), !non_finite.empty()});
  // This process's first step builds the kernels: not timed. (A resumed run measures again.)
  if (balance_ && step - first_step_ >= 1 && step - first_step_ <= kBalanceSteps) {
    balance_rays_ += double(rendered);
    balance_seconds_ += seconds_since(step_start) - (parallel_->sync_seconds() - sync_before);
    if (step - first_step_ == kBalanceSteps) {
      rebalance(comm_, *parallel_, *batches_, balance_rays_ / std::max(balance_seconds_, 1e-9));
      if (writer_) std::cerr << "nerfcl: batch split by measured speed: " << weights_text(parallel_->weights()) << "\n";
    }
  }
  if (const MarchPass* march = pipeline.march_pass()) {
    skip_rays_ += double(march->rays_done());
    skip_marched_ += double(march->marched_samples());
    skip_kept_ += double(march->kept_samples());
  }
  auto kept_in = [&] {
    return "The last good checkpoint (step " + std::to_string(last_checkpoint_step_) + ") is kept in " +
           checkpoint_path_.string();
  };
  if (!std::isfinite(total.loss)) {
    result_.status = TrainStatus::NonFinite;
    result_.message = "loss became " + std::string(std::isnan(total.loss) ? "NaN" : "inf") + " at step " +
                      std::to_string(step) + "; stopped. " + kept_in();
    return false;
  }
  if (total.non_finite) {
    result_.status = TrainStatus::NonFinite;
    result_.message = (non_finite.empty() ? "another rank's optimiser found a non-finite value" : non_finite) +
                      " at step " + std::to_string(step) + " (the loss was still finite); stopped. " + kept_in();
    return false;
  }
  progress_.step = step + 1;
  progress_.elapsed_seconds += total.seconds;  // the same on every rank, so every rank decides alike
  last_loss_ = total.loss;
  last_psnr_ = psnr_from_mse(total.mse);
  window_rays += double(total.rays);
  const double window_seconds = seconds_since(window_start);
  const double rays_per_second = window_seconds > 0 ? window_rays / window_seconds : 0;
  if (window_seconds > 5.0) {
    window_start = Clock::now();
    window_rays = 0;
  }
  display.update(progress_.step, progress_.elapsed_seconds, rays_per_second, total.loss, last_psnr_, config_.log_every);
  log_and_evaluate(display, total.loss);
  if (comm_.size() > 1 && options_.replica_check_every > 0 && progress_.step % options_.replica_check_every == 0 &&
      progress_.step % config_.checkpoint_every != 0) {  // (a checkpoint checks anyway)
    Checkpoint state = make_checkpoint(pipeline, config_, progress_, true);
    repair_drift(state);
  }
  if (progress_.step % config_.checkpoint_every == 0) {
    if (const std::string bad = save(); !bad.empty()) {
      refuse_non_finite(bad, step);
      return false;
    }
    last_checkpoint_step_ = progress_.step;
  }
  return true;
}

// The metrics row when one is due, with a held-out evaluation when that is due too.
void TrainingRun::log_and_evaluate(ProgressDisplay& display, double loss) {
  bool mark_due = false;
  while (next_mark_ < eval_marks_.size() && progress_.elapsed_seconds >= eval_marks_[next_mark_]) {
    mark_due = true;
    ++next_mark_;
  }
  const bool eval_due =
      mark_due || (config_.eval_every > 0 && progress_.step % config_.eval_every == 0) ||
      (config_.eval_every_seconds > 0 && progress_.elapsed_seconds - last_eval_time_ >= config_.eval_every_seconds);
  const bool log_due = progress_.step % config_.log_every == 0;
  if (!eval_due && !log_due) return;
  MetricsRow row{progress_.step, progress_.elapsed_seconds, loss, last_psnr_, -1.0};
  if (eval_due) {
    const EvalPoint point = evaluate(progress_.step, false);
    row.test_psnr = point.psnr;
    last_eval_time_ = progress_.elapsed_seconds;
    result_.evaluations.push_back(point);
    if (std::isfinite(row.test_psnr)) display.message(eval_line(point) + skip_summary());
    if (!std::isfinite(row.test_psnr)) row.test_psnr = -1.0;
  }
  metrics_.upsert(row);
  write_metrics();
}

// The run's statistics, the final checkpoint and evaluation, and the message for the user.
TrainResult TrainingRun::finish() {
  if (skip_rays_ > 0) {
    result_.marched_per_ray = skip_marched_ / skip_rays_;
    result_.kept_per_ray = skip_kept_ / skip_rays_;
    result_.probes_per_ray = double(pipeline_->march_pass()->probes()) / skip_rays_;
  }
  result_.steps = progress_.step;
  result_.elapsed_seconds = progress_.elapsed_seconds;
  result_.ranks = comm_.size();
  result_.sync_seconds = parallel_->sync_seconds();
  result_.wait_seconds = parallel_->wait_seconds();
  result_.gradient_bytes_per_step =
      parallel_->gradient_bytes_sent() / double(std::max<std::int64_t>(1, progress_.step - first_step_));
  result_.batch_weights = parallel_->weights();
  result_.final_train_psnr = last_psnr_;
  if (result_.status == TrainStatus::NonFinite) {
    write_metrics();
    return result_;
  }
  // The final checkpoint, unless the loop just wrote this very step's (which would only push the older
  // one out of checkpoint.prev.bin).
  const std::string bad = last_checkpoint_step_ == progress_.step ? std::string() : save();
  if (!bad.empty()) {
    refuse_non_finite(bad, progress_.step - 1);
    write_metrics();
    return result_;
  }
  if (result_.status == TrainStatus::Interrupted) {
    result_.test_psnr = std::nan("");
    result_.message = "interrupted at step " + std::to_string(progress_.step) + "; checkpoint saved to " +
                      checkpoint_path_.string() + " (continue with --resume)";
    write_metrics();
    return result_;
  }
  const EvalPoint final_point = evaluate(progress_.step, true);
  stop_signal_ = std::max(stop_signal_, agree_max(comm_, StopSignals::requested()));
  if (const int signal = stop_signal_) {
    result_.status = TrainStatus::Interrupted;
    result_.stop_signal = signal;
    result_.test_psnr = std::nan("");
    result_.message = "interrupted during the final evaluation; the trained model (step " +
                      std::to_string(progress_.step) + ") is saved in " + checkpoint_path_.string() +
                      " (score it with nerfcl eval)";
    write_metrics();
    return result_;
  }
  result_.test_psnr = final_point.psnr;
  result_.evaluations.push_back(final_point);
  metrics_.upsert(MetricsRow{progress_.step, progress_.elapsed_seconds, last_loss_, last_psnr_,
                             std::isfinite(result_.test_psnr) ? result_.test_psnr : -1.0});
  write_metrics();
  std::ostringstream text;
  text.precision(4);
  text << "trained " << progress_.step << " steps in " << format_duration(progress_.elapsed_seconds)
       << "; held-out PSNR " << result_.test_psnr << " dB over " << config_.eval_views << " view(s)" << skip_summary();
  if (final_point.constant_image)
    text << "; WARNING: it still renders a constant image (the background alone scores " << final_point.background_psnr
         << " dB): the model has not found the object";
  result_.message = text.str();
  return result_;
}

}  // namespace

TrainResult train(Context& ctx, TrainConfig config, const TrainOptions& options) {
  TrainingRun run(ctx, std::move(config), options);
  run.check_folder();
  run.load_scene();
  run.take_folder();
  run.check_resume();
  run.build_device_state();
  run.write_model_description();
  run.restore();
  // From here on Ctrl-C / SIGTERM finishes the step (or the final evaluation's view), saves and returns.
  const StopSignals signals;
  run.train_steps();
  return run.finish();
}

}  // namespace nerfcl
