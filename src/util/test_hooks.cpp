// The test hooks' variables, parsed strictly (see test_hooks.h).
#include "nerfcl/util/test_hooks.h"

#include <cstdlib>
#include <limits>

#include "nerfcl/util/error.h"
#include "nerfcl/util/parse_number.h"

namespace nerfcl {

std::optional<FaultInjection> fault_injection_from_environment() {
  const char* spec = std::getenv(kFaultInjectEnvVar);
  if (!spec || !*spec) return std::nullopt;
  const std::string text(spec);
  const std::size_t colon = text.find(':');
  FaultInjection fault;
  if (colon != std::string::npos) {
    fault.point = text.substr(0, colon);
    fault.save = parse_integer(text.substr(colon + 1)).value_or(0);
  }
  if ((fault.point != "mid-write" && fault.point != "between-renames") || fault.save < 1)
    throw Error(std::string(kFaultInjectEnvVar) + "='" + text +
                "': expected mid-write:<n> or between-renames:<n>, n >= 1 (a test hook; unset it for a normal run)");
  return fault;
}

long long drift_step_from_environment() {
  const char* text = std::getenv(kDriftAtEnvVar);
  if (!text || !*text) return -1;
  return parse_integer_in(text, 0, std::numeric_limits<long long>::max(),
                          std::string(kDriftAtEnvVar) + " (a test hook; unset it for a normal run)");
}

}  // namespace nerfcl
