// Checkpoint files: a JSON header plus named arrays, guarded by a checksum, written to a temporary
// file and renamed so a partial write never replaces a good checkpoint.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace nerfcl {

struct Checkpoint {
  nlohmann::json meta;                                     // step, elapsed seconds, config, model type, ...
  std::map<std::string, std::vector<float>> arrays;        // parameters and optimiser moments, by name
  std::map<std::string, std::vector<std::uint8_t>> bytes;  // byte arrays (e.g. an occupancy grid)

  const std::vector<float>& array(const std::string& name) const;  // throws naming the missing array
};

// Layout: "NERFCLCK" | u32 version | u64 payload bytes | u64 FNV-1a(payload) | payload, where payload =
// u64 header length | header JSON (array names, dtypes, counts + meta) | raw little-endian arrays.
// Writes path + ".tmp", flushes, then renames over path.
void save_checkpoint(const std::string& path, const Checkpoint& checkpoint);

// Throws nerfcl::Error for a missing file, wrong magic/version, truncation or a checksum mismatch.
Checkpoint load_checkpoint(const std::string& path);

// Writes text to path atomically (tmp + rename); used for every output file of a run.
void write_file_atomic(const std::string& path, const std::string& contents);

}  // namespace nerfcl
