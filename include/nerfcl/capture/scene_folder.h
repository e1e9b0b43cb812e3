// The output folder of `nerfcl process`, made whole or not at all: everything is written into a sibling
// SCENE.tmp.<pid>, made durable (every file and folder fsync'ed), and renamed to SCENE at the end; a run
// that fails or is stopped removes its temporary folder and leaves SCENE as it was.
#pragma once

#include <string>

namespace nerfcl {

class StagingFolder {
 public:
  // Checks target: refused when it is a file, or a non-empty folder and replace is false (the message
  // names the option that replaces it, replace_option). Creates the temporary folder.
  StagingFolder(const std::string& target, bool replace, const std::string& replace_option);
  ~StagingFolder();  // removes the temporary folder unless commit() succeeded
  StagingFolder(const StagingFolder&) = delete;
  StagingFolder& operator=(const StagingFolder&) = delete;

  const std::string& path() const { return temporary_; }
  const std::string& target() const { return target_; }
  // Syncs the temporary folder's tree, moves an existing target aside, renames the temporary folder to the
  // target, syncs the parent folder, then removes the old target.
  void commit();

 private:
  std::string target_, temporary_;
  bool committed_ = false;
};

// fsync of every regular file and folder under (and including) folder. Throws Error naming the first that
// fails.
void sync_tree(const std::string& folder);

}  // namespace nerfcl
