// Checkpoint files: a JSON header plus named arrays, guarded by a checksum, written durably (temporary
// file, fsync, rename, fsync of the folder) with the previous checkpoint kept until the new one is on
// disk, so neither a crash nor a power loss leaves a run without a loadable checkpoint.
#pragma once

#include <cstdint>
#include <iosfwd>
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
// Written with write_file_atomic; when path exists it is first kept as previous_checkpoint_path(path)
// (a rename, after the new file is durable), so at every instant path or its previous copy is whole.
void save_checkpoint(const std::string& path, const Checkpoint& checkpoint);

// Throws nerfcl::Error for a missing file, wrong magic/version, truncation or a checksum mismatch.
Checkpoint load_checkpoint(const std::string& path);

// "DIR/checkpoint.bin" -> "DIR/checkpoint.prev.bin": the copy save_checkpoint keeps.
std::string previous_checkpoint_path(const std::string& path);

// load_checkpoint(path), or, when that file is missing, torn or fails its checksum, the previous copy
// (saying so on log, with the reason); throws naming both files when neither loads.
Checkpoint load_checkpoint_or_previous(const std::string& path, std::ostream* log);

// Writes contents to path durably: a temporary file unique to this process (path.tmp.<pid>), every
// byte written and fsync'ed, closed with its result checked, renamed over path, and the folder
// fsync'ed so the rename survives a power loss. A reader sees the old file or the new one, never a
// mix; on any failure the temporary file is removed and Error names the path and errno's text.
void write_file_atomic(const std::string& path, const std::string& contents);

}  // namespace nerfcl
