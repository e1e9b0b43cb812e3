// The time-against-error study behind `nerfcl bench quality`: each configuration trains once for the
// largest wall-clock budget, with a held-out evaluation as training time crosses each budget, so one
// run per configuration gives its whole PSNR-against-seconds curve. Writes quality.csv, quality.json
// and quality.svg (PSNR against log seconds, one line per configuration).
#pragma once

#include <cstdint>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "bench_metadata.h"
#include "nerfcl/cl/context.h"
#include "nerfcl/distributed/communicator.h"
#include "nerfcl/train/config.h"
#include "nerfcl/train/trainer.h"

namespace nerfcl::app {

// A scene of the study's standard set: a bundled folder and how it is loaded. None of them but lego
// was used to choose the defaults (see data/README.md for how each was made).
struct QualityScene {
  std::string name;         // "lego", "lego-black", ...
  std::string data;         // path relative to the source tree
  int downscale = 1;        // box filter at load
  std::string background;   // "" keeps the configuration's; else "white" / "black"
  std::string scene_space;  // "" keeps the configuration's; else "world" / "ndc" / "contract"
};
const std::vector<QualityScene>& quality_scenes();
// The named scene, or Error listing the known names.
const QualityScene& find_quality_scene(const std::string& name);
// config retargeted at scene (data, downscale, background).
TrainConfig on_scene(TrainConfig config, const QualityScene& scene);

// One configuration of the study, under the name its rows, folder and plot line carry.
struct QualityEntry {
  std::string label;
  TrainConfig config;
};

// The held-out evaluation taken when a configuration's training time first reached budget_s.
struct QualityRow {
  std::string config;     // QualityEntry::label
  double budget_s = 0.0;  // the budget mark
  double seconds = 0.0;   // training time when evaluated (>= budget_s: a step is not cut short)
  std::int64_t steps = 0;
  double psnr_db = 0.0;  // mean over config.eval_views held-out views
  // Network evaluations per ray over the run: N_c (+ N_c + N_f for the fine network) when dense; with
  // skip_empty the kept samples (full field), the marched ones when early termination queries their
  // density, and the occupancy grid's probes, amortised.
  double evals_per_ray = 0.0;
  bool constant_image = false;  // the evaluated render was a constant image (the model had not found the object)
};

// Network evaluations per ray of a finished run (see QualityRow::evals_per_ray).
double evaluations_per_ray(const TrainConfig& config, const TrainResult& result);

// "a, b,c" -> {"a", "b", "c"}; an empty list or item throws Error naming `what`.
std::vector<std::string> split_list(const std::string& text, const std::string& what);
// "20,45,100" -> ascending, duplicates dropped; throws Error for an empty list, a word that is not a
// number, or a budget that is not finite and positive.
std::vector<double> parse_budgets(const std::string& text);
// Labels of preset names or config paths: the name itself, or the file's stem ("runs/fast.json" ->
// "fast"); a repeated label gets "-2", "-3", ...
std::vector<std::string> quality_labels(const std::vector<std::string>& names_or_paths);

// config as the study trains it: time_budget = max_budget, no step or epoch limit, no periodic
// evaluation (only the budget marks and the final one), no checkpoints before the end.
TrainConfig quality_train_config(TrainConfig config, double max_budget);

// Rows of one run: for each budget (ascending) the first evaluation at or after it; at the largest
// budget the final evaluation. Budgets the run never reached (it was interrupted) have no row.
std::vector<QualityRow> quality_rows(const std::string& label, const std::vector<double>& budgets,
                                     const std::vector<EvalPoint>& evaluations);

// The result files' text. CSV: metadata comment lines, then "config,budget_s,seconds,steps,psnr_db,evals_per_ray".
std::string quality_csv(const BenchMetadata& meta, const std::vector<QualityRow>& rows);
nlohmann::json quality_json(const BenchMetadata& meta, const std::vector<double>& budgets,
                            const std::vector<QualityRow>& rows);
// PSNR (y) against training seconds (x, log axis), one polyline per configuration in first-row order.
std::string quality_svg(const BenchMetadata& meta, const std::vector<QualityRow>& rows);
// Aligned table for the terminal.
std::string format_quality_table(const std::vector<QualityRow>& rows);

struct QualityStudy {
  std::vector<QualityEntry> entries;
  std::vector<double> budgets;  // ascending, positive (parse_budgets)
  std::string out_dir;          // OUT/<label>/ per configuration, OUT/quality.{csv,json,svg}
  std::ostream* log = nullptr;  // one line per configuration started and finished
  // Under mpirun: every run trains data-parallel and shares its evaluations over these ranks; rank 0
  // alone logs and writes the result files (nullptr: this process alone).
  Communicator* comm = nullptr;
};

struct QualityResult {
  BenchMetadata meta;
  std::vector<QualityRow> rows;
  TrainStatus status = TrainStatus::Finished;  // of the last run; the study stops at the first that does not finish
  std::string message;                         // why it stopped early ("" when every run finished)
};

// Trains every entry in turn on ctx and rewrites the three result files (atomically) after each, so
// an interrupted study keeps what it measured. Throws Error before training anything when an entry's
// folder already holds a model, and when a run cannot score held-out views (the scene has none).
QualityResult run_quality_study(Context& ctx, const QualityStudy& study);

// Writes OUT/quality.csv, quality.json and quality.svg.
void write_quality_outputs(const std::string& out_dir, const QualityResult& result, const std::vector<double>& budgets);

}  // namespace nerfcl::app
