// metrics.csv reading and writing.
#include "nerfcl/train/metrics_log.h"

#include <fstream>
#include <iomanip>
#include <sstream>

#include "nerfcl/train/checkpoint.h"

namespace nerfcl {

void MetricsLog::load_existing(std::int64_t up_to_step) {
  rows_.clear();
  std::ifstream file(path_);
  if (!file) return;
  std::string line;
  std::getline(file, line);  // header
  while (std::getline(file, line)) {
    std::istringstream in(line);
    MetricsRow row;
    char comma = 0;
    std::string test;
    if (!(in >> row.step >> comma >> row.elapsed_seconds >> comma >> row.train_loss >> comma >> row.train_psnr >>
          comma))
      continue;  // a damaged line is dropped, not fatal: the checkpoint is the source of truth
    std::getline(in, test);
    row.test_psnr = test.empty() ? -1.0 : std::stod(test);
    if (row.step <= up_to_step) rows_.push_back(row);
  }
}

void MetricsLog::upsert(const MetricsRow& row) {
  if (!rows_.empty() && rows_.back().step == row.step)
    rows_.back() = row;
  else
    rows_.push_back(row);
}

void MetricsLog::write() const {
  std::ostringstream out;
  out << "step,elapsed_seconds,train_loss,train_psnr,test_psnr\n" << std::setprecision(8);
  for (const MetricsRow& row : rows_) {
    out << row.step << "," << row.elapsed_seconds << "," << row.train_loss << "," << row.train_psnr << ",";
    if (row.test_psnr >= 0) out << row.test_psnr;
    out << "\n";
  }
  write_file_atomic(path_, out.str());
}

}  // namespace nerfcl
