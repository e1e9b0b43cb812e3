// The command-line face of TrainConfig: every field as an option, applied over a preset or --config.
#pragma once

#include <cxxopts.hpp>

#include "nerfcl/train/config.h"
#include "nerfcl/train/model_io.h"

namespace nerfcl::app {

// Adds one option per TrainConfig field (e.g. --batch-rays, --no-hierarchical) to options.
void add_train_config_options(cxxopts::Options& options);
// Applies the options the user actually gave on top of config.
void apply_train_config_options(const cxxopts::ParseResult& parsed, TrainConfig& config);

// --render-supersample and --render-march-samples of the commands that render a saved model (eval, render,
// view), and the settings they give (-1 where not given: the model's own).
void add_render_options(cxxopts::Options& options);
RenderSettings render_settings(const cxxopts::ParseResult& parsed);

// Resolves a path relative to the working directory, else to the source tree (for data/ and configs/
// when nerfcl runs from elsewhere); returns it unchanged when neither exists.
std::string resolve_project_path(const std::string& path);

// A folder name that does not exist yet: prefix + local date-time (e.g. "runs/20261213-171500"), with
// "-2", "-3", ... appended when that exists.
std::string fresh_stamped_folder(const std::string& prefix);

// configs/<name>.json of a preset ("cpu", "seed", "seed-no-hierarchical", ...), or a file path.
TrainConfig load_preset(const std::string& name_or_path);

}  // namespace nerfcl::app
