// Shared test context and helpers.
#include "test_context.h"

namespace nerfcl::testing {

Context& test_context() {
  static std::unique_ptr<Context> context = Context::open("");
  return *context;
}

std::vector<float> random_floats(std::size_t count, float lo, float hi, std::uint32_t seed) {
  std::mt19937 generator(seed);
  std::uniform_real_distribution<float> distribution(lo, hi);
  std::vector<float> values(count);
  for (float& v : values) v = distribution(generator);
  return values;
}

}  // namespace nerfcl::testing
