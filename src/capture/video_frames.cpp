// Video frames for a capture (see video_frames.h).
#include "nerfcl/capture/video_frames.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "../data/loader_common.h"
#include "nerfcl/capture/child_process.h"
#include "nerfcl/capture/image_inputs.h"
#include "nerfcl/capture/sharpness.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {
namespace fs = std::filesystem;

constexpr int kLogLinesQuoted = 10;

std::string read_text(const std::string& path) {
  std::ifstream file(path);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

// "30000/1001" -> 29.97; 0 when malformed.
double parse_rate(const std::string& text) {
  double num = 0, den = 1;
  if (std::sscanf(text.c_str(), "%lf/%lf", &num, &den) < 1 || den == 0) return 0;
  return num / den;
}

}  // namespace

VideoInfo probe_video(const std::string& ffprobe, const std::string& video, const std::string& log_path) {
  std::error_code ec;
  if (!fs::is_regular_file(video, ec)) throw Error("the video '" + video + "' does not exist");
  const std::string out = log_path + ".out";
  const ChildOutcome outcome =
      run_child(ffprobe,
                {"-v", "error", "-select_streams", "v:0", "-count_packets", "-show_entries",
                 "stream=width,height,r_frame_rate,nb_read_packets", "-of", "default=noprint_wrappers=1", video},
                out);
  const std::string text = read_text(out);
  {
    std::ofstream log(log_path, std::ios::app);
    log << text;
  }
  fs::remove(out, ec);
  if (outcome.stopped) throw Error("stopped while reading the video");
  VideoInfo info;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    const std::size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key == "width") info.width = std::atoi(value.c_str());
    if (key == "height") info.height = std::atoi(value.c_str());
    if (key == "r_frame_rate") info.frames_per_second = parse_rate(value);
    if (key == "nb_read_packets") info.frames = std::atoll(value.c_str());
  }
  if (!outcome.succeeded() || info.frames <= 0 || info.width <= 0 || info.height <= 0) {
    std::string said = file_tail(log_path, kLogLinesQuoted);
    throw Error("ffmpeg cannot read the video '" + video + "'" +
                (!outcome.succeeded() ? " (ffprobe " + describe_outcome(outcome) + ")"
                                      : std::string(" (no video stream with frames)")) +
                (said.empty() ? "" : ":\n" + said));
  }
  return info;
}

std::vector<KeptFrame> extract_sharpest_frames(const std::string& ffmpeg, const std::string& video,
                                               const VideoInfo& info, int count, const std::string& work_folder,
                                               const std::string& out_folder, const std::string& log_path,
                                               int threads) {
  require(count >= kMinCaptureImages, "--frames must be at least " + std::to_string(kMinCaptureImages));
  const long long step = std::max(1LL, info.frames / (static_cast<long long>(count) * kCandidatesPerWindow));
  std::error_code ec;
  fs::create_directories(work_folder, ec);
  fs::create_directories(out_folder, ec);
  if (ec) throw Error("cannot create '" + out_folder + "': " + ec.message());
  // select keeps frames whose index n is a multiple of step; passthrough timing writes each once.
  std::vector<std::string> args{"-nostdin", "-hide_banner", "-loglevel", "error", "-i", video};
  if (step > 1) args.insert(args.end(), {"-vf", "select=not(mod(n\\," + std::to_string(step) + "))"});
  args.insert(args.end(), {"-fps_mode", "passthrough", "-qscale:v", "2", "-qmin", "1",
                           (fs::path(work_folder) / "candidate_%06d.jpg").string()});
  const ChildOutcome outcome = run_child(ffmpeg, args, log_path);
  if (outcome.stopped) throw Error("stopped while decoding the video");
  if (!outcome.succeeded())
    throw Error("ffmpeg cannot read the video '" + video + "' (ffmpeg " + describe_outcome(outcome) + "):\n" +
                file_tail(log_path, kLogLinesQuoted));
  std::vector<std::string> candidates;
  for (const fs::directory_entry& entry : fs::directory_iterator(work_folder, ec))
    if (entry.path().filename().string().rfind("candidate_", 0) == 0) candidates.push_back(entry.path().string());
  std::sort(candidates.begin(), candidates.end());
  if (static_cast<int>(candidates.size()) < kMinCaptureImages)
    throw Error("ffmpeg decoded " + std::to_string(candidates.size()) + " frames of '" + video +
                "'; a capture needs at least " + std::to_string(kMinCaptureImages));

  std::vector<double> scores(candidates.size());
  detail::parallel_for(candidates.size(), threads, [&](std::size_t i) {
    const Image image = read_image(candidates[i]);
    scores[i] = laplacian_variance(grey_of(image), image.width, image.height);
  });
  const std::vector<std::size_t> chosen = sharpest_per_window(scores, count);
  std::vector<KeptFrame> kept;
  for (std::size_t k = 0; k < chosen.size(); ++k) {
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%05zu.jpg", k + 1);
    const std::size_t i = chosen[k];
    const std::vector<std::uint8_t> bytes = detail::read_file_bytes(candidates[i], "video frame");
    write_file_atomic((fs::path(out_folder) / name).string(), std::string(bytes.begin(), bytes.end()));
    // ffmpeg numbers its outputs from 1; the i-th kept candidate is source frame i * step.
    kept.push_back({name, static_cast<long long>(i) * step, scores[i]});
  }
  for (const std::string& candidate : candidates) fs::remove(candidate, ec);
  return kept;
}

}  // namespace nerfcl
