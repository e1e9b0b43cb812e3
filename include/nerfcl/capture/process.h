// `nerfcl process`: a folder of photos or a video in, a scene folder out in nerfstudio's ns-process-data
// layout (images/, images_2/4/8, sparse/0 COLMAP model, transforms.json), made by Debian's COLMAP (and
// ffmpeg for a video) run as child processes, one progress line per stage.
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include "nerfcl/capture/video_frames.h"

namespace nerfcl {

struct ProcessOptions {
  std::string images;                   // a folder of photos, or ...
  std::string video;                    // ... a video file (exactly one of the two)
  std::string out;                      // the scene folder written
  std::string matcher;                  // exhaustive | sequential; "" = exhaustive for photos, sequential for video
  std::string camera_model = "OPENCV";  // COLMAP's camera model (capture/colmap_stages.h)
  int frames = 100;                     // video: frames kept, the sharpest of each window
  int downscales = 3;                   // images_2 ... images_(2^downscales); 0 = none
  int max_size = 0;                     // largest side of images/ in pixels; 0 = as shot
  double min_registered = 0.8;          // the fraction of the images that must register
  std::string vocab_tree;               // sequential matching: a vocabulary tree file turns loop detection on
  bool overwrite = false;               // replace a non-empty `out`
  std::string search_path;              // where colmap, ffmpeg and ffprobe are looked for; "" = $PATH
  int threads = 0;                      // image decoding threads (0 = hardware concurrency, at most 8)

  // Throws Error naming the first option out of range.
  void validate() const;
};

struct StageRecord {
  std::string name;  // photos | frames | features | matching | mapping | undistortion | downscales
  double seconds = 0;
  std::string summary;  // the progress line's text after "<name>: "
};

struct ProcessReport {
  std::vector<StageRecord> stages;
  int inputs = 0;                         // photos, or frames kept from the video
  int registered = 0;                     // images of the kept model
  std::vector<std::string> unregistered;  // inputs it lacks
  std::string model_note;                 // what was done about several models ("" = one model)
  std::vector<KeptFrame> video_frames;    // video: which frames were kept
  std::string camera_model;               // of transforms.json: PINHOLE or OPENCV
  std::string colmap_version;             // the first line of `colmap help`
};

// Runs the whole process; each finished stage prints one line on progress. Throws Error (and leaves
// options.out as it was) when a tool is missing, the input is not a capture, a tool fails, too few images
// register, or a StopSignals request arrives.
ProcessReport process_capture(const ProcessOptions& options, std::ostream& progress);

}  // namespace nerfcl
