// Device opening shared by train, eval, render and bench.
#include "session.h"

#include <iostream>

namespace nerfcl::app {

std::unique_ptr<Context> open_device(const std::string& selector) {
  auto ctx = Context::open(selector);
  std::cerr << "device: [" << ctx->info().index << "] " << ctx->info().device_name << " (" << ctx->info().platform_name
            << ", driver " << ctx->info().driver_version << ")\n";
  return ctx;
}

}  // namespace nerfcl::app
