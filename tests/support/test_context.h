// The one OpenCL context of a test process (PoCL builds are slow, so programs are built once and
// shared by every test case). The device comes from $NERFCL_DEVICE, else the default selection.
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl::testing {

Context& test_context();
// Releases it before main returns: left to static destruction, it would be released after the OpenCL
// implementation's own globals may be gone (Oclgrind's preloaded runtime then corrupts the heap at exit).
void release_test_context();

// True when the tests run on Oclgrind, the strict simulator of the second lane (`ctest -L strict`): it
// executes kernels ~10^3 times slower, so the kernel tests that need big sizes for coverage shrink them
// there (lane_size) and keep every check. Cases the lane leaves to PoCL are named by its filters
// (tests/CMakeLists.txt).
bool on_simulator();
// full on a real device, simulator on Oclgrind.
std::size_t lane_size(std::size_t full, std::size_t simulator);

// Value written into output buffers before a kernel runs, so unwritten elements are caught.
constexpr float kPoison = 1.2345678e30f;

// Seeded random floats in [lo, hi) (std::mt19937 with a fixed seed per call site).
std::vector<float> random_floats(std::size_t count, float lo, float hi, std::uint32_t seed);

// Exit code and output (stdout and stderr together) of a shell command; exit_code -1 when it did not
// exit normally or could not start.
struct CommandResult {
  int exit_code = -1;
  std::string output;
};
CommandResult run_command(const std::string& command);
// run_command of the nerfcl executable under test with the given arguments.
CommandResult run_nerfcl(const std::string& args);

}  // namespace nerfcl::testing
