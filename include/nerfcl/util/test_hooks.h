// Every fault-injection hook of nerfcl, in one place. The test suite reaches faults through these and
// nothing else; a normal run sets none of them. A value set is parsed strictly: a malformed one is an
// Error naming the variable, before anything is written (docs/reliability.md lists them for users).
//
//   NERFCL_FAULT_INJECT=<point>:<n>  SIGKILLs this process at <point> of its n-th checkpoint save (n >= 1,
//       counted per process; read by save_checkpoint and checked when `nerfcl train` starts):
//       "mid-write" once half of the new file is written and synced under its temporary name,
//       "between-renames" once the current file has become the previous copy and before the new one
//       takes its name.
//   NERFCL_TEST_DRIFT_AT=<step>  before step <step> (>= 0), rank 1 of a data-parallel `nerfcl train`
//       nudges its first weight by 1e-3, as a replica that drifted would, for the replica check to repair.
//   TrainOptions::inject_nan_at, inject_nan_moments_at, inject_gradient_overflow_at, inject_drift_at
//       (nerfcl/train/trainer.h): library fields, -1 (never) by default, set by tests that call train()
//       themselves; no command-line option reaches them, and only NERFCL_TEST_DRIFT_AT sets one.
#pragma once

#include <optional>
#include <string>

namespace nerfcl {

constexpr const char* kFaultInjectEnvVar = "NERFCL_FAULT_INJECT";
constexpr const char* kDriftAtEnvVar = "NERFCL_TEST_DRIFT_AT";

struct FaultInjection {
  std::string point;   // "mid-write" or "between-renames"
  long long save = 0;  // the 1-based checkpoint save of this process it applies to
};

// NERFCL_FAULT_INJECT's value; nullopt when it is unset or empty.
std::optional<FaultInjection> fault_injection_from_environment();

// NERFCL_TEST_DRIFT_AT's step; -1 when it is unset or empty.
long long drift_step_from_environment();

}  // namespace nerfcl
