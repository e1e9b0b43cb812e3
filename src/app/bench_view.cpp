// nerfcl bench view: the viewer's frames per second, measured as a browser gets them (an HTTP client
// against the server, render + PNG encoding + transfer), at several frame sizes, camera moving each frame.
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cxxopts.hpp>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <thread>

#include "bench_metadata.h"
#include "bench_registry.h"
#include "command_line.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/orbit.h"
#include "nerfcl/util/parse_number.h"
#include "nerfcl/view/frame_service.h"
#include "nerfcl/view/web_server.h"
#include "session.h"

namespace {
namespace fs = std::filesystem;

std::vector<int> parse_sizes(const std::string& text) {
  std::vector<int> sizes;
  std::stringstream stream(text);
  std::string item;
  while (std::getline(stream, item, ',')) {
    sizes.push_back(
        static_cast<int>(nerfcl::parse_integer_in(item, 1, nerfcl::kMaxFrameSide, "--sizes (a frame side)")));
  }
  if (sizes.empty()) throw nerfcl::Error("--sizes is empty");
  return sizes;
}

std::string pose_text(const std::array<float, 16>& pose) {
  std::string text;
  char number[32];
  for (int i = 0; i < 12; ++i) {
    std::snprintf(number, sizeof(number), "%.9g", pose[i]);
    text += (i ? "," : "") + std::string(number);
  }
  return text;
}

int run_bench_view(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Frames per second of `nerfcl view` over HTTP, square frames at each size");
  options.add_options()("model", "model folder", cxxopts::value<std::string>())(
      "sizes", "comma-separated frame sides in pixels", cxxopts::value<std::string>()->default_value("100,400"))(
      "seconds", "time per size (after one warm-up frame)", cxxopts::value<double>()->default_value("10"))(
      "out", "JSON result file", cxxopts::value<std::string>()->default_value("bench/results/view/view.json"))(
      "device", "OpenCL device: index or name substring", cxxopts::value<std::string>())(
      "chunk-rays",
      "pixels per render pass (each its supersample^2 rays; 0: the training batch, frames identical to `nerfcl "
      "render`)",
      cxxopts::value<int>()->default_value("0"))("h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("model")) throw nerfcl::Error("--model DIR is required");
  const std::vector<int> sizes = parse_sizes(parsed["sizes"].as<std::string>());
  const double seconds = parsed["seconds"].as<double>();
  if (!(seconds > 0 && seconds < 3600)) throw nerfcl::Error("--seconds must be in (0, 3600)");
  const std::string model_dir = parsed["model"].as<std::string>();
  const nerfcl::TrainConfig config = nerfcl::read_model_config(model_dir);
  const auto ctx =
      nerfcl::app::open_device(parsed.count("device") ? parsed["device"].as<std::string>() : config.device);

  const int chunk_rays = parsed["chunk-rays"].as<int>();
  if (chunk_rays < 0 || chunk_rays > (1 << 24)) throw nerfcl::Error("--chunk-rays must be in [0, 16777216]");
  nerfcl::LiveModel model(*ctx, model_dir, static_cast<std::size_t>(chunk_rays));
  nerfcl::FrameService service(model, ctx->info().device_name);
  if (!model.ready()) throw nerfcl::Error("model folder '" + model_dir + "': " + model.status());
  nerfcl::WebServerOptions server_options;
  server_options.port = 0;
  nerfcl::WebServer server(service, server_options);
  std::signal(SIGPIPE, SIG_IGN);  // as `nerfcl view`: a dropped connection is an EPIPE, not a SIGPIPE
  std::thread serving([&] { server.run(); });
  // Stops and joins the server however this function ends (a joinable thread's destructor terminates).
  struct Joiner {
    nerfcl::WebServer& server;
    std::thread& thread;
    ~Joiner() {
      server.stop();
      if (thread.joinable()) thread.join();
    }
  } joiner{server, serving};
  while (!httplib::Client("127.0.0.1", server.port()).Get("/api/stats"))
    std::this_thread::sleep_for(std::chrono::milliseconds(10));

  // The first camera's field of view (a square frame of the long side), on the Tiny NeRF orbit.
  float fov_fx_per_pixel = 1.0f / (2.0f * std::tan(0.5f * 0.6911112f));  // Blender lego: camera_angle_x
  if (const auto& cameras = model.cameras(); cameras && !cameras->views.empty()) {
    const nerfcl::Intrinsics& k = cameras->views.front().intrinsics;
    fov_fx_per_pixel = k.fx / float(std::max(k.width, k.height));
  }
  httplib::Client client("127.0.0.1", server.port());
  client.set_read_timeout(600);
  nlohmann::json rows = nlohmann::json::array();
  std::printf("%8s %8s %10s %12s %12s\n", "size", "frames", "frames/s", "render ms", "png KiB");
  for (const int size : sizes) {
    std::vector<double> render_ms;
    std::size_t bytes = 0;
    int frames = 0;
    double elapsed = 0;
    // Frame 0 warms up (program builds, first allocations) and is not counted.
    for (int i = 0; elapsed < seconds || i < 2; ++i) {
      const auto pose = nerfcl::pose_spherical(-180.0f + 7.0f * float(i), -30.0f, 4.0f);
      const std::string query = "/api/frame?pose=" + pose_text(pose) + "&width=" + std::to_string(size) +
                                "&height=" + std::to_string(size) + "&fx=" + std::to_string(fov_fx_per_pixel * size);
      const auto start = std::chrono::steady_clock::now();
      const httplib::Result result = client.Get(query);
      const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!result || result->status != 200)
        throw nerfcl::Error("bench view: frame request failed (" +
                            (result ? std::to_string(result->status) + " " + result->body : std::string("no answer")) +
                            ")");
      if (i == 0) continue;
      elapsed += took;
      ++frames;
      bytes += result->body.size();
      const std::string header = result->get_header_value("X-Nerfcl-Render-Ms");
      const std::optional<double> ms = nerfcl::parse_real(header);
      if (!ms) throw nerfcl::Error("bench view: the server sent X-Nerfcl-Render-Ms '" + header + "', not a number");
      render_ms.push_back(*ms);
    }
    std::sort(render_ms.begin(), render_ms.end());
    const double fps = frames / elapsed, median_ms = render_ms[render_ms.size() / 2];
    std::printf("%5dx%-4d %6d %10.2f %12.1f %12.1f\n", size, size, frames, fps, median_ms,
                double(bytes) / frames / 1024.0);
    rows.push_back({{"width", size},
                    {"height", size},
                    {"frames", frames},
                    {"frames_per_second", fps},
                    {"median_render_ms", median_ms},
                    {"mean_png_bytes", double(bytes) / frames}});
  }

  nlohmann::json result = nerfcl::app::bench_metadata(ctx->info()).to_json();
  result["benchmark"] = "view";
  result["model"] = model_dir;
  result["model_type"] = model.model_type();
  result["step"] = model.step();
  result["rows"] = rows;
  const fs::path out(parsed["out"].as<std::string>());
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  nerfcl::write_file_atomic(out.string(), result.dump(2) + "\n");
  std::printf("wrote %s\n", out.string().c_str());
  return 0;
}

const nerfcl::app::BenchRegistrar registrar("view", "the browser viewer's frames per second over HTTP", run_bench_view);
}  // namespace
