// `nerfcl bench report` (src/app/results_report.h): the results table from records, their raw files and
// their checks, the README section between its markers, the command's --check / --write; and the
// README's own table against the records under bench/results/.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "../../src/app/results_report.h"
#include "support/test_context.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string read_text(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void write_text(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path) << text;
}

json metadata() {
  return {{"what", "a test record"},
          {"command", "build/nerfcl train --steps 10"},
          {"commit", "abc1234"},
          {"date", "2026-12-24"},
          {"device", {{"name", "Test CPU"}, {"driver", "1.0"}, {"cores", 2}, {"label", "test CPU, 2 cores"}}},
          {"tuning_record", false}};
}

// A results folder of three records: a, ordered second, writes its figures itself; b, ordered first, reads
// them from an eval file and a bench quality CSV; c adds no row.
fs::path make_results(const fs::path& root) {
  fs::remove_all(root);
  json a = metadata();
  a["table"] = {{"order", 2},
                {"rows",
                 {{{"scene", "lego"},
                   {"resolution", "100×100"},
                   {"preset", "cpu-hash-skip"},
                   {"budget", "600 s"},
                   {"steps", 12454},
                   {"psnr", 34.654},
                   {"ssim", 0.98549},
                   {"seconds_per_frame", 1.0712},
                   {"views", 25},
                   {"reference", {{"figure", "32.54"}, {"by", "NeRF"}, {"url", "https://example.org/nerf"}}}}}}};
  write_text(root / "a" / "record.json", a.dump(2));
  json b = metadata();
  b["table"] = {{"order", 1},
                {"rows",
                 {{{"scene", "chair"},
                   {"resolution", "800×800"},
                   {"preset", "p"},
                   {"budget", "10 min"},
                   {"eval", "eval.json"},
                   {"reference", {{"figure", "33.00"}, {"by", "(NeRF)"}}}},
                  {{"scene", "lego"},
                   {"resolution", "100×100"},
                   {"preset", "q"},
                   {"budget", "120 s"},
                   {"quality", {{"file", "quality.csv"}, {"config", "q@lego"}, {"budget_s", 120}}},
                   {"views", 5}}}}};
  write_text(root / "b" / "record.json", b.dump(2));
  write_text(root / "b" / "eval.json", json{{"psnr_mean", 27.305},
                                            {"ssim_mean", 0.9301},
                                            {"seconds_per_image", 13.2},
                                            {"model_step", 4110},
                                            {"views", {{{"index", 0}}, {{"index", 8}}, {{"index", 16}}}}}
                                           .dump());
  write_text(root / "b" / "quality.csv",
             "# device: Test CPU\nconfig,budget_s,seconds,steps,psnr_db,evals_per_ray,constant_image\n"
             "q@lego,60.000,60.1,1189,30.4429,13.20,0\nq@lego,120.000,120.075,2385,31.4859,13.20,0\n"
             "r@lego,120.000,120.0,2000,29.0,13.0,0\n");
  write_text(root / "c" / "record.json", metadata().dump(2));
  return root;
}

std::string load_error(const fs::path& root) {
  try {
    nerfcl::app::load_result_rows(root.string(), root.string());
  } catch (const nerfcl::Error& error) {
    return error.what();
  }
  return "";
}

}  // namespace

TEST_CASE("bench report builds the table from records, eval files and bench quality rows", "[bench][report]") {
  const fs::path root = make_results(fs::temp_directory_path() / "nerfcl_report_table");
  const std::string table = nerfcl::app::format_results_table(nerfcl::app::load_result_rows(root.string(), root));
  // Every figure rounded as the docs write it (PSNR 2 decimals, SSIM 3, counts grouped by thousands) and
  // linked to the file it was read from, relative to the link base; b's rows first (order 1).
  CHECK(table ==
        "| scene | resolution | preset | device | budget | steps | PSNR / SSIM (held-out views) | s / frame | peer or "
        "paper |\n|---|---|---|---|---|---|---|---|---|\n"
        "| chair | 800×800 | p | test CPU, 2 cores | 10 min | [4 110](b/eval.json) | [27.30 / 0.930](b/eval.json) (3 "
        "views) | [13.20](b/eval.json) | [33.00](b/record.json) (NeRF) |\n"
        "| lego | 100×100 | q | test CPU, 2 cores | 120 s | [2 385](b/quality.csv) | [31.49](b/quality.csv) (5 views) "
        "| — | — |\n"
        "| lego | 100×100 | cpu-hash-skip | test CPU, 2 cores | 600 s | [12 454](a/record.json) | [34.65 / "
        "0.985](a/record.json) (25 views) | [1.07](a/record.json) | [32.54](https://example.org/nerf) NeRF |\n");
  fs::remove_all(root);
}

