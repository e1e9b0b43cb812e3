// nerfcl view: serves the browser viewer for a model folder (a finished model, or a run in progress).
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cxxopts.hpp>
#include <filesystem>
#include <iostream>
#include <thread>

#include "command.h"
#include "command_line.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/util/stop_signals.h"
#include "nerfcl/view/frame_service.h"
#include "nerfcl/view/web_server.h"
#include "session.h"
#include "train_options.h"

namespace {
namespace fs = std::filesystem;

int run_view(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Fly around a trained model in the browser (live while it trains)");
  options.add_options()("h,help", "show this help")("model", "model folder (finished, or a run in progress)",
                                                    cxxopts::value<std::string>())(
      "port", "TCP port (0: any free port)", cxxopts::value<int>()->default_value("8080"))(
      "host", "address to listen on: 127.0.0.1 serves this machine only; 0.0.0.0 every network",
      cxxopts::value<std::string>()->default_value("127.0.0.1"))("device", "OpenCL device: index or name substring",
                                                                 cxxopts::value<std::string>())(
      "chunk-rays", "pixels per render pass (each its supersample^2 rays; 0: the training batch, frames identical to `nerfcl render`)",
      cxxopts::value<int>()->default_value("0"))("threads", "connections served at once",
                                                 cxxopts::value<int>()->default_value("8"));
  nerfcl::app::add_render_options(options);  // e.g. --render-supersample 1 --render-march-samples 0: faster frames
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("model")) throw nerfcl::Error("--model DIR is required");
  const int port = parsed["port"].as<int>();
  if (port < 0 || port > 65535) throw nerfcl::Error("--port must be in [0, 65535]");

  const std::string model_dir = parsed["model"].as<std::string>();
  if (!fs::is_directory(model_dir)) throw nerfcl::Error("model folder '" + model_dir + "' does not exist");
  // The device the model was trained on, unless --device says otherwise (a run that has not written
  // its config yet: the default device).
  std::string device = parsed.count("device") ? parsed["device"].as<std::string>() : "";
  if (!parsed.count("device") && fs::exists(fs::path(model_dir) / nerfcl::kConfigFile))
    device = nerfcl::read_model_config(model_dir).device;
  const auto ctx = nerfcl::app::open_device(device);
  const int chunk_rays = parsed["chunk-rays"].as<int>();
  if (chunk_rays < 0 || chunk_rays > (1 << 24)) throw nerfcl::Error("--chunk-rays must be in [0, 16777216]");
  const nerfcl::RenderSettings render = nerfcl::app::render_settings(parsed);
  render.applied_to(nerfcl::TrainConfig());  // bad values are refused now, not at the first checkpoint
  nerfcl::LiveModel model(*ctx, model_dir, static_cast<std::size_t>(chunk_rays), render);
  nerfcl::FrameService service(model, ctx->info().device_name);
  nerfcl::WebServerOptions server_options;
  server_options.host = parsed["host"].as<std::string>();
  server_options.port = port;
  server_options.threads = parsed["threads"].as<int>();
  nerfcl::WebServer server(service, server_options);
  // A browser that drops a connection mid-frame must cost that send an EPIPE, not the process a SIGPIPE
  // (Debian's cpp-httplib sends without MSG_NOSIGNAL).
  std::signal(SIGPIPE, SIG_IGN);

  const nerfcl::StopSignals signals;  // Ctrl-C / SIGTERM: stop serving, exit 130 / 143
  std::atomic<bool> served{false};
  std::thread watcher([&] {
    while (!served) {
      if (nerfcl::StopSignals::requested()) server.stop();
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  std::printf("nerfcl view: serving %s (%s) at http://%s:%d/\n", model_dir.c_str(), model.status().c_str(),
              server_options.host.c_str(), server.port());
  if (server_options.host != "127.0.0.1" && server_options.host != "localhost")
    std::printf("nerfcl view: listening beyond this machine (--host %s): anyone who reaches it sees the model\n",
                server_options.host.c_str());
  std::fflush(stdout);
  server.run();
  served = true;
  watcher.join();
  if (const int signal = nerfcl::StopSignals::requested()) {
    const nerfcl::FrameServiceStats stats = service.counters();
    std::fprintf(stderr, "nerfcl view: stopped after %llu frames\n", static_cast<unsigned long long>(stats.frames));
    return 128 + signal;
  }
  return 0;
}

const nerfcl::app::CommandRegistrar registrar("view", "fly around a model in the browser, live during training",
                                              run_view);
}  // namespace
