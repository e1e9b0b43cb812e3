// The quality study (src/app/quality_study.h): budget and label parsing, rows from a run's
// evaluations, the CSV / JSON / SVG files, the command's errors, and one short run on a tiny scene.
#include <sys/wait.h>

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "../../src/app/quality_study.h"
#include "support/test_context.h"

using nerfcl::EvalPoint;
using nerfcl::app::QualityRow;

namespace {

nerfcl::app::BenchMetadata sample_meta() {
  return {"Test Device <x>", "9.9", "1.5.3", "3.1", "abc1234", "2024-01-02T03:04:05Z"};
}

std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

using Run = nerfcl::testing::CommandResult;
using nerfcl::testing::run_nerfcl;

}  // namespace

TEST_CASE("budgets parse sorted and reject what is not a positive number of seconds", "[bench]") {
  CHECK(nerfcl::app::parse_budgets("100, 20,45,20") == std::vector<double>{20, 45, 100});
  CHECK(nerfcl::app::parse_budgets("2.5") == std::vector<double>{2.5});
  for (const char* bad : {"", " ", "0", "-5", "nan", "inf", "10,abc", "10,,20", "10,", "5s"}) {
    INFO("'" << bad << "'");
    CHECK_THROWS_AS(nerfcl::app::parse_budgets(bad), nerfcl::Error);
  }
  CHECK_THROWS_WITH(nerfcl::app::parse_budgets("10,-1"), Catch::Contains("positive"));
  CHECK(nerfcl::app::split_list(" cpu , cpu-hash", "--configs") == std::vector<std::string>{"cpu", "cpu-hash"});
  CHECK_THROWS_WITH(nerfcl::app::split_list("", "--configs"), Catch::Contains("--configs"));
}

TEST_CASE("labels are preset names or file stems, made unique", "[bench]") {
  CHECK(nerfcl::app::quality_labels({"cpu", "configs/fast.json", "/x/fast.json", "cpu", "my.json"}) ==
        std::vector<std::string>{"cpu", "fast", "fast-2", "cpu-2", "my"});
}

TEST_CASE("the study trains for the largest budget only", "[bench]") {
  nerfcl::TrainConfig config;
  config.steps = 500;
  config.epochs = 3;
  config.eval_every = 10;
  config.eval_every_seconds = 60;
  const nerfcl::TrainConfig c = nerfcl::app::quality_train_config(config, 210.0);
  CHECK(c.time_budget == 210.0);
  CHECK(c.steps == 0);
  CHECK(c.epochs == 0);
  CHECK(c.eval_every == 0);
  CHECK(c.eval_every_seconds == 0);
  CHECK(c.checkpoint_every >= (std::int64_t(1) << 40));
  CHECK_NOTHROW(c.validate());
}

TEST_CASE("rows take the first evaluation at each budget and the final one at the last", "[bench]") {
  const std::vector<double> budgets = {2, 4};
  // Budget marks at 2.5 s and 4.2 s, then the final evaluation of the same step.
  auto rows = nerfcl::app::quality_rows("cpu", budgets, {{3, 2.5, 10.0}, {5, 4.2, 12.0}, {5, 4.2, 12.5}});
  REQUIRE(rows.size() == 2);
  CHECK(rows[0].budget_s == 2);
  CHECK(rows[0].seconds == 2.5);
  CHECK(rows[0].steps == 3);
  CHECK(rows[0].psnr_db == 10.0);
  CHECK(rows[1].budget_s == 4);
  CHECK(rows[1].steps == 5);
  CHECK(rows[1].psnr_db == 12.5);
  // One long step crossed both budgets: both rows are that evaluation.
  rows = nerfcl::app::quality_rows("cpu", budgets, {{1, 4.5, 9.0}, {1, 4.5, 9.0}});
  REQUIRE(rows.size() == 2);
  CHECK(rows[0].seconds == 4.5);
  CHECK(rows[1].seconds == 4.5);
  // Interrupted before the last budget: no row for it.
  rows = nerfcl::app::quality_rows("cpu", budgets, {{3, 2.5, 10.0}});
  REQUIRE(rows.size() == 1);
  CHECK(rows[0].budget_s == 2);
  CHECK(nerfcl::app::quality_rows("cpu", budgets, {}).empty());
}

