// nerfcl bench quality: the time-against-error study (quality_study.h) from the command line:
// presets or config files, budgets, scene overrides; prints the table and writes OUT/quality.*.
#include <ctime>
#include <cxxopts.hpp>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "bench_registry.h"
#include "command_line.h"
#include "nerfcl/util/error.h"
#include "quality_study.h"
#include "session.h"
#include "train_options.h"

namespace {

// The configurations compared by default (preset names or config files, comma-separated).
constexpr const char* kDefaultConfigs = "cpu,cpu-skip,cpu-hash,cpu-hash-skip";
// Budgets in seconds: with two to four configurations the default study takes ~15 minutes.
constexpr const char* kDefaultBudgets = "20,45,100,210";

std::string scene_names() {
  std::string names;
  for (const nerfcl::app::QualityScene& scene : nerfcl::app::quality_scenes())
    names += (names.empty() ? "" : ", ") + scene.name;
  return names;
}

std::string fresh_study_folder() { return nerfcl::app::fresh_stamped_folder("runs/quality-"); }

int run_bench_quality(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Time against error: trains each configuration for the largest budget on the same scene, "
                           "scores held-out views as training time crosses each budget, and writes "
                           "OUT/quality.csv, quality.json and quality.svg (PSNR against log seconds)");
  options.add_options()("configs", "comma-separated presets (configs/<name>.json) or config files",
                        cxxopts::value<std::string>()->default_value(kDefaultConfigs))(
      "budgets", "comma-separated training-time budgets in seconds",
      cxxopts::value<std::string>()->default_value(kDefaultBudgets))(
      "data", "scene for every configuration (default: each one's own)", cxxopts::value<std::string>())(
      "scenes", "comma-separated standard scenes, each trained with every configuration (" + scene_names() + ")",
      cxxopts::value<std::string>())("downscale", "box-filter the images by K at load", cxxopts::value<int>())(
      "eval-views", "held-out views scored at each budget", cxxopts::value<int>()->default_value("1"))(
      "out", "folder to write (default: a fresh runs/quality-<date-time>)", cxxopts::value<std::string>())(
      "device", "OpenCL device: index or name substring (see `nerfcl devices`)", cxxopts::value<std::string>())(
      "seed", "random seed of every run (default: each configuration's)", cxxopts::value<std::uint32_t>())(
      "h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;

  // Everything is checked before the device opens, so a typo costs nothing.
  const std::vector<std::string> names = nerfcl::app::split_list(parsed["configs"].as<std::string>(), "--configs");
  nerfcl::app::QualityStudy study;
  study.budgets = nerfcl::app::parse_budgets(parsed["budgets"].as<std::string>());
  const int eval_views = parsed["eval-views"].as<int>();
  nerfcl::require(eval_views >= 1, "--eval-views must be at least 1 (the study scores held-out views)");
  const std::vector<std::string> labels = nerfcl::app::quality_labels(names);
  nerfcl::require(!(parsed.count("scenes") && parsed.count("data")), "--scenes and --data contradict each other");
  // Without --scenes, one entry per configuration on its own (or --data's) scene; with it, one per
  // (scene, configuration), labelled "config@scene".
  std::vector<const nerfcl::app::QualityScene*> scenes = {nullptr};
  if (parsed.count("scenes")) {
    scenes.clear();
    for (const std::string& name : nerfcl::app::split_list(parsed["scenes"].as<std::string>(), "--scenes"))
      scenes.push_back(&nerfcl::app::find_quality_scene(name));
  }
  for (const nerfcl::app::QualityScene* scene : scenes)
    for (std::size_t i = 0; i < names.size(); ++i) {
      nerfcl::TrainConfig config = nerfcl::app::load_preset(names[i]);
      if (scene) config = nerfcl::app::on_scene(config, *scene);
      if (parsed.count("data")) config.data = parsed["data"].as<std::string>();
      if (parsed.count("downscale")) config.downscale = parsed["downscale"].as<int>();
      if (parsed.count("seed")) config.seed = parsed["seed"].as<std::uint32_t>();
      config.eval_views = eval_views;
      config.data = nerfcl::app::resolve_project_path(config.data);
      nerfcl::app::quality_train_config(config, study.budgets.back()).validate();
      study.entries.push_back({scene ? labels[i] + "@" + scene->name : labels[i], config});
    }
  study.out_dir = parsed.count("out") ? parsed["out"].as<std::string>() : fresh_study_folder();
  study.log = &std::cerr;

  const std::string device =
      parsed.count("device") ? parsed["device"].as<std::string>() : study.entries.front().config.device;
  nerfcl::Communicator& ranks = nerfcl::app::process_ranks();  // under mpirun: every run data-parallel
  study.comm = &ranks;
  auto ctx = nerfcl::app::open_rank_device(device, ranks);
  const nerfcl::app::QualityResult result = nerfcl::app::run_quality_study(*ctx, study);
  const int exit_code = result.status == nerfcl::TrainStatus::Finished      ? 0
                        : result.status == nerfcl::TrainStatus::Interrupted ? 130
                                                                            : 3;
  if (!ranks.writer()) return exit_code;  // every rank ends alike
  std::cout << "device: " << result.meta.device << " (driver " << result.meta.driver << ", CLBlast "
            << result.meta.clblast << ")\n"
            << nerfcl::app::format_quality_table(result.rows);
  const std::filesystem::path out(study.out_dir);
  std::cout << "wrote " << (out / "quality.csv").string() << ", " << (out / "quality.json").string() << ", "
            << (out / "quality.svg").string() << "\n";
  if (!result.message.empty()) std::cerr << result.message << "\n";
  return exit_code;
}

const nerfcl::app::BenchRegistrar quality_bench("quality",
                                                "held-out PSNR against training time for several configurations",
                                                run_bench_quality);

}  // namespace
