// nerfcl render: colour, depth and opacity images of a split's views, or a 360° orbit as GIF / MP4.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <cxxopts.hpp>
#include <filesystem>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/train/depth_colormap.h"
#include "nerfcl/train/evaluate.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/orbit.h"
#include "nerfcl/train/rank_sync.h"
#include "nerfcl/util/stop_signals.h"
#include "session.h"
#include "train_options.h"

namespace {
namespace fs = std::filesystem;

nerfcl::Image make_image(std::vector<float> data, int width, int height, int channels) {
  nerfcl::Image image;
  image.width = width;
  image.height = height;
  image.channels = channels;
  image.data = std::move(data);
  return image;
}

// "test/r_12" -> "r_12": split images are named after their frames so other tools can score them.
std::string frame_stem(const std::string& view_name) { return fs::path(view_name).filename().string(); }

void write_view_outputs(const fs::path& dir, const std::string& stem, const nerfcl::RenderedView& view,
                        const nerfcl::TrainConfig& config) {
  nerfcl::write_image((dir / (stem + ".png")).string(), make_image(view.rgb, view.width, view.height, 3));
  nerfcl::write_image((dir / (stem + "_depth.png")).string(),
                      make_image(nerfcl::colorize_depth(view.depth, view.acc, config.near_plane, config.far_plane),
                                 view.width, view.height, 3));
  nerfcl::write_image((dir / (stem + "_depth.exr")).string(), make_image(view.depth, view.width, view.height, 1));
  nerfcl::write_image((dir / (stem + "_acc.png")).string(), make_image(view.acc, view.width, view.height, 1));
}

// A rendered view as bytes for the gather to rank 0: width, height, seconds, then rgb, depth and acc.
std::vector<std::uint8_t> render_bytes(const nerfcl::RenderedView& view) {
  const double head[3] = {double(view.width), double(view.height), view.seconds};
  std::vector<std::uint8_t> bytes(sizeof(head) + (view.rgb.size() + view.depth.size() + view.acc.size()) * 4);
  std::uint8_t* at = bytes.data();
  auto put = [&at](const void* data, std::size_t n) {
    std::memcpy(at, data, n);
    at += n;
  };
  put(head, sizeof(head));
  put(view.rgb.data(), view.rgb.size() * 4);
  put(view.depth.data(), view.depth.size() * 4);
  put(view.acc.data(), view.acc.size() * 4);
  return bytes;
}

nerfcl::RenderedView render_from_bytes(const std::vector<std::uint8_t>& bytes) {
  double head[3];
  nerfcl::require(bytes.size() >= sizeof(head), "render: a rank sent a malformed view");
  std::memcpy(head, bytes.data(), sizeof(head));
  nerfcl::RenderedView view;
  view.width = static_cast<int>(head[0]);
  view.height = static_cast<int>(head[1]);
  view.seconds = head[2];
  const std::size_t pixels = static_cast<std::size_t>(view.width) * static_cast<std::size_t>(view.height);
  nerfcl::require(bytes.size() == sizeof(head) + pixels * 5 * 4, "render: a rank sent a malformed view");
  const std::uint8_t* at = bytes.data() + sizeof(head);
  view.rgb.resize(pixels * 3);
  view.depth.resize(pixels);
  view.acc.resize(pixels);
  std::memcpy(view.rgb.data(), at, pixels * 12);
  std::memcpy(view.depth.data(), at + pixels * 12, pixels * 4);
  std::memcpy(view.acc.data(), at + pixels * 16, pixels * 4);
  return view;
}

bool have_ffmpeg() { return std::system("command -v ffmpeg >/dev/null 2>&1") == 0; }

int run_render(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Render a trained model: a split's views, or a 360° orbit video");
  options.add_options()("h,help", "show this help")("model", "model folder written by `nerfcl train`",
                                                    cxxopts::value<std::string>())("out", "folder for the images",
                                                                                   cxxopts::value<std::string>())(
      "data", "scene whose cameras to render (default: the training scene)", cxxopts::value<std::string>())(
      "split", "render the views of this split (train | val | test)", cxxopts::value<std::string>())(
      "max-views", "only the first N views of the split (0 = all)", cxxopts::value<int>()->default_value("0"))(
      "orbit", "render N frames on the Tiny NeRF orbit instead", cxxopts::value<int>())(
      "elevation", "orbit elevation in degrees", cxxopts::value<float>()->default_value("-30"))(
      "radius", "orbit radius", cxxopts::value<float>()->default_value("4"))(
      "fps", "frames per second of the GIF / MP4", cxxopts::value<float>()->default_value("20"))(
      "gif", "write the orbit as an animated GIF", cxxopts::value<std::string>())(
      "mp4", "write the orbit as an MP4 (needs ffmpeg on PATH)", cxxopts::value<std::string>())(
      "device", "OpenCL device: index or name substring", cxxopts::value<std::string>());
  nerfcl::app::add_render_options(options);
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  if (!parsed.count("model")) throw nerfcl::Error("--model DIR is required");
  if (!parsed.count("out")) throw nerfcl::Error("--out DIR is required");
  const bool orbit = parsed.count("orbit") > 0;
  if (orbit && parsed.count("split")) throw nerfcl::Error("choose either --split or --orbit, not both");
  if (!orbit && (parsed.count("gif") || parsed.count("mp4"))) throw nerfcl::Error("--gif and --mp4 need --orbit N");
  const int frames = orbit ? parsed["orbit"].as<int>() : 0;
  if (orbit && (frames < 1 || frames > 10000)) throw nerfcl::Error("--orbit takes 1 to 10000 frames");
  const float fps = parsed["fps"].as<float>();
  if (!(fps > 0 && fps <= 100)) throw nerfcl::Error("--fps must be in (0, 100]");
  const float radius = parsed["radius"].as<float>();
  if (!(radius > 0 && radius < 1e6f)) throw nerfcl::Error("--radius must be positive");
  if (parsed.count("mp4") && !have_ffmpeg()) throw nerfcl::Error("--mp4 needs ffmpeg on PATH (apt-get install ffmpeg)");
  const int max_views = parsed["max-views"].as<int>();
  if (max_views < 0) throw nerfcl::Error("--max-views must be >= 0");

  const std::string model_dir = parsed["model"].as<std::string>();
  const nerfcl::RenderSettings render = nerfcl::app::render_settings(parsed);
  const nerfcl::TrainConfig config = render.applied_to(nerfcl::read_model_config(model_dir));  // bad values: now
  const std::string split = parsed.count("split") ? parsed["split"].as<std::string>() : "test";
  const std::string data = parsed.count("data") ? parsed["data"].as<std::string>() : config.data;
  nerfcl::LoadOptions load = nerfcl::scene_load_options(config, {split});
  load.max_views_per_split = orbit ? 1 : max_views;
  const nerfcl::Scene scene = nerfcl::load_scene(nerfcl::app::resolve_project_path(data), load);
  std::vector<nerfcl::View> views = scene.split(split);
  if (views.empty()) throw nerfcl::Error("split '" + split + "' of '" + data + "' has no views");
  if (orbit) {
    // The orbit uses the intrinsics of the split's first view.
    const nerfcl::View first = views.front();
    views.clear();
    nerfcl::OrbitOptions orbit_options;
    orbit_options.frames = frames;
    orbit_options.elevation_deg = parsed["elevation"].as<float>();
    orbit_options.radius = radius;
    int index = 0;
    for (const auto& pose : nerfcl::orbit_poses(orbit_options)) {
      nerfcl::View view;
      char name[32];
      std::snprintf(name, sizeof(name), "orbit_%04d", index++);
      view.name = name;
      view.camera_to_world = pose;
      view.intrinsics = first.intrinsics;
      view.intrinsics.k1 = view.intrinsics.k2 = view.intrinsics.p1 = view.intrinsics.p2 = 0;  // a pinhole orbit
      views.push_back(std::move(view));
    }
  }

  // Under mpirun the views are shared round by round (rank r renders view k N + r of round k), and rank 0
  // alone writes every file, in view order.
  nerfcl::Communicator& ranks = nerfcl::app::process_ranks();
  const bool writer = ranks.writer();
  const std::size_t n_ranks = static_cast<std::size_t>(ranks.size()), rank = static_cast<std::size_t>(ranks.rank());
  const fs::path out_dir(parsed["out"].as<std::string>());
  if (writer) fs::create_directories(out_dir);
  auto ctx =
      nerfcl::app::open_rank_device(parsed.count("device") ? parsed["device"].as<std::string>() : config.device, ranks);
  nerfcl::LoadedModel model = nerfcl::load_model(*ctx, model_dir, scene.background, 0, render);
  if (model.chunk_reduced && writer)
    std::cerr << "nerfcl: rendering in chunks of " << model.pipeline->capacity_rays()
              << " rays (the training batch's buffers exceed this device's memory limits)\n";
  nerfcl::DeviceSplit cameras(*ctx, views, orbit ? "orbit" : split, false, scene.background);
  std::vector<nerfcl::Image> gif_frames;
  double seconds = 0;
  const nerfcl::StopSignals signals;  // Ctrl-C: finish the current view, write no GIF/MP4 of a partial orbit
  const auto start = std::chrono::steady_clock::now();
  for (std::size_t round = 0; round < views.size(); round += n_ranks) {
    if (const int signal = nerfcl::agree_max(ranks, nerfcl::StopSignals::requested())) {
      if (writer)
        std::cerr << "\ninterrupted: " << round << " of " << views.size() << " views written to " << out_dir.string()
                  << "\n";
      return 128 + signal;
    }
    const std::size_t mine = round + rank;
    nerfcl::RenderedView view;
    if (mine < views.size())
      view = nerfcl::render_view(*ctx, *model.pipeline, cameras.cameras, static_cast<cl_uint>(mine), cameras.width,
                                 cameras.height);
    std::vector<nerfcl::RenderedView> rendered;
    if (n_ranks == 1) {
      rendered.push_back(std::move(view));
    } else {
      const auto parts =
          ranks.gather_to_root(mine < views.size() ? render_bytes(view) : std::vector<std::uint8_t>{}, 0);
      for (const auto& part : parts)
        if (!part.empty()) rendered.push_back(render_from_bytes(part));
    }
    if (!writer) continue;
    for (std::size_t k = 0; k < rendered.size(); ++k) {
      const std::size_t i = round + k;
      seconds += rendered[k].seconds;
      write_view_outputs(out_dir, frame_stem(views[i].name), rendered[k], config);
      if (orbit) gif_frames.push_back(make_image(rendered[k].rgb, rendered[k].width, rendered[k].height, 3));
      std::cerr << "\rrendered " << (i + 1) << "/" << views.size() << std::flush;
    }
  }
  if (!writer) return 0;
  std::cerr << "\n";
  // Images per second: one device's render time, or the ranks' wall time together.
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double images_per_second = double(views.size()) / (n_ranks == 1 ? seconds : wall);
  std::printf("rendered %zu view(s) of %dx%d into %s: %.3f s per image, %.2f images/s\n", views.size(), cameras.width,
              cameras.height, out_dir.string().c_str(), seconds / double(views.size()), images_per_second);
  if (parsed.count("gif")) {
    nerfcl::write_animated_gif(parsed["gif"].as<std::string>(), gif_frames, fps);
    std::printf("wrote %s\n", parsed["gif"].as<std::string>().c_str());
  }
  if (parsed.count("mp4")) {
    const std::string mp4 = parsed["mp4"].as<std::string>();
    const std::string tmp = mp4 + ".tmp.mp4";
    const std::string command = "ffmpeg -y -loglevel error -framerate " + std::to_string(fps) + " -i '" +
                                (out_dir / "orbit_%04d.png").string() +
                                "' -pix_fmt yuv420p -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' '" + tmp + "'";
    if (std::system(command.c_str()) != 0) {
      fs::remove(tmp);
      throw nerfcl::Error("ffmpeg failed to write " + mp4);
    }
    fs::rename(tmp, mp4);
    std::printf("wrote %s\n", mp4.c_str());
  }
  return 0;
}

const nerfcl::app::CommandRegistrar registrar("render", "render views or a 360° orbit (PNG, EXR, GIF, MP4)",
                                              run_render);
}  // namespace