TEST_CASE("the CSV, JSON and SVG carry the metadata and the rows", "[bench]") {
  const std::vector<QualityRow> rows = {{"cpu", 2, 2.5, 3, 10.0, 0.0, true},
                                        {"cpu", 4, 4.25, 5, 12.5},
                                        {"hash, small", 2, 3.0, 2, 11.0},
                                        {"hash, small", 4, 3.0, 2, 11.0}};
  const auto meta = sample_meta();
  const std::string csv = nerfcl::app::quality_csv(meta, rows);
  CHECK(csv ==
        "# device: Test Device <x>\n# driver: 9.9\n# clblast: 1.5.3\n# pocl: 3.1\n# git: abc1234\n"
        "# date: 2024-01-02T03:04:05Z\n"
        "config,budget_s,seconds,steps,psnr_db,evals_per_ray,constant_image\n"
        "cpu,2.000,2.500,3,10.0000,0.00,1\n"
        "cpu,4.000,4.250,5,12.5000,0.00,0\n"
        "\"hash, small\",2.000,3.000,2,11.0000,0.00,0\n"
        "\"hash, small\",4.000,3.000,2,11.0000,0.00,0\n");
  auto other = meta;
  other.pocl = "";
  CHECK(nerfcl::app::quality_csv(other, {}).find("# pocl: none\n") != std::string::npos);

  const nlohmann::json json = nerfcl::app::quality_json(meta, {2, 4}, rows);
  for (const char* key : {"device", "driver", "clblast", "pocl", "git_revision", "date"}) CHECK(json.contains(key));
  CHECK(json["device"] == "Test Device <x>");
  CHECK(json["budgets_s"] == nlohmann::json({2.0, 4.0}));
  REQUIRE(json["rows"].size() == 4);
  CHECK(json["rows"][1]["psnr_db"] == 12.5);
  CHECK(json["rows"][2]["config"] == "hash, small");
  CHECK(other.to_json()["pocl"].is_null());

  const std::string svg = nerfcl::app::quality_svg(meta, rows);
  CHECK(svg.find("Test Device &lt;x&gt;") != std::string::npos);
  std::size_t polylines = 0;
  for (std::size_t at = svg.find("<polyline"); at != std::string::npos; at = svg.find("<polyline", at + 1)) ++polylines;
  CHECK(polylines == 2);
  // Two points for cpu, one for hash (both its budgets were the same evaluation), two legend markers.
  std::size_t circles = 0;
  for (std::size_t at = svg.find("<circle"); at != std::string::npos; at = svg.find("<circle", at + 1)) ++circles;
  CHECK(circles == 2 + 1 + 2);
  CHECK(nerfcl::app::format_quality_table(rows).find("hash, small") != std::string::npos);
}

TEST_CASE("nerfcl bench quality rejects bad options before training", "[bench]") {
  namespace fs = std::filesystem;
  const fs::path out = fs::temp_directory_path() / "nerfcl_quality_cli_out";
  fs::remove_all(out);
  struct Case {
    std::string args, message;
  };
  const std::string o = " --out " + out.string();
  const Case cases[] = {
      {"bench quality --budgets 0" + o, "positive"},
      {"bench quality --budgets -5" + o, "positive"},
      {"bench quality --budgets nan" + o, "positive"},
      {"bench quality --budgets 10,abc" + o, "'abc' is not a number"},
      {"bench quality --budgets ''" + o, "empty"},
      {"bench quality --configs ''" + o, "--configs: the list is empty"},
      {"bench quality --configs cpu,,cpu-hash" + o, "empty item"},
      {"bench quality --configs nosuchpreset" + o, "no preset or config file 'nosuchpreset'"},
      {"bench quality --eval-views 0" + o, "--eval-views"},
      {"bench quality --downscale 0" + o, "downscale"},
      {"bench quality --bogus 1" + o, "invalid options"},
  };
  for (const Case& c : cases) {
    INFO("nerfcl " << c.args);
    const Run run = run_nerfcl(c.args);
    INFO(run.output);
    CHECK(run.exit_code != 0);
    CHECK(run.output.find(c.message) != std::string::npos);
  }
  CHECK_FALSE(fs::exists(out));
  const Run list = run_nerfcl("bench --help");
  CHECK(list.exit_code == 0);
  for (const char* name : {"quality", "step", "kernels", "gemm"}) CHECK(list.output.find(name) != std::string::npos);
  for (const char* name : {"quality", "step", "kernels"}) {
    const Run help = run_nerfcl(std::string("bench ") + name + " --help");
    INFO(name << ": " << help.output);
    CHECK(help.exit_code == 0);
    CHECK(help.output.find("sage") != std::string::npos);
  }
  const Run bad_step = run_nerfcl("bench step --frobnicate");
  CHECK(bad_step.exit_code != 0);
  CHECK_THAT(bad_step.output, Catch::Contains("frobnicate") && Catch::Contains("does not exist"));
}

