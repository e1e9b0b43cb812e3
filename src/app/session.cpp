// Device opening shared by train, eval, render and bench.
#include "session.h"

#include <iostream>

#include "nerfcl/cl/gemm_tuning.h"

namespace nerfcl::app {

std::unique_ptr<Context> open_device(const std::string& selector) {
  auto ctx = Context::open(selector);
  std::cerr << "device: [" << ctx->info().index << "] " << ctx->info().device_name << " (" << ctx->info().platform_name
            << ", driver " << ctx->info().driver_version << ")\n";
  apply_gemm_tuning(*ctx);  // the device's saved CLBlast parameters, or a one-line hint
  return ctx;
}

}  // namespace nerfcl::app
