// NumPy .npz archives (ZIP of .npy members, stored or deflated) through libzip, from a file or from
// memory, plus a writer used by tests and tools.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "nerfcl/data/npy.h"

namespace nerfcl {

// An opened archive: member names without the ".npy" suffix -> raw member bytes are read on demand.
class NpzArchive {
 public:
  // Opens from a file path or from a memory buffer (the buffer is copied). Throws Error for an
  // unreadable file or a corrupt/truncated ZIP.
  static NpzArchive open_file(const std::string& path);
  static NpzArchive open_memory(const std::uint8_t* bytes, std::size_t size, const std::string& source = "npz");

  NpzArchive(NpzArchive&&) noexcept;
  NpzArchive& operator=(NpzArchive&&) noexcept;
  NpzArchive(const NpzArchive&) = delete;
  NpzArchive& operator=(const NpzArchive&) = delete;
  ~NpzArchive();

  const std::vector<std::string>& names() const { return names_; }  // e.g. {"images", "poses", "focal"}
  bool contains(const std::string& name) const;
  // Reads and parses member `name` (".npy" is appended). Throws Error when it is missing or corrupt.
  NpyArray array(const std::string& name) const;
  // Reads only the first bytes of a member and parses its header (no data is decompressed beyond it).
  NpyHeader header(const std::string& name) const;

 private:
  NpzArchive() = default;
  void index_members();
  std::vector<std::uint8_t> read_member(const std::string& name, std::size_t max_bytes) const;

  std::string source_;
  std::vector<std::uint8_t> buffer_;  // backing memory for open_memory
  void* archive_ = nullptr;           // zip_t*
  std::vector<std::string> names_;
};

// Writes an .npz with one .npy member per entry (name without ".npy"); `deflate` selects compression.
void write_npz(const std::string& path, const std::map<std::string, std::vector<std::uint8_t>>& members,
               bool deflate = true);

}  // namespace nerfcl
