// The results record behind `nerfcl bench report`: every folder under bench/results/ holds a
// record.json naming what was measured, the exact command, the commit, the date, the device and whether a
// `nerfcl tune` record existed; a record may add rows to the README's results table, each figure either
// written in the record or read from the raw file it names (`nerfcl eval --json`, `bench quality`'s CSV).
#pragma once

#include <string>
#include <vector>

namespace nerfcl::app {

// One row of the results table, each figure already formatted and linked.
struct ResultRow {
  std::string scene, resolution, preset, device, budget;
  std::string steps, psnr_ssim, seconds_per_frame, reference;
};

// Every record.json under results_dir, checked (the metadata fields above; a row's figures finite and in
// range; a named raw file present and holding the row); throws Error naming the record and the field.
// Links are written relative to link_base (the README's folder). Rows come in the records' table order,
// then by path, then as listed.
std::vector<ResultRow> load_result_rows(const std::string& results_dir, const std::string& link_base);

// The rows as the README's markdown table (header, separator, one line per row; ends in "\n").
std::string format_results_table(const std::vector<ResultRow>& rows);

// The markers around the generated table in README.md.
extern const char* const kResultsBegin;
extern const char* const kResultsEnd;

// The text strictly between the markers' lines (Error when either is missing, repeated or out of order).
std::string results_section(const std::string& readme);
// readme with that text replaced by table.
std::string replace_results_section(const std::string& readme, const std::string& table);

}  // namespace nerfcl::app
