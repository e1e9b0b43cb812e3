// What the viewer's tests share: a small trained model (trained once per test process with the real
// `nerfcl train`), its `nerfcl render` of the first test view, and a `nerfcl view` child process.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <string>

namespace nerfcl::testing {

struct ViewerModel {
  std::filesystem::path model;    // the model folder (default preset, lego_100 at 50x50, 60 steps)
  std::filesystem::path renders;  // `nerfcl render --split test --max-views 1` of it
};
const ViewerModel& trained_viewer_model();

// `nerfcl view --model DIR --port 0 [extra]`, started in the constructor (which waits for the line
// with its URL); stop() sends SIGTERM and returns the exit status (the destructor stops it too).
class ViewerProcess {
 public:
  explicit ViewerProcess(const std::filesystem::path& model_dir, const std::string& extra_args = "");
  ~ViewerProcess();
  ViewerProcess(const ViewerProcess&) = delete;
  ViewerProcess& operator=(const ViewerProcess&) = delete;
  int port() const { return port_; }
  bool running() const;  // the process has not exited
  int stop();            // exit code (128 + signal for a signal it did not handle), -1 when unknown

 private:
  pid_t pid_ = -1;
  int port_ = 0;
};

// "%.9g"-formatted comma-separated numbers (floats round-trip exactly through 9 significant digits).
std::string number_list(const float* values, int count);

}  // namespace nerfcl::testing
