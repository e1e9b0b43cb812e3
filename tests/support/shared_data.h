// The shared data folder (../shared/data beside the source tree): captures and datasets too large for
// the repository. Tests that need it ask have_shared_data first. Outside CI a missing folder skips their
// checks with a warning; in CI (CI=true) it fails the test, so a CI run never passes without them.
#pragma once

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace nerfcl::testing {

inline std::string shared_data_root() { return NERFCL_SHARED_DATA_DIR; }

// CI=true (or 1) in the environment, as CI services set it.
inline bool running_in_ci() {
  const char* ci = std::getenv("CI");
  return ci && (std::string(ci) == "true" || std::string(ci) == "1");
}

// True when the shared data folder holds `relative`; otherwise FAIL in CI, else WARN and false.
inline bool have_shared_data(const std::string& relative) {
  const std::string path = shared_data_root() + "/" + relative;
  if (std::filesystem::exists(path)) return true;
  if (running_in_ci()) FAIL("shared data '" << path << "' not found, and CI=true: the checks that need it must run");
  WARN("shared data '" << relative << "' not found under " << shared_data_root() << "; checks skipped");
  return false;
}

}  // namespace nerfcl::testing
