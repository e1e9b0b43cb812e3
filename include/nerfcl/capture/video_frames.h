// Frames of a video for a capture: ffprobe counts them, ffmpeg decodes candidates (every S-th frame, so
// about kCandidatesPerWindow per kept frame), and the sharpest candidate of each window is kept
// (capture/sharpness.h), named frame_00001.jpg, frame_00002.jpg, ... in time order.
#pragma once

#include <string>
#include <vector>

namespace nerfcl {

// Candidates decoded per frame kept: enough for one sharp frame among a hand-held pan's blurred ones,
// few enough that decoding stays a small part of the run.
constexpr int kCandidatesPerWindow = 4;

struct VideoInfo {
  long long frames = 0;  // video packets of the first video stream (one per frame)
  int width = 0, height = 0;
  double frames_per_second = 0;
};

// The first video stream of path as ffprobe reports it. Throws Error saying ffmpeg cannot read the file
// (with ffprobe's own words) when ffprobe fails or finds no video stream or no frames; log_path receives
// ffprobe's output.
VideoInfo probe_video(const std::string& ffprobe, const std::string& video, const std::string& log_path);

struct KeptFrame {
  std::string name;      // frame_00001.jpg, ... in the output folder
  long long source = 0;  // the frame's index in the video (0-based)
  double sharpness = 0;  // its variance of the Laplacian (grey in [0, 1])
};

// Decodes every step-th frame (step = max(1, frames / (count * kCandidatesPerWindow))) into work_folder as
// JPEG, scores each, keeps the sharpest of each of `count` windows of the candidates (all when there are
// fewer) by moving it to out_folder, and removes the rest. Throws Error when ffmpeg fails (the end of its
// log) or decodes fewer than 3 frames.
std::vector<KeptFrame> extract_sharpest_frames(const std::string& ffmpeg, const std::string& video,
                                               const VideoInfo& info, int count, const std::string& work_folder,
                                               const std::string& out_folder, const std::string& log_path,
                                               int threads = 0);

}  // namespace nerfcl
