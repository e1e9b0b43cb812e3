// .npz reading and writing with libzip. Members are read in chunks with a size cap, so a corrupt
// central directory that claims a huge size cannot trigger a huge allocation up front.
#include "nerfcl/data/npz.h"

#include <zip.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

constexpr std::size_t kMaxMemberBytes = std::size_t{4} << 30;           // 4 GiB: far above any scene we load
constexpr std::size_t kHeaderProbeBytes = (std::size_t{1} << 20) + 16;  // covers the largest accepted header
constexpr std::uint64_t kMaxDeflateRatio = 1032;

zip_t* as_zip(void* archive) { return static_cast<zip_t*>(archive); }

std::string zip_error_text(zip_error_t* error) {
  const char* text = zip_error_strerror(error);
  return text != nullptr ? text : "unknown libzip error";
}

}  // namespace

NpzArchive NpzArchive::open_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw Error("npz file '" + path + "' does not exist");
  if (std::filesystem::is_directory(path, ec)) throw Error("'" + path + "' is a folder, not an .npz file");
  if (std::filesystem::file_size(path, ec) == 0 && !ec) throw Error("npz file '" + path + "' is empty");
  NpzArchive npz;
  npz.source_ = path;
  int code = 0;
  zip_t* archive = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code);
  if (archive == nullptr) {
    zip_error_t error;
    zip_error_init_with_code(&error, code);
    const std::string text = zip_error_text(&error);
    zip_error_fini(&error);
    throw Error("cannot open npz '" + path + "': " + text + " (corrupt or not a ZIP archive)");
  }
  npz.archive_ = archive;
  npz.index_members();
  return npz;
}

NpzArchive NpzArchive::open_memory(const std::uint8_t* bytes, std::size_t size, const std::string& source) {
  // libzip opens a zero-length buffer as an empty archive; an empty .npz is an error.
  if (size == 0) throw Error("cannot open npz '" + source + "': it is empty");
  NpzArchive npz;
  npz.source_ = source;
  npz.buffer_.assign(bytes, bytes + size);
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* zip_source = zip_source_buffer_create(npz.buffer_.data(), npz.buffer_.size(), 0, &error);
  if (zip_source == nullptr) {
    const std::string text = zip_error_text(&error);
    zip_error_fini(&error);
    throw Error("cannot open npz '" + source + "': " + text);
  }
  zip_t* archive = zip_open_from_source(zip_source, ZIP_RDONLY | ZIP_CHECKCONS, &error);
  if (archive == nullptr) {
    zip_source_free(zip_source);
    const std::string text = zip_error_text(&error);
    zip_error_fini(&error);
    throw Error("cannot open npz '" + source + "': " + text + " (corrupt or not a ZIP archive)");
  }
  zip_error_fini(&error);
  npz.archive_ = archive;
  npz.index_members();
  return npz;
}

NpzArchive::NpzArchive(NpzArchive&& other) noexcept
    : source_(std::move(other.source_)),
      buffer_(std::move(other.buffer_)),
      archive_(other.archive_),
      names_(std::move(other.names_)) {
  other.archive_ = nullptr;
}

NpzArchive& NpzArchive::operator=(NpzArchive&& other) noexcept {
  if (this != &other) {
    if (archive_ != nullptr) zip_discard(as_zip(archive_));
    source_ = std::move(other.source_);
    buffer_ = std::move(other.buffer_);
    archive_ = other.archive_;
    names_ = std::move(other.names_);
    other.archive_ = nullptr;
  }
  return *this;
}

NpzArchive::~NpzArchive() {
  if (archive_ != nullptr) zip_discard(as_zip(archive_));
}

void NpzArchive::index_members() {
  const zip_int64_t count = zip_get_num_entries(as_zip(archive_), 0);
  for (zip_int64_t i = 0; i < count; ++i) {
    const char* name = zip_get_name(as_zip(archive_), static_cast<zip_uint64_t>(i), 0);
    if (name == nullptr) continue;
    const std::string text = name;
    if (text.size() > 4 && text.compare(text.size() - 4, 4, ".npy") == 0)
      names_.push_back(text.substr(0, text.size() - 4));
  }
}

bool NpzArchive::contains(const std::string& name) const {
  return std::find(names_.begin(), names_.end(), name) != names_.end();
}

