// nerfcl eval: renders every view of a split with a trained model and reports PSNR, SSIM and speed.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cxxopts.hpp>
#include <functional>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/evaluate.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/util/stop_signals.h"
#include "session.h"
#include "train_options.h"

namespace {

// JSON has no infinity: a perfect reconstruction is written as a large finite PSNR marker (999).
double json_psnr(double psnr) { return std::isinf(psnr) ? 999.0 : psnr; }

int run_eval(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Score a trained model on the views of a split (PSNR, SSIM, speed)");
  options.add_options()("h,help", "show this help")("model", "model folder written by `nerfcl train`",
                                                    cxxopts::value<std::string>())(
      "data", "scene to score against (default: the training scene)", cxxopts::value<std::string>())(
      "split", "train | val | test", cxxopts::value<std::string>()->default_value("test"))(
      "max-views", "score only the first N views (0 = all)", cxxopts::value<int>()->default_value("0"))(
      "every", "score every K-th view of the split (0, K, 2K, ...; the Blender protocol's 25 of 200 test views: 8)",
      cxxopts::value<int>()->default_value("1"))("json", "write the results as JSON to FILE",
                                                 cxxopts::value<std::string>())(
      "profile", "also print where the rendering's time went, by phase (synchronises after each phase)")(
      "device", "OpenCL device: index or name substring", cxxopts::value<std::string>());
  nerfcl::app::add_render_options(options);
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("model")) throw nerfcl::Error("--model DIR is required");
  const std::string model_dir = parsed["model"].as<std::string>();
  const std::string split = parsed["split"].as<std::string>();
  const int max_views = parsed["max-views"].as<int>();
  if (max_views < 0) throw nerfcl::Error("--max-views must be >= 0");
  const int every = parsed["every"].as<int>();
  if (every < 1) throw nerfcl::Error("--every must be >= 1");

  const nerfcl::RenderSettings render = nerfcl::app::render_settings(parsed);
  nerfcl::TrainConfig config = render.applied_to(nerfcl::read_model_config(model_dir));  // bad values: before any work
  const std::string data = parsed.count("data") ? parsed["data"].as<std::string>() : config.data;
  nerfcl::LoadOptions load = nerfcl::scene_load_options(config, {split});
  load.max_views_per_split = max_views;
  load.view_every = every;
  const nerfcl::Scene scene = nerfcl::load_scene(nerfcl::app::resolve_project_path(data), load);
  const std::vector<nerfcl::View>& views = scene.split(split);
  if (views.empty()) throw nerfcl::Error("split '" + split + "' of '" + data + "' has no views");

  // Under mpirun the views are shared: rank r scores views r, r + N, ...; rank 0 prints and writes.
  nerfcl::Communicator& ranks = nerfcl::app::process_ranks();
  const bool alone = ranks.size() == 1;
  auto ctx =
      nerfcl::app::open_rank_device(parsed.count("device") ? parsed["device"].as<std::string>() : config.device, ranks);
  nerfcl::LoadedModel model = nerfcl::load_model(*ctx, model_dir, scene.background, 0, render);
  if (model.chunk_reduced && ranks.writer())
    std::cerr << "nerfcl: rendering in chunks of " << model.pipeline->capacity_rays()
              << " rays (the training batch's buffers exceed this device's memory limits)\n";
  nerfcl::DeviceSplit device_split(*ctx, views, split, false, scene.background);
  // Ctrl-C / SIGTERM: finish the current view, then exit 130 / 143 without writing the JSON.
  const nerfcl::StopSignals signals;
  auto print_score = [](const nerfcl::ViewScore& s) {
    std::printf("%-6d %-24s %9.3f %7.4f %9.3f\n", s.index, s.name.c_str(), s.psnr, s.ssim, s.seconds);
    std::fflush(stdout);
  };
  if (ranks.writer()) std::printf("%-6s %-24s %9s %7s %9s\n", "index", "view", "PSNR(dB)", "SSIM", "seconds");
  std::fflush(stdout);
  nerfcl::StepProfiler profiler(*ctx);
  if (parsed.count("profile")) {
    model.pipeline->set_profiler(&profiler);
    profiler.start();
  }
  const auto start = std::chrono::steady_clock::now();
  // One process prints each view as it is scored; several print them all, in order, once gathered.
  const nerfcl::SharedScores shared =
      nerfcl::evaluate_views_across(ranks, *ctx, *model.pipeline, views, device_split, 0, true, nullptr,
                                    alone ? std::function<void(const nerfcl::ViewScore&)>(print_score) : nullptr);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::vector<nerfcl::ViewScore>& scores = shared.scores;
  if (const int signal = shared.stop_signal) {
    if (ranks.writer())
      std::cerr << "interrupted: " << scores.size() << " of " << views.size() << " views scored; no summary"
                << (parsed.count("json") ? " and no JSON" : "") << " written\n";
    return 128 + signal;
  }
  if (!ranks.writer()) return 0;
  if (parsed.count("profile")) {
    const double total = profiler.total_seconds();
    for (const std::string& phase : profiler.phases())
      std::printf("profile %-20s %9.3f s per view %6.1f%%\n", phase.c_str(),
                  profiler.seconds(phase) / double(std::max<std::size_t>(1, scores.size())),
                  100.0 * profiler.seconds(phase) / std::max(total, 1e-12));
  }
  double psnr_sum = 0, ssim_sum = 0, seconds = 0;
  for (const nerfcl::ViewScore& s : scores) {
    if (!alone) print_score(s);
    psnr_sum += s.psnr;
    ssim_sum += s.ssim;
    seconds += s.seconds;
  }
  const double n = static_cast<double>(scores.size());
  const double pixels = double(device_split.pixels_per_image()) * n;
  // Rays per second of the whole evaluation: one device's render time, or the ranks' wall time together.
  const double rays_per_second = alone ? pixels / seconds : pixels / wall;
  std::printf("mean   %-24s %9.3f %7.4f %9.3f  (%.0f rays/s%s, model step %lld)\n", split.c_str(), psnr_sum / n,
              ssim_sum / n, seconds / n, rays_per_second,
              alone ? "" : (" over " + std::to_string(ranks.size()) + " ranks").c_str(),
              static_cast<long long>(model.progress.step));
  if (parsed.count("json")) {
    nlohmann::json json;
    json["psnr_mean"] = json_psnr(psnr_sum / n);
    json["ssim_mean"] = ssim_sum / n;
    json["views"] = nlohmann::json::array();
    for (const auto& s : scores)
      json["views"].push_back({{"index", s.index}, {"name", s.name}, {"psnr", json_psnr(s.psnr)}, {"ssim", s.ssim}});
    json["seconds_per_image"] = seconds / n;
    json["rays_per_second"] = rays_per_second;
    if (!alone) json["ranks"] = ranks.size();
    json["device"] = ctx->info().device_name;
    json["split"] = split;
    json["every"] = every;
    json["data"] = data;
    json["model_step"] = model.progress.step;
    nerfcl::write_file_atomic(parsed["json"].as<std::string>(), json.dump(2) + "\n");
  }
  return 0;
}

const nerfcl::app::CommandRegistrar registrar("eval", "score a trained model on a split (PSNR, SSIM)", run_eval);
}  // namespace
