// Builds the radiance field a training config names ("vanilla" now; "hash" beside it).
#pragma once

#include <memory>

#include "nerfcl/nn/field.h"
#include "nerfcl/train/config.h"

namespace nerfcl {

// capacity: most samples per forward; seed: initialisation seed of this network.
std::unique_ptr<RadianceField> make_field(Context& ctx, const TrainConfig& config, std::size_t capacity, cl_uint seed);

}  // namespace nerfcl