std::vector<std::uint8_t> NpzArchive::read_member(const std::string& name, std::size_t max_bytes) const {
  const std::string member = name + ".npy";
  if (!contains(name)) {
    std::string listing;
    for (const std::string& n : names_) listing += (listing.empty() ? "" : ", ") + n;
    throw Error("npz '" + source_ + "' has no array '" + name + "' (it holds: " + (listing.empty() ? "none" : listing) +
                ")");
  }
  const zip_int64_t index = zip_name_locate(as_zip(archive_), member.c_str(), 0);
  if (index < 0) throw Error("npz '" + source_ + "': cannot locate member '" + member + "'");
  zip_stat_t stat;
  zip_stat_init(&stat);
  if (zip_stat_index(as_zip(archive_), static_cast<zip_uint64_t>(index), 0, &stat) != 0 ||
      (stat.valid & ZIP_STAT_SIZE) == 0)
    throw Error("npz '" + source_ + "': cannot stat '" + member + "': " + zip_strerror(as_zip(archive_)));
  if (stat.size > kMaxMemberBytes)
    throw Error("npz '" + source_ + "': member '" + member + "' claims " + std::to_string(stat.size) +
                " bytes, more than the 4 GiB accepted");
  // Deflate expands at most ~1032:1, so a larger claim is a corrupt directory; checking it here keeps a
  // bad size from turning into a huge allocation below.
  if ((stat.valid & ZIP_STAT_COMP_SIZE) != 0 && stat.size > kMaxDeflateRatio * stat.comp_size + 65536)
    throw Error("npz '" + source_ + "': member '" + member + "' claims " + std::to_string(stat.size) + " bytes from " +
                std::to_string(stat.comp_size) + " compressed bytes (corrupt archive)");
  const std::size_t want = std::min(static_cast<std::size_t>(stat.size), max_bytes);
  zip_file_t* file = zip_fopen_index(as_zip(archive_), static_cast<zip_uint64_t>(index), 0);
  if (file == nullptr)
    throw Error("npz '" + source_ + "': cannot open member '" + member + "': " + zip_strerror(as_zip(archive_)));
  std::vector<std::uint8_t> bytes(want);
  std::size_t filled = 0;
  std::string failure;
  while (filled < want) {
    const zip_int64_t got = zip_fread(file, bytes.data() + filled, want - filled);
    if (got < 0) {
      failure = zip_error_text(zip_file_get_error(file));
      break;
    }
    if (got == 0) break;
    filled += static_cast<std::size_t>(got);
  }
  if (failure.empty() && filled == want && want == stat.size) {
    // One more read reaches the end of the stream, where libzip verifies the size and CRC-32.
    std::uint8_t extra = 0;
    const zip_int64_t got = zip_fread(file, &extra, 1);
    if (got < 0) failure = zip_error_text(zip_file_get_error(file));
    if (got > 0) failure = "more data than the directory states";
  }
  zip_fclose(file);
  if (!failure.empty())
    throw Error("npz '" + source_ + "': cannot read member '" + member + "': " + failure + " (corrupt archive)");
  if (filled < want)
    throw Error("npz '" + source_ + "': member '" + member + "' is truncated (" + std::to_string(filled) + " of " +
                std::to_string(want) + " bytes)");
  return bytes;
}

NpyArray NpzArchive::array(const std::string& name) const {
  const std::vector<std::uint8_t> bytes = read_member(name, kMaxMemberBytes);
  return parse_npy(bytes.data(), bytes.size(), source_ + ":" + name);
}

NpyHeader NpzArchive::header(const std::string& name) const {
  const std::vector<std::uint8_t> bytes = read_member(name, kHeaderProbeBytes);
  return parse_npy_header(bytes.data(), bytes.size(), source_ + ":" + name);
}

void write_npz(const std::string& path, const std::map<std::string, std::vector<std::uint8_t>>& members, bool deflate) {
  const std::string temporary = path + ".tmp";
  int code = 0;
  zip_t* archive = zip_open(temporary.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code);
  if (archive == nullptr) {
    zip_error_t error;
    zip_error_init_with_code(&error, code);
    const std::string text = zip_error_text(&error);
    zip_error_fini(&error);
    throw Error("cannot create npz '" + path + "': " + text);
  }
  for (const auto& [name, bytes] : members) {
    // The source does not copy: `members` outlives zip_close below.
    zip_source_t* source = zip_source_buffer(archive, bytes.data(), bytes.size(), 0);
    const zip_int64_t index =
        source == nullptr ? -1 : zip_file_add(archive, (name + ".npy").c_str(), source, ZIP_FL_OVERWRITE);
    if (index < 0) {
      if (source != nullptr) zip_source_free(source);
      const std::string text = zip_strerror(archive);
      zip_discard(archive);
      throw Error("cannot add '" + name + "' to npz '" + path + "': " + text);
    }
    zip_set_file_compression(archive, static_cast<zip_uint64_t>(index), deflate ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0);
  }
  if (zip_close(archive) != 0) {
    const std::string text = zip_strerror(archive);
    zip_discard(archive);
    throw Error("cannot write npz '" + path + "': " + text);
  }
  if (std::rename(temporary.c_str(), path.c_str()) != 0)
    throw Error("cannot rename '" + temporary + "' to '" + path + "': " + std::strerror(errno));
}

}  // namespace nerfcl
