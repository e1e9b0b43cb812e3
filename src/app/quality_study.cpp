// The quality study (see quality_study.h): one time-budgeted training per configuration, rows from
// its evaluations at the budget marks, and the CSV / JSON / SVG result files.
#include "quality_study.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <ostream>
#include <sstream>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/util/error.h"
#include "svg_plot.h"

namespace nerfcl::app {

namespace {

std::string trim(const std::string& text) {
  const auto first = text.find_first_not_of(" \t");
  if (first == std::string::npos) return "";
  return text.substr(first, text.find_last_not_of(" \t") - first + 1);
}

// A CSV field, quoted when it holds a separator, quote or line break.
std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\n\r") == std::string::npos) return text;
  std::string out = "\"";
  for (char c : text) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string number(double value, int decimals) {
  if (!std::isfinite(value)) return "nan";
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  return text;
}

}  // namespace

const std::vector<QualityScene>& quality_scenes() {
  // How each was made: data/README.md.
  static const std::vector<QualityScene> scenes = {
      {"lego", "data/lego_100", 1, "", ""},                  // the scene the defaults were first fitted to
      {"lego-black", "data/lego_100", 1, "black", ""},       // the same on black
      {"lego-zoomout", "data/lego_zoomout_100", 1, "", ""},  // the object covers ~12% of the view
      {"chair", "data/chair_100", 1, "", ""},
      {"thin", "data/thin_100", 1, "", ""},         // analytic thin dark rods, ~4% of the view
      {"fern", "data/fern", 3, "", ""},             // real photographs, forward-facing, no alpha (NDC by the auto rule)
      {"fern-world", "data/fern", 3, "", "world"},  // the same in world space, the path before NDC
      // Users' captures, read in their own formats from the shared data (not shipped: 26 MiB of photos).
      // 360-degree captures: contracted by the auto rule; the -world twins are the path before contraction.
      {"fox", "../shared/data/captures/fox", 8, "", ""},  // transforms.json, OPENCV lens, 50 phone photos
      {"fox-world", "../shared/data/captures/fox", 8, "", "world"},
      {"beer", "../shared/data/captures/beer_colmap", 8, "", ""},  // COLMAP binary model, 71 photos around a bottle
      {"beer-world", "../shared/data/captures/beer_colmap", 8, "", "world"},
  };
  return scenes;
}

const QualityScene& find_quality_scene(const std::string& name) {
  std::string known;
  for (const QualityScene& scene : quality_scenes()) {
    if (scene.name == name) return scene;
    known += (known.empty() ? "" : ", ") + scene.name;
  }
  throw Error("--scenes: no scene '" + name + "' (known: " + known + ")");
}

TrainConfig on_scene(TrainConfig config, const QualityScene& scene) {
  config.data = scene.data;
  config.downscale = scene.downscale;
  if (!scene.background.empty()) config.background = scene.background;
  if (!scene.scene_space.empty()) config.scene_space = scene.scene_space;
  return config;
}

std::vector<std::string> split_list(const std::string& text, const std::string& what) {
  std::vector<std::string> items;
  if (trim(text).empty()) throw Error(what + ": the list is empty");
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) {
    item = trim(item);
    if (item.empty()) throw Error(what + ": empty item in '" + text + "'");
    items.push_back(item);
  }
  if (!text.empty() && text.back() == ',') throw Error(what + ": empty item in '" + text + "'");
  return items;
}