TEST_CASE("a short quality study on a tiny scene gives ordered, finite rows", "[bench]") {
  namespace fs = std::filesystem;
  const fs::path out = fs::temp_directory_path() / "nerfcl_quality_e2e";
  fs::remove_all(out);
  // Two small models on the 25×25 lego: a few steps each fit the 2 s and 4 s budgets.
  auto small = [](const std::string& preset) {
    nerfcl::TrainConfig c = nerfcl::TrainConfig::load(std::string(NERFCL_SOURCE_DIR) + "/configs/" + preset + ".json");
    c.data = std::string(NERFCL_SOURCE_DIR) + "/data/lego_100";
    c.downscale = 4;
    c.batch_rays = 256;
    c.max_test_views = 2;
    c.eval_views = 1;
    c.log_every = 1000;
    c.train_background = "fixed";  // the study's bookkeeping, not the recipe: its first steps clear the 8 dB floor
    return c;
  };
  nerfcl::app::QualityStudy study;
  nerfcl::TrainConfig vanilla = small("cpu");
  vanilla.coarse_samples = 16;
  vanilla.fine_samples = 16;
  nerfcl::TrainConfig hash = small("cpu-hash");
  hash.coarse_samples = 32;
  hash.hash_levels = 8;
  hash.hash_log2_table_size = 14;
  hash.hash_finest_resolution = 128;
  study.entries = {{"vanilla", vanilla}, {"hash", hash}};
  study.budgets = {2, 4};
  study.out_dir = out.string();
  const nerfcl::app::QualityResult result = nerfcl::app::run_quality_study(nerfcl::testing::test_context(), study);
  INFO(nerfcl::app::format_quality_table(result.rows));
  CHECK(result.status == nerfcl::TrainStatus::Finished);
  REQUIRE(result.rows.size() == 4);
  for (std::size_t i = 0; i < result.rows.size(); ++i) {
    const QualityRow& r = result.rows[i];
    CHECK(r.config == (i < 2 ? "vanilla" : "hash"));
    CHECK(r.budget_s == (i % 2 == 0 ? 2.0 : 4.0));
    CHECK(r.seconds >= r.budget_s);
    CHECK(r.steps >= 1);
    CHECK(std::isfinite(r.psnr_db));
    CHECK(r.psnr_db > 8.0);
    if (i % 2 == 1) {
      CHECK(r.seconds >= result.rows[i - 1].seconds);
      CHECK(r.steps >= result.rows[i - 1].steps);
    }
  }
  const std::string csv = read_text(out / "quality.csv");
  CHECK(csv.rfind("# device: " + result.meta.device + "\n", 0) == 0);
  CHECK(csv.find("\nconfig,budget_s,seconds,steps,psnr_db,evals_per_ray,constant_image\n") != std::string::npos);
  CHECK(csv.find("\nvanilla,2.000,") != std::string::npos);
  CHECK(nlohmann::json::parse(read_text(out / "quality.json"))["rows"].size() == 4);
  CHECK(read_text(out / "quality.svg").find("</svg>") != std::string::npos);
  CHECK(fs::exists(out / "vanilla" / "checkpoint.bin"));
  CHECK(fs::exists(out / "hash" / "metrics.csv"));
  // A second study into the same folder stops before training anything.
  CHECK_THROWS_WITH(nerfcl::app::run_quality_study(nerfcl::testing::test_context(), study),
                    Catch::Contains("already holds a trained model"));
  fs::remove_all(out);
}
