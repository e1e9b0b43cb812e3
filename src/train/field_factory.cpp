// TrainConfig -> RadianceField.
#include "nerfcl/train/field_factory.h"

#include "nerfcl/nn/hash_field.h"
#include "nerfcl/nn/vanilla_field.h"

namespace nerfcl {

std::unique_ptr<RadianceField> make_field(Context& ctx, const TrainConfig& config, std::size_t capacity, cl_uint seed) {
  if (config.model == "vanilla") {
    VanillaFieldConfig field;
    field.mlp.depth = config.depth;
    field.mlp.width = config.width;
    field.mlp.skips = config.skip_layer >= 0 ? std::vector<int>{config.skip_layer} : std::vector<int>{};
    field.mlp.use_view_dirs = config.view_dirs;
    field.mlp.view_width = config.view_width;
    field.mlp.position_dim = config.position_dim();
    field.mlp.direction_dim = config.direction_dim();
    field.position = FrequencyEncoding{config.position_levels, config.include_input, false};
    field.direction = FrequencyEncoding{config.direction_levels, config.include_input, false};
    field.adam.epsilon = config.adam_epsilon;
    field.schedule.initial = config.learning_rate;
    field.schedule.decay_rate = config.lr_decay_rate;
    field.schedule.decay_steps = config.lr_decay_steps;
    return std::make_unique<VanillaField>(ctx, field, capacity, seed);
  }
  if (config.model == "hash") {
    require(config.scene_box.size() == 6, "the hash model needs a resolved scene_box");
    HashFieldConfig field;
    field.grid.levels = config.hash_levels;
    field.grid.log2_table_size = config.hash_log2_table_size;
    field.grid.finest_resolution = config.hash_finest_resolution;
    field.schedule.initial = config.hash_learning_rate;
    field.sparse_table_update = config.hash_sparse_update;
    field.schedule.decay_rate = config.lr_decay_rate;
    field.schedule.decay_steps = config.lr_decay_steps;
    const std::array<float, 3> lo{config.scene_box[0], config.scene_box[1], config.scene_box[2]};
    const std::array<float, 3> hi{config.scene_box[3], config.scene_box[4], config.scene_box[5]};
    return std::make_unique<HashField>(ctx, field, lo, hi, capacity, seed);
  }
  throw Error("unknown model '" + config.model + "'");
}

}  // namespace nerfcl
