// metrics.csv of a run: one row per logged step, rewritten atomically, truncated on resume.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace nerfcl {

struct MetricsRow {
  std::int64_t step = 0;
  double elapsed_seconds = 0.0;  // training time (evaluation excluded)
  double train_loss = 0.0;       // MSE(coarse) + MSE(fine) of the batch
  double train_psnr = 0.0;       // PSNR of the final pass on the batch
  double test_psnr = -1.0;       // held-out PSNR; < 0 when not evaluated at this step
};

class MetricsLog {
 public:
  explicit MetricsLog(std::string path) : path_(std::move(path)) {}
  // Reads an existing file, keeping rows with step <= up_to_step (for resume). Missing file: empty.
  void load_existing(std::int64_t up_to_step);
  // Appends row, or replaces the last row when it is for the same step.
  void upsert(const MetricsRow& row);
  void write() const;  // tmp + rename
  const std::vector<MetricsRow>& rows() const { return rows_; }

 private:
  std::string path_;
  std::vector<MetricsRow> rows_;
};

}  // namespace nerfcl
