// TrainConfig: defaults are valid, JSON round-trips, bad values and unknown fields are rejected.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "nerfcl/train/config.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;

TEST_CASE("default config validates and round-trips through JSON", "[train][config]") {
  TrainConfig config;
  CHECK_NOTHROW(config.validate());
  CHECK(config.position_dim() == 63);
  CHECK(config.direction_dim() == 27);
  config.batch_rays = 777;
  config.hierarchical = false;
  config.density_activation = "softplus";
  config.render_supersample = 3;
  config.render_march_samples = 512;
  const TrainConfig back = TrainConfig::from_json(config.to_json());
  CHECK(back.to_json() == config.to_json());
  CHECK(back.batch_rays == 777);
  CHECK(back.render_supersample == 3);
  CHECK(back.render_march_samples == 512);
  // A model saved before rendering had its own settings renders as it trained.
  const TrainConfig older = TrainConfig::from_json(nlohmann::json::object());
  CHECK(older.render_supersample == 0);
  CHECK(older.render_march_samples == 0);
  // Rendering's settings are not a different run: a resume may change them (a training field still is).
  TrainConfig plain = back;
  plain.render_supersample = 0;
  plain.render_march_samples = 0;
  CHECK(back.result_differences(plain).empty());
  plain.batch_rays = 778;
  CHECK(back.result_differences(plain) == std::vector<std::string>{"batch_rays"});
}

TEST_CASE("config rejects unknown fields, wrong types and out-of-range values", "[train][config]") {
  CHECK_THROWS_WITH(TrainConfig::from_json({{"batch_ray", 5}}), Catch::Contains("unknown config field 'batch_ray'"));
  CHECK_THROWS_WITH(TrainConfig::from_json({{"batch_rays", "many"}}),
                    Catch::Contains("'batch_rays' has the wrong type"));
  TrainConfig config;
  config.batch_rays = 0;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("batch_rays"));
  config = TrainConfig();
  config.density_activation = "tanh";
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("must be one of"));
  config = TrainConfig();
  config.near_plane = 5;
  config.far_plane = 2;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("far_plane must be greater"));
  config = TrainConfig();
  config.steps = 0;
  config.epochs = 0;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("no length"));
  config = TrainConfig();
  config.contract_inner_scale = 0;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("contract_inner_scale"));
  config = TrainConfig();
  config.occupancy_threshold = -1;  // "by the scene": resolve_scene_space sets it
  CHECK_NOTHROW(config.validate());
  config.occupancy_threshold = std::nanf("");
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("occupancy_threshold"));
  config.occupancy_threshold = 1.5f;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("occupancy_threshold"));
  config = TrainConfig();
  config.skip_empty = true;
  config.hierarchical = false;
  config.distortion_weight = -0.01f;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("distortion_weight"));
  config.distortion_weight = 0.01f;
  CHECK_NOTHROW(config.validate());
  config.skip_empty = false;  // the stratified passes have no distortion loss
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("distortion_weight needs skip_empty"));
  config = TrainConfig();
  config.learning_rate = 1e9f;
  CHECK_THROWS_WITH(config.validate(), Catch::Contains("learning_rate"));
  CHECK_THROWS_WITH(TrainConfig::load("/nonexistent/config.json"), Catch::Contains("cannot open config file"));
}

TEST_CASE("every shipped config in configs/ loads and validates", "[train][config]") {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(NERFCL_SOURCE_DIR) / "configs";
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".json") continue;
    INFO(entry.path());
    TrainConfig config;
    REQUIRE_NOTHROW(config = TrainConfig::load(entry.path().string()));
    CHECK_NOTHROW(config.validate());
    CHECK(fs::exists(fs::path(NERFCL_SOURCE_DIR) / config.data));
    ++count;
  }
  CHECK(count >= 3);
}

TEST_CASE("rendering settings replace a saved model's own where given", "[train][config]") {
  TrainConfig saved;
  saved.supersample = 2;
  saved.render_supersample = 3;
  saved.render_march_samples = 512;
  RenderSettings keep;  // -1, -1: the model's own
  CHECK(keep.applied_to(saved).to_json() == saved.to_json());
  RenderSettings fast;
  fast.supersample = 0;  // as trained
  fast.march_samples = 0;
  const TrainConfig as_trained = fast.applied_to(saved);
  CHECK(as_trained.render_supersample == 0);
  CHECK(as_trained.render_march_samples == 0);
  RenderSettings one;
  one.supersample = 1;
  CHECK(one.applied_to(saved).render_supersample == 1);
  CHECK(one.applied_to(saved).render_march_samples == 512);
  RenderSettings bad;
  bad.supersample = 9;
  CHECK_THROWS_WITH(bad.applied_to(saved), Catch::Contains("render_supersample"));
}
