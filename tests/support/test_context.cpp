// Shared test context and helpers.
#include "test_context.h"

#include <sys/wait.h>

#include <cstdio>

namespace nerfcl::testing {

namespace {
std::unique_ptr<Context>& context_slot() {
  static std::unique_ptr<Context> context;
  return context;
}
}  // namespace

Context& test_context() {
  std::unique_ptr<Context>& context = context_slot();
  if (!context) context = Context::open("");
  return *context;
}

void release_test_context() { context_slot().reset(); }

bool on_simulator() { return test_context().info().platform_name.find("Oclgrind") != std::string::npos; }

std::size_t lane_size(std::size_t full, std::size_t simulator) { return on_simulator() ? simulator : full; }

std::vector<float> random_floats(std::size_t count, float lo, float hi, std::uint32_t seed) {
  std::mt19937 generator(seed);
  std::uniform_real_distribution<float> distribution(lo, hi);
  std::vector<float> values(count);
  for (float& v : values) v = distribution(generator);
  return values;
}

CommandResult run_command(const std::string& command) {
  CommandResult result;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  std::size_t got;
  while ((got = fread(buffer, 1, sizeof(buffer), pipe)) > 0) result.output.append(buffer, got);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

CommandResult run_nerfcl(const std::string& args) { return run_command(std::string(NERFCL_BINARY) + " " + args); }

}  // namespace nerfcl::testing
