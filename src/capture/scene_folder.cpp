// The staged output folder (see scene_folder.h).
#include "nerfcl/capture/scene_folder.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {
namespace fs = std::filesystem;

void sync_path(const std::string& path, bool folder) {
  const int fd = ::open(path.c_str(), (folder ? O_RDONLY | O_DIRECTORY : O_RDONLY) | O_CLOEXEC);
  if (fd < 0) throw Error("cannot open '" + path + "' to sync it: " + std::strerror(errno));
  const int synced = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  if (synced != 0) throw Error("cannot sync '" + path + "': " + std::strerror(saved));
}

std::string parent_of(const std::string& path) {
  const std::string parent = fs::path(path).parent_path().string();
  return parent.empty() ? "." : parent;
}

}  // namespace

void sync_tree(const std::string& folder) {
  std::error_code ec;
  for (fs::recursive_directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    if (it->is_symlink(ec)) continue;
    if (it->is_directory(ec))
      sync_path(it->path().string(), true);
    else if (it->is_regular_file(ec))
      sync_path(it->path().string(), false);
  }
  if (ec) throw Error("cannot walk '" + folder + "' to sync it: " + ec.message());
  sync_path(folder, true);
}

StagingFolder::StagingFolder(const std::string& target, bool replace, const std::string& replace_option) {
  if (target.empty()) throw Error("no output folder given");
  // Without a trailing slash, so the sibling is SCENE.tmp.<pid> and not SCENE/.tmp.<pid>.
  target_ = fs::path(target).lexically_normal().string();
  while (target_.size() > 1 && target_.back() == '/') target_.pop_back();
  std::error_code ec;
  if (fs::exists(target_, ec)) {
    if (!fs::is_directory(target_, ec)) throw Error("'" + target_ + "' exists and is not a folder");
    if (!fs::is_empty(target_, ec) && !replace)
      throw Error("'" + target_ + "' exists and is not empty; pass " + replace_option + " to replace it");
  }
  temporary_ = target_ + ".tmp." + std::to_string(::getpid());
  fs::remove_all(temporary_, ec);
  fs::create_directories(temporary_, ec);
  if (ec) throw Error("cannot create '" + temporary_ + "': " + ec.message());
}

StagingFolder::~StagingFolder() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(temporary_, ec);
}

void StagingFolder::commit() {
  sync_tree(temporary_);
  std::error_code ec;
  std::string old;
  if (fs::exists(target_, ec)) {
    old = target_ + ".old." + std::to_string(::getpid());
    fs::remove_all(old, ec);
    fs::rename(target_, old, ec);
    if (ec) throw Error("cannot move the old '" + target_ + "' aside: " + ec.message());
  }
  fs::rename(temporary_, target_, ec);
  if (ec) {
    std::error_code restore;
    if (!old.empty()) fs::rename(old, target_, restore);
    throw Error("cannot rename '" + temporary_ + "' to '" + target_ + "': " + ec.message());
  }
  committed_ = true;
  sync_path(parent_of(target_), true);
  if (!old.empty()) fs::remove_all(old, ec);
}

}  // namespace nerfcl
