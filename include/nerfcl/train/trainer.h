// nerfcl's training loop: batches of rays across the training images, the coarse + fine pipeline,
// Adam, metrics, periodic held-out PSNR, checkpoints, resume, and clean stops on SIGINT/SIGTERM/NaN.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/distributed/communicator.h"
#include "nerfcl/train/config.h"

namespace nerfcl {

struct TrainOptions {
  std::string out_dir;  // model folder: config.json, checkpoint.bin, metrics.csv, renders/
  bool resume = false;  // continue from out_dir/checkpoint.bin
  // Resuming with a config that differs from the checkpoint's in a field that changes the result
  // (TrainConfig::result_differences) is refused unless this is set: the run is then a different one.
  bool resume_override = false;
  bool progress_bar = true;           // on a terminal; plain periodic lines otherwise
  std::int64_t interrupt_after = -1;  // tests: behave as if SIGINT arrived after this step (-1: never)
  std::int64_t inject_nan_at = -1;    // tests: poison the coarse weights with NaN before this step (-1: never)
  // tests: poison the coarse network's Adam moments before this step, so its update makes the weights NaN
  // while that step's loss (computed before the update) is still finite (-1: never)
  std::int64_t inject_nan_moments_at = -1;
  // tests: scale this step's loss gradient by 1e30, so the backward pass overflows (the hash grid's
  // fixed-point accumulator raises its flag) while the step's loss is finite (-1: never)
  std::int64_t inject_gradient_overflow_at = -1;
  // tests: before this step, rank 1 of a data-parallel run nudges its first weight by 1e-3, as a replica
  // that drifted would (the next replica check must repair it) (-1: never)
  std::int64_t inject_drift_at = -1;
  // Extra held-out evaluations once training time first reaches each of these seconds (bench quality's
  // budgets: one run gives the whole PSNR-against-time curve). Evaluation time is never counted.
  std::vector<double> eval_at_seconds;
  // Data-parallel training (distributed/data_parallel.h): this process is one rank of comm; nullptr (or
  // one rank) trains alone. Every rank gets the same config; rank 0 alone writes files and prints.
  Communicator* comm = nullptr;
  // With several ranks: after kBalanceSteps steps, split each batch in proportion to each rank's
  // measured speed (devices of different speed) instead of equally. The same global batch either way.
  bool balance_by_speed = false;
  // With several ranks: also compare the replicas' weights every this many steps (0: only at
  // checkpoints and at the end); a drift is repaired by adopting rank 0's state, and said.
  std::int64_t replica_check_every = 0;
  // Called once the config is resolved from the scene, before the device holds anything: the run's
  // settings in words (train/run_description.h), for the start line.
  std::function<void(const std::string&)> on_start;
};

// Steps timed before balance_by_speed re-splits the batch.
constexpr std::int64_t kBalanceSteps = 10;

// One held-out evaluation during a run.
struct EvalPoint {
  std::int64_t step = 0;
  double seconds = 0.0;  // training time when it was taken
  double psnr = 0.0;     // mean over config.eval_views held-out views
  // The first view's render is a constant image (image_metrics.h: under a tenth of the view's contrast),
  // as a model stuck at "everything transparent" renders; and what that trivial image scores.
  bool constant_image = false;
  double background_psnr = 0.0;  // PSNR of the plain background colour against that view
};

enum class TrainStatus { Finished, Interrupted, NonFinite };

struct TrainResult {
  TrainStatus status = TrainStatus::Finished;
  std::int64_t steps = 0;              // steps completed in total (resumed steps included)
  double elapsed_seconds = 0.0;        // training time, evaluation excluded
  double final_train_psnr = 0.0;       // of the last batch (fine pass)
  double test_psnr = 0.0;              // mean over config.eval_views held-out views at the end (NaN if none)
  std::string message;                 // why it stopped, for the user
  int stop_signal = 0;                 // Interrupted by this signal (SIGINT, SIGTERM); 0: by the test hook
  std::vector<EvalPoint> evaluations;  // every held-out evaluation, in order (the final one last)
  // With skip_empty, over this run's steps: samples marched (density queries) and kept (full field
  // evaluations) per rendered ray; 0 for the dense pipeline.
  double marched_per_ray = 0.0;
  double kept_per_ray = 0.0;
  double probes_per_ray = 0.0;  // occupancy-grid density queries per rendered ray, amortised
  // Data-parallel runs: ranks, seconds this rank spent in collectives (gradient sums, ray totals, probe
  // sharing) and their host staging, gradient bytes it sent per step, and the batch weights used.
  int ranks = 1;
  double sync_seconds = 0.0;
  double wait_seconds = 0.0;  // the part of sync_seconds spent waiting for slower ranks
  double gradient_bytes_per_step = 0.0;
  std::vector<double> batch_weights;
  int replica_repairs = 0;  // times a replica check found drifted weights and adopted rank 0's
};

// Runs (or resumes) training as configured. Throws Error on bad input; returns NonFinite (and keeps
// the last good checkpoint) when the loss becomes NaN or inf, or when a checkpoint about to be written
// holds a non-finite value (named by array: "coarse.parameters", "coarse.adam_m", ...) - so no NaN
// ever reaches a checkpoint, even one the loss has not shown yet.
TrainResult train(Context& ctx, TrainConfig config, const TrainOptions& options);

}  // namespace nerfcl
