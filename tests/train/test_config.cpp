// TrainConfig: defaults are valid, JSON round-trips, bad values and unknown fields are rejected.
#include <catch2/catch.hpp>
#include <filesystem>

#include "nerfcl/train/config.h"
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
  const TrainConfig back = TrainConfig::from_json(config.to_json());
  CHECK(back.to_json() == config.to_json());
  CHECK(back.batch_rays == 777);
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
