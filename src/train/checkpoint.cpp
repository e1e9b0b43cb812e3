// Checkpoint serialisation with a checksum, and atomic file writes.
#include "nerfcl/train/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <ostream>
#include <sstream>

#include "nerfcl/util/error.h"
#include "nerfcl/util/test_hooks.h"

namespace nerfcl {
namespace {

constexpr char kMagic[8] = {'N', 'E', 'R', 'F', 'C', 'L', 'C', 'K'};
constexpr std::uint32_t kVersion = 1;

// FNV-1a 64-bit: detects truncation and bit rot; not a cryptographic hash.
std::uint64_t fnv1a(const std::string& data) {
  std::uint64_t hash = 1469598103934665603ull;
  for (unsigned char c : data) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  return hash;
}

template <typename T>
void put(std::string& out, const T& value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

template <typename T>
T get(const std::string& in, std::size_t& pos, const std::string& path) {
  if (pos + sizeof(T) > in.size()) throw Error("checkpoint '" + path + "' is truncated");
  T value;
  std::memcpy(&value, in.data() + pos, sizeof(T));
  pos += sizeof(T);
  return value;
}

}  // namespace

const std::vector<float>& Checkpoint::array(const std::string& name) const {
  auto it = arrays.find(name);
  if (it == arrays.end()) throw Error("checkpoint has no array '" + name + "'");
  return it->second;
}

namespace {
std::string errno_text() { return std::strerror(errno); }

// fsync of the folder holding path: makes a rename inside it durable.
void sync_parent_folder(const std::string& path) {
  std::string folder = std::filesystem::path(path).parent_path().string();
  if (folder.empty()) folder = ".";
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw Error("cannot open folder '" + folder + "' to sync it: " + errno_text());
  const int synced = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  if (synced != 0) throw Error("cannot sync folder '" + folder + "': " + std::strerror(saved));
}

// Writes contents to a temporary file beside path, unique to this process (path.tmp.<pid>): every byte
// written, fsync'ed, closed with its result checked. Returns its name; on failure it is removed.
std::string write_durable_temporary(const std::string& path, const std::string& contents) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error("cannot create '" + tmp + "': " + errno_text());
  auto fail = [&](const std::string& what, bool open) {
    const std::string reason = errno_text();
    if (open) ::close(fd);
    ::unlink(tmp.c_str());
    throw Error(what + " '" + tmp + "' failed: " + reason);
  };
  std::size_t done = 0;
  while (done < contents.size()) {
    const ssize_t n = ::write(fd, contents.data() + done, contents.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) fail("writing", true);
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) fail("syncing", true);
  if (::close(fd) != 0) fail("closing", false);
  return tmp;
}

void rename_or_throw(const std::string& from, const std::string& to) {
  if (std::rename(from.c_str(), to.c_str()) != 0)
    throw Error("cannot rename '" + from + "' to '" + to + "': " + errno_text());
}
}  // namespace

void write_file_atomic(const std::string& path, const std::string& contents) {
  const std::string tmp = write_durable_temporary(path, contents);
  try {
    rename_or_throw(tmp, path);
  } catch (const Error&) {
    ::unlink(tmp.c_str());
    throw;
  }
  sync_parent_folder(path);
}

std::string previous_checkpoint_path(const std::string& path) {
  const std::filesystem::path p(path);
  return (p.parent_path() / (p.stem().string() + ".prev" + p.extension().string())).string();
}

Checkpoint load_checkpoint_or_previous(const std::string& path, std::ostream* log) {
  try {
    return load_checkpoint(path);
  } catch (const Error& newest) {
    const std::string previous = previous_checkpoint_path(path);
    if (!std::filesystem::exists(previous)) throw;
    try {
      Checkpoint checkpoint = load_checkpoint(previous);
      if (log) *log << "nerfcl: " << newest.what() << "; using the previous checkpoint " << previous << "\n";
      return checkpoint;
    } catch (const Error& older) {
      throw Error(std::string(newest.what()) + "; and the previous one: " + older.what());
    }
  }
}

namespace {
// The test hook NERFCL_FAULT_INJECT (nerfcl/util/test_hooks.h), read on every save: true when this save
// is the one it names and point is its point. A malformed value throws before anything is written.
bool fault_due(const char* point, int save_index) {
  const std::optional<FaultInjection> fault = fault_injection_from_environment();
  return fault && fault->point == point && fault->save == save_index;
}
int g_saves = 0;  // checkpoint saves by this process (the hook's n)
}  // namespace

void save_checkpoint(const std::string& path, const Checkpoint& checkpoint) {
  const int save_index = ++g_saves;
  const bool kill_mid_write = fault_due("mid-write", save_index);
  const bool kill_between_renames = fault_due("between-renames", save_index);
  nlohmann::json header;
  header["meta"] = checkpoint.meta;
  header["arrays"] = nlohmann::json::array();
  for (const auto& [name, values] : checkpoint.arrays)
    header["arrays"].push_back({{"name", name}, {"dtype", "f32"}, {"count", values.size()}});
  for (const auto& [name, values] : checkpoint.bytes)
    header["arrays"].push_back({{"name", name}, {"dtype", "u8"}, {"count", values.size()}});
  const std::string header_text = header.dump();

  std::string payload;
  put<std::uint64_t>(payload, header_text.size());
  payload += header_text;
  for (const auto& entry : checkpoint.arrays)
    payload.append(reinterpret_cast<const char*>(entry.second.data()), entry.second.size() * sizeof(float));
  for (const auto& entry : checkpoint.bytes)
    payload.append(reinterpret_cast<const char*>(entry.second.data()), entry.second.size());

  std::string file(kMagic, sizeof(kMagic));
  put<std::uint32_t>(file, kVersion);
  put<std::uint64_t>(file, payload.size());
  put<std::uint64_t>(file, fnv1a(payload));
  file += payload;
  // The new file is made durable under its temporary name first; only then does the current one become
  // the previous copy and the new one take its name (one folder sync for both renames). A crash between
  // the two renames leaves only the previous copy, which load_checkpoint_or_previous falls back to.
  if (kill_mid_write) {
    write_durable_temporary(path, file.substr(0, file.size() / 2));
    ::raise(SIGKILL);
  }
  const std::string tmp = write_durable_temporary(path, file);
  try {
    if (std::filesystem::exists(path)) rename_or_throw(path, previous_checkpoint_path(path));
    if (kill_between_renames) ::raise(SIGKILL);
    rename_or_throw(tmp, path);
  } catch (const Error&) {
    ::unlink(tmp.c_str());  // a failed rename leaves the files as they were, less the new one
    throw;
  }
  sync_parent_folder(path);
}

Checkpoint load_checkpoint(const std::string& path) {
  std::ifstream stream(path, std::ios::binary);
  if (!stream) throw Error("cannot open checkpoint '" + path + "'");
  std::ostringstream buffer;
  buffer << stream.rdbuf();
  const std::string file = buffer.str();
  if (file.size() < sizeof(kMagic) || std::memcmp(file.data(), kMagic, sizeof(kMagic)) != 0)
    throw Error("'" + path + "' is not a nerfcl checkpoint (bad magic)");
  std::size_t pos = sizeof(kMagic);
  const auto version = get<std::uint32_t>(file, pos, path);
  if (version != kVersion)
    throw Error("checkpoint '" + path + "' has version " + std::to_string(version) + ", expected " +
                std::to_string(kVersion));
  const auto payload_size = get<std::uint64_t>(file, pos, path);
  const auto checksum = get<std::uint64_t>(file, pos, path);
  if (file.size() - pos != payload_size)
    throw Error("checkpoint '" + path + "' is truncated (" + std::to_string(file.size() - pos) + " of " +
                std::to_string(payload_size) + " payload bytes)");
  const std::string payload = file.substr(pos);
  if (fnv1a(payload) != checksum) throw Error("checkpoint '" + path + "' is corrupt (checksum mismatch)");

  std::size_t p = 0;
  const auto header_size = get<std::uint64_t>(payload, p, path);
  if (header_size > payload.size() - p) throw Error("checkpoint '" + path + "' has a bad header length");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(payload.substr(p, header_size));
  } catch (const nlohmann::json::exception& error) {
    throw Error("checkpoint '" + path + "' has a corrupt header: " + error.what());
  }
  p += header_size;
  Checkpoint checkpoint;
  checkpoint.meta = header.at("meta");
  for (const auto& entry : header.at("arrays")) {
    const std::string name = entry.at("name");
    const std::string dtype = entry.at("dtype");
    const std::size_t count = entry.at("count");
    const std::size_t element = dtype == "f32" ? sizeof(float) : 1;
    if (count > (payload.size() - p) / element)
      throw Error("checkpoint '" + path + "' array '" + name + "' is truncated");
    if (dtype == "f32") {
      std::vector<float> values(count);
      std::memcpy(values.data(), payload.data() + p, count * sizeof(float));
      checkpoint.arrays[name] = std::move(values);
    } else if (dtype == "u8") {
      checkpoint.bytes[name] = std::vector<std::uint8_t>(payload.begin() + static_cast<std::ptrdiff_t>(p),
                                                         payload.begin() + static_cast<std::ptrdiff_t>(p + count));
    } else {
      throw Error("checkpoint '" + path + "' array '" + name + "' has unknown dtype '" + dtype + "'");
    }
    p += count * element;
  }
  return checkpoint;
}

}  // namespace nerfcl
