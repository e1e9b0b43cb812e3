// BenchMetadata from the device and the build facts of gemm_tuning.h.
#include "bench_metadata.h"

#include "nerfcl/cl/gemm_tuning.h"

namespace nerfcl::app {

namespace {
// CSV comment values stay on one line whatever a driver reports.
std::string one_line(std::string text) {
  for (char& c : text)
    if (c == '\n' || c == '\r') c = ' ';
  return text;
}
}  // namespace

nlohmann::json BenchMetadata::to_json() const {
  return {{"device", device},
          {"driver", driver},
          {"clblast", clblast},
          {"pocl", pocl.empty() ? nlohmann::json() : nlohmann::json(pocl)},
          {"git_revision", git_revision},
          {"date", date}};
}

std::string BenchMetadata::csv_comments() const {
  return "# device: " + one_line(device) + "\n# driver: " + one_line(driver) + "\n# clblast: " + one_line(clblast) +
         "\n# pocl: " + (pocl.empty() ? std::string("none") : one_line(pocl)) + "\n# git: " + one_line(git_revision) +
         "\n# date: " + one_line(date) + "\n";
}

BenchMetadata bench_metadata(const DeviceInfo& device) {
  return BenchMetadata{device.device_name,   device.driver_version, clblast_version_string(),
                       pocl_version(device), nerfcl_git_revision(), utc_timestamp()};
}

}  // namespace nerfcl::app
