// The smallest vanilla network the pipeline tests train (2×32 trunk, 16-wide view layer, L = 4 / 2
// frequencies, near 2, far 6, one network, seed 11): big enough to exercise every layer, fast on any device.
#pragma once

#include "nerfcl/train/config.h"

namespace nerfcl::testing {

TrainConfig tiny_network();

}  // namespace nerfcl::testing