TEST_CASE("bench report refuses a record that lacks its metadata or holds a broken figure", "[bench][report]") {
  const fs::path root = fs::temp_directory_path() / "nerfcl_report_errors";
  auto with = [&](const std::string& folder, const json& record) {
    make_results(root);
    write_text(root / folder / "record.json", record.dump());
    return load_error(root);
  };
  for (const char* field : {"what", "command", "commit", "date", "device", "tuning_record"}) {
    json record = metadata();
    record.erase(field);
    INFO(field);
    CHECK_THAT(with("c", record), Catch::Contains(std::string(field) + " is missing"));
  }
  json record = metadata();
  record["device"].erase("driver");
  CHECK_THAT(with("c", record), Catch::Contains("device.driver is missing"));
  record = metadata();
  record["tuning_record"] = "no";
  CHECK_THAT(with("c", record), Catch::Contains("tuning_record must be true or false"));
  record = metadata();
  record["commit"] = "session";
  CHECK_THAT(with("c", record), Catch::Contains("commit must be a commit hash"));

  json a = json::parse(read_text(make_results(root) / "a" / "record.json"));
  json row = a["table"]["rows"][0];
  a["table"]["rows"][0]["psnr"] = nullptr;  // JSON has no NaN: a missing measurement arrives as null
  CHECK_THAT(with("a", a), Catch::Contains("table.rows[0].psnr must be a number"));
  a["table"]["rows"][0] = row;
  a["table"]["rows"][0]["ssim"] = 1.5;
  CHECK_THAT(with("a", a), Catch::Contains("table.rows[0].ssim must be a number in"));
  a["table"]["rows"][0] = row;
  a["table"]["rows"][0]["eval"] = "eval.json";
  CHECK_THAT(with("a", a), Catch::Contains("exactly one of"));
  a["table"]["rows"][0].erase("psnr");
  CHECK_THAT(with("a", a), Catch::Contains("no file"));
  a["table"]["rows"][0]["eval"] = "../b/eval.json";
  CHECK_THAT(with("a", a), Catch::Contains("must name a file in the record's folder"));

  json b = json::parse(read_text(make_results(root) / "b" / "record.json"));
  b["table"]["rows"][1]["quality"]["config"] = "absent@lego";
  CHECK_THAT(with("b", b), Catch::Contains("has no row of 'absent@lego' at 120 s"));
  b["table"]["rows"][1]["quality"]["config"] = "q@lego";
  b["table"]["rows"][1]["quality"]["budget_s"] = 30;
  CHECK_THAT(with("b", b), Catch::Contains("has no row of 'q@lego' at 30 s"));
  make_results(root);
  write_text(root / "b" / "eval.json", json{{"psnr_mean", 27.3}}.dump());
  CHECK_THAT(load_error(root), Catch::Contains("ssim_mean is missing"));
  fs::remove_all(root);
  fs::create_directories(root);
  CHECK_THAT(load_error(root), Catch::Contains("no record.json"));
  fs::remove_all(root);
}

TEST_CASE("bench report replaces only the text between the README's markers", "[bench][report]") {
  using nerfcl::app::kResultsBegin;
  using nerfcl::app::kResultsEnd;
  const std::string readme =
      std::string("# title\n\nbefore\n") + kResultsBegin + "\n| old |\n" + kResultsEnd + "\nafter\n";
  CHECK(nerfcl::app::results_section(readme) == "| old |\n");
  const std::string replaced = nerfcl::app::replace_results_section(readme, "| new |\n| row |\n");
  CHECK(replaced ==
        std::string("# title\n\nbefore\n") + kResultsBegin + "\n| new |\n| row |\n" + kResultsEnd + "\nafter\n");
  CHECK(nerfcl::app::results_section(replaced) == "| new |\n| row |\n");
  CHECK_THROWS_WITH(nerfcl::app::results_section("no markers\n"), Catch::Contains("found 0 and 0"));
  CHECK_THROWS_WITH(nerfcl::app::results_section(readme + kResultsBegin + "\n"), Catch::Contains("found 2 and 1"));
  CHECK_THROWS_AS(nerfcl::app::results_section(std::string(kResultsEnd) + "\n" + kResultsBegin + "\n"), nerfcl::Error);
}

TEST_CASE("nerfcl bench report --check fails on a stale table and --write brings it up to date", "[bench][report]") {
  const fs::path root = make_results(fs::temp_directory_path() / "nerfcl_report_command");
  const fs::path readme = root / "README.md";
  write_text(readme, std::string("intro\n") + nerfcl::app::kResultsBegin + "\n| stale |\n" + nerfcl::app::kResultsEnd +
                         "\noutro\n");
  const std::string args = "bench report --results '" + root.string() + "' --readme '" + readme.string() + "'";
  const nerfcl::testing::CommandResult stale = nerfcl::testing::run_nerfcl(args + " --check");
  INFO(stale.output);
  CHECK(stale.exit_code == 1);
  CHECK_THAT(stale.output, Catch::Contains("differs from the records") && Catch::Contains("| stale |"));
  const nerfcl::testing::CommandResult written = nerfcl::testing::run_nerfcl(args + " --write");
  INFO(written.output);
  REQUIRE(written.exit_code == 0);
  const std::string text = read_text(readme);
  CHECK(text.rfind("intro\n", 0) == 0);
  CHECK(text.substr(text.size() - 7) == "\noutro\n");
  CHECK(nerfcl::app::results_section(text) ==
        nerfcl::app::format_results_table(nerfcl::app::load_result_rows(root.string(), root.string())));
  const nerfcl::testing::CommandResult fresh = nerfcl::testing::run_nerfcl(args + " --check");
  INFO(fresh.output);
  CHECK(fresh.exit_code == 0);
  CHECK(nerfcl::testing::run_nerfcl(args + " --check --write").exit_code == 1);
  fs::remove_all(root);
}

TEST_CASE("README.md's results table is what `nerfcl bench report` builds from bench/results", "[docs][report]") {
  const fs::path source(NERFCL_SOURCE_DIR);
  const std::string generated = nerfcl::app::format_results_table(
      nerfcl::app::load_result_rows((source / "bench" / "results").string(), source.string()));
  INFO("regenerate it with `build/nerfcl bench report --write`; the generated table:\n" << generated);
  CHECK(nerfcl::app::results_section(read_text(source / "README.md")) == generated);
  const nerfcl::testing::CommandResult check =
      nerfcl::testing::run_nerfcl("bench report --check --results '" + (source / "bench" / "results").string() +
                                  "' --readme '" + (source / "README.md").string() + "'");
  INFO(check.output);
  CHECK(check.exit_code == 0);
}
