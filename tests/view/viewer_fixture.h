// What the viewer's tests share: a small trained model (trained once per test process with the real
// `nerfcl train`), its `nerfcl render` of the first test view, and a `nerfcl view` child process.
#pragma once

#include <httplib.h>
#include <sys/types.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "support/child_end.h"

namespace nerfcl::testing {

struct ViewerModel {
  std::filesystem::path model;    // the model folder (default preset, lego_100 at 50x50, 60 steps)
  std::filesystem::path renders;  // `nerfcl render --split test --max-views 1` of it
};
const ViewerModel& trained_viewer_model();

// `nerfcl view --model DIR --port 0 [extra]`, started in the constructor (which waits for the line
// with its URL); stop() sends SIGTERM and returns how it ended (the destructor stops it too).
class ViewerProcess {
 public:
  explicit ViewerProcess(const std::filesystem::path& model_dir, const std::string& extra_args = "");
  ~ViewerProcess();
  ViewerProcess(const ViewerProcess&) = delete;
  ViewerProcess& operator=(const ViewerProcess&) = delete;
  int port() const { return port_; }
  pid_t pid() const { return pid_; }  // the viewer itself (the shell that starts it execs it)
  bool running() const;               // the process has not exited
  ChildEnd stop();                    // an exit (143 when it handled the SIGTERM) or a death by a signal

 private:
  pid_t pid_ = -1;
  int port_ = 0;
};

// "%.9g"-formatted comma-separated numbers (floats round-trip exactly through 9 significant digits).
std::string number_list(const float* values, int count);

// GET path on the viewer: its JSON (REQUIREs a 200).
nlohmann::json get_json(httplib::Client& client, const std::string& path);
// The frame query for a view of /api/info (its exact pose and intrinsics), plus `extra` parameters.
std::string frame_query(const nlohmann::json& view, const std::string& extra = "");
// A view's request rescaled to a square frame of `side` pixels (same field of view).
std::string sized_query(const nlohmann::json& view, int side, const std::string& extra);
// The view of /api/info named `name` (FAILs when there is none).
const nlohmann::json& find_view(const nlohmann::json& info, const std::string& name);

}  // namespace nerfcl::testing