std::vector<double> parse_budgets(const std::string& text) {
  std::vector<double> budgets;
  for (const std::string& word : split_list(text, "--budgets")) {
    double value = 0.0;
    std::size_t used = 0;
    try {
      value = std::stod(word, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != word.size()) throw Error("--budgets: '" + word + "' is not a number of seconds");
    if (!std::isfinite(value) || value <= 0)
      throw Error("--budgets: " + word + " is not a positive, finite number of seconds");
    budgets.push_back(value);
  }
  std::sort(budgets.begin(), budgets.end());
  budgets.erase(std::unique(budgets.begin(), budgets.end()), budgets.end());
  return budgets;
}

std::vector<std::string> quality_labels(const std::vector<std::string>& names_or_paths) {
  namespace fs = std::filesystem;
  std::vector<std::string> labels;
  for (const std::string& name : names_or_paths) {
    const fs::path path(name);
    const bool is_path = name.find('/') != std::string::npos || path.extension() == ".json";
    const std::string base = is_path ? path.stem().string() : name;
    std::string label = base;
    for (int i = 2; std::find(labels.begin(), labels.end(), label) != labels.end(); ++i)
      label = base + "-" + std::to_string(i);
    labels.push_back(label);
  }
  return labels;
}

TrainConfig quality_train_config(TrainConfig config, double max_budget) {
  config.time_budget = max_budget;
  config.steps = 0;
  config.epochs = 0;
  config.eval_every = 0;
  config.eval_every_seconds = 0;
  config.checkpoint_every = std::int64_t(1) << 40;  // the checkpoint at the end only
  return config;
}

std::vector<QualityRow> quality_rows(const std::string& label, const std::vector<double>& budgets,
                                     const std::vector<EvalPoint>& evaluations) {
  std::vector<QualityRow> rows;
  if (evaluations.empty()) return rows;
  const double largest = budgets.empty() ? 0.0 : *std::max_element(budgets.begin(), budgets.end());
  for (double budget : budgets) {
    const EvalPoint* chosen = nullptr;
    if (budget == largest && evaluations.back().seconds >= budget) {
      chosen = &evaluations.back();  // the final evaluation
    } else {
      for (const EvalPoint& e : evaluations)
        if (e.seconds >= budget) {
          chosen = &e;
          break;
        }
    }
    if (chosen)
      rows.push_back(
          QualityRow{label, budget, chosen->seconds, chosen->step, chosen->psnr, 0.0, chosen->constant_image});
  }
  return rows;
}

double evaluations_per_ray(const TrainConfig& config, const TrainResult& result) {
  // Skipping: full evaluations at kept samples, plus density queries at every marched sample when early
  // termination runs a density pass, plus the grid updates' probes.
  if (config.skip_empty)
    return result.kept_per_ray + (config.early_termination > 0 ? result.marched_per_ray : 0.0) + result.probes_per_ray;
  const double coarse = config.coarse_samples;
  return config.hierarchical ? coarse + coarse + config.fine_samples : coarse;
}

std::string quality_csv(const BenchMetadata& meta, const std::vector<QualityRow>& rows) {
  std::string out = meta.csv_comments() + "config,budget_s,seconds,steps,psnr_db,evals_per_ray,constant_image\n";
  for (const QualityRow& r : rows)
    out += csv_field(r.config) + "," + number(r.budget_s, 3) + "," + number(r.seconds, 3) + "," +
           std::to_string(r.steps) + "," + number(r.psnr_db, 4) + "," + number(r.evals_per_ray, 2) + "," +
           (r.constant_image ? "1" : "0") + "\n";
  return out;
}

nlohmann::json quality_json(const BenchMetadata& meta, const std::vector<double>& budgets,
                            const std::vector<QualityRow>& rows) {
  nlohmann::json json = meta.to_json();
  json["budgets_s"] = budgets;
  json["timing"] = "training wall-clock seconds, held-out evaluation excluded";
  nlohmann::json list = nlohmann::json::array();
  for (const QualityRow& r : rows)
    list.push_back({{"config", r.config},
                    {"budget_s", r.budget_s},
                    {"seconds", r.seconds},
                    {"steps", r.steps},
                    {"psnr_db", std::isfinite(r.psnr_db) ? nlohmann::json(r.psnr_db) : nlohmann::json()},
                    {"evals_per_ray", r.evals_per_ray},
                    {"constant_image", r.constant_image}});
  json["rows"] = list;
  return json;
}

std::string quality_svg(const BenchMetadata& meta, const std::vector<QualityRow>& rows) {
  Plot plot;
  plot.title = "Held-out PSNR against training time on " + meta.device;
  plot.x = PlotAxis{"training time (s, log scale)", true};
  plot.y = PlotAxis{"held-out PSNR (dB)", false};
  for (const QualityRow& r : rows) {
    auto it =
        std::find_if(plot.series.begin(), plot.series.end(), [&](const PlotSeries& s) { return s.label == r.config; });
    if (it == plot.series.end()) it = plot.series.insert(plot.series.end(), PlotSeries{r.config, {}});
    // Budgets reached by the same evaluation (one long step crossed several) give one point.
    if (it->points.empty() || it->points.back()[0] != r.seconds) it->points.push_back({r.seconds, r.psnr_db});
  }
  return render_svg(plot);
}

std::string format_quality_table(const std::vector<QualityRow>& rows) {
  std::size_t width = 6;
  for (const QualityRow& r : rows) width = std::max(width, r.config.size());
  std::ostringstream out;
  out << std::left << std::setw(int(width)) << "config" << std::right << std::setw(10) << "budget_s" << std::setw(10)
      << "seconds" << std::setw(8) << "steps" << std::setw(9) << "psnr_db" << std::setw(14) << "evals_per_ray"
      << "  constant\n";
  for (const QualityRow& r : rows)
    out << std::left << std::setw(int(width)) << r.config << std::right << std::setw(10) << number(r.budget_s, 1)
        << std::setw(10) << number(r.seconds, 1) << std::setw(8) << r.steps << std::setw(9) << number(r.psnr_db, 2)
        << std::setw(14) << number(r.evals_per_ray, 1) << (r.constant_image ? "  yes" : "  no") << "\n";
  return out.str();
}

void write_quality_outputs(const std::string& out_dir, const QualityResult& result,
                           const std::vector<double>& budgets) {
  namespace fs = std::filesystem;
  fs::create_directories(out_dir);
  const fs::path out(out_dir);
  write_file_atomic((out / "quality.csv").string(), quality_csv(result.meta, result.rows));
  write_file_atomic((out / "quality.json").string(), quality_json(result.meta, budgets, result.rows).dump(2) + "\n");
  write_file_atomic((out / "quality.svg").string(), quality_svg(result.meta, result.rows));
}

QualityResult run_quality_study(Context& ctx, const QualityStudy& study) {
  namespace fs = std::filesystem;
  require(!study.entries.empty(), "the quality study needs at least one configuration");
  require(!study.budgets.empty(), "the quality study needs at least one budget");
  require(!study.out_dir.empty(), "the quality study needs an output folder");
  for (double b : study.budgets) require(std::isfinite(b) && b > 0, "budgets must be positive and finite");
  std::vector<double> budgets = study.budgets;
  std::sort(budgets.begin(), budgets.end());
  for (const QualityEntry& entry : study.entries) {
    const fs::path folder = fs::path(study.out_dir) / entry.label;
    if (fs::exists(folder / kCheckpointFile))
      throw Error("'" + folder.string() + "' already holds a trained model; choose another --out");
  }

  QualityResult result;
  result.meta = bench_metadata(ctx.info());
  const bool writer = study.comm == nullptr || study.comm->writer();
  std::ostream* log = writer ? study.log : nullptr;
  for (std::size_t i = 0; i < study.entries.size(); ++i) {
    const QualityEntry& entry = study.entries[i];
    TrainOptions options;
    options.out_dir = (fs::path(study.out_dir) / entry.label).string();
    options.progress_bar = false;
    options.eval_at_seconds = budgets;
    options.comm = study.comm;
    const TrainConfig config = quality_train_config(entry.config, budgets.back());
    if (log)
      *log << "[" << i + 1 << "/" << study.entries.size() << "] " << entry.label << ": " << config.model << ", "
           << (config.skip_empty
                   ? std::string("empty-space skipping")
                   : std::to_string(config.coarse_samples) +
                         (config.hierarchical ? "+" + std::to_string(config.fine_samples) : std::string()) +
                         " samples/ray")
           << ", " << config.batch_description() << ", " << budgets.back() << " s into " << options.out_dir
           << std::endl;
    const TrainResult run = train(ctx, config, options);
    for (const EvalPoint& e : run.evaluations)
      if (!std::isfinite(e.psnr))
        throw Error("configuration '" + entry.label + "': no held-out PSNR (does '" + config.data +
                    "' have test views, and eval_views > 0?)");
    std::vector<QualityRow> rows = quality_rows(entry.label, budgets, run.evaluations);
    for (QualityRow& row : rows) row.evals_per_ray = evaluations_per_ray(config, run);
    result.rows.insert(result.rows.end(), rows.begin(), rows.end());
    result.status = run.status;
    if (writer) write_quality_outputs(study.out_dir, result, budgets);
    if (log)
      *log << "[" << i + 1 << "/" << study.entries.size() << "] " << entry.label << ": " << run.message << std::endl;
    if (run.status != TrainStatus::Finished) {
      result.message = "stopped at configuration '" + entry.label + "': " + run.message;
      break;
    }
  }
  return result;
}

}  // namespace nerfcl::app
