// What every compute command does first: open the selected OpenCL device and apply its saved GEMM
// tuning (one hint line when the device has none).
#pragma once

#include <memory>
#include <string>

#include "nerfcl/cl/context.h"

namespace nerfcl::app {

std::unique_ptr<Context> open_device(const std::string& selector);

}  // namespace nerfcl::app
