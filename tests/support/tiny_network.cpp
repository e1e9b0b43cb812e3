// The tiny network of the pipeline tests (see tiny_network.h).
#include "support/tiny_network.h"

namespace nerfcl::testing {

TrainConfig tiny_network() {
  TrainConfig c;
  c.depth = 2;
  c.width = 32;
  c.skip_layer = 0;
  c.view_width = 16;
  c.position_levels = 4;
  c.direction_levels = 2;
  c.hierarchical = false;
  c.near_plane = 2.0f;
  c.far_plane = 6.0f;
  c.steps = 1;
  c.seed = 11;
  return c;
}

}  // namespace nerfcl::testing
