// The facts every benchmark result file records, so rows from different machines and vendors can be
// put in one table: device, driver, CLBlast and PoCL versions, git revision and date.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "nerfcl/cl/device.h"

namespace nerfcl::app {

struct BenchMetadata {
  std::string device;        // OpenCL device name
  std::string driver;        // the device's driver version
  std::string clblast;       // "1.5.3"
  std::string pocl;          // "3.1", "" when the platform is not PoCL
  std::string git_revision;  // short hash at configure time, "unknown" outside a checkout
  std::string date;          // UTC, ISO 8601

  // Flat keys, the same as `nerfcl bench gemm` writes: device, driver, clblast, pocl (null when not
  // PoCL), git_revision, date. Callers add their own fields next to them.
  nlohmann::json to_json() const;
  // "# device: ...\n# driver: ...\n# clblast: ...\n# pocl: ...\n# git: ...\n# date: ...\n" for the
  // top of a CSV file (pocl "none" when not PoCL).
  std::string csv_comments() const;
};

// The metadata of a result taken now on device.
BenchMetadata bench_metadata(const DeviceInfo& device);

}  // namespace nerfcl::app
