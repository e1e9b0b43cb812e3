// A full disk under a real `nerfcl train --resume` and `nerfcl render`: the write that does not fit
// fails with errno's reason, the command exits non-zero (an exit, not a death by a signal) without
// hanging, nothing half-written stays behind, and the last checkpoint still loads and resumes.
// The full disk is a small tmpfs where this process may mount one (root, as in CI here); elsewhere a
// file-size limit (RLIMIT_FSIZE, SIGXFSZ ignored, so the write fails with EFBIG instead of killing).
#include <fcntl.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/statvfs.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>

#include "nerfcl/data/image_io.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/run_lock.h"
#include "support/child_end.h"

extern char** environ;

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Files under dir whose name holds ".tmp" (the durable writers' temporaries: NAME.tmp.<pid>, NAME.tmp).
std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> found;
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    if (entry.path().filename().string().find(".tmp") != std::string::npos) found.push_back(entry.path().string());
  return found;
}

// A folder with little room: a tmpfs of `bytes` when this process may mount one, else an ordinary folder
// whose commands run under a file-size limit of `file_limit` bytes.
class SmallDisk {
 public:
  SmallDisk(const fs::path& dir, std::size_t bytes, std::size_t file_limit) : dir_(dir), file_limit_(file_limit) {
    ::umount2(dir.c_str(), MNT_DETACH);  // a mount left by an earlier, crashed run
    fs::remove_all(dir);
    fs::create_directories(dir);
    const std::string options = "size=" + std::to_string(bytes) + ",mode=0755";
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options.c_str()) == 0;
    if (!mounted_) WARN("cannot mount a tmpfs here (" << std::strerror(errno) << "): a file-size limit stands in");
  }
  ~SmallDisk() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }
  SmallDisk(const SmallDisk&) = delete;
  SmallDisk& operator=(const SmallDisk&) = delete;

  bool mounted() const { return mounted_; }
  // errno's text for the failed write: ENOSPC on the tmpfs, EFBIG past the file-size limit.
  std::string reason() const { return std::strerror(mounted_ ? ENOSPC : EFBIG); }
  // Fills the tmpfs until `left` bytes stay free (no-op under the file-size limit).
  void fill_leaving(std::size_t left) {
    if (!mounted_) return;
    struct statvfs info {};
    REQUIRE(::statvfs(dir_.c_str(), &info) == 0);
    const std::size_t free_bytes = std::size_t(info.f_bavail) * info.f_frsize;
    REQUIRE(free_bytes > left);
    std::ofstream filler(dir_ / "filler", std::ios::binary);
    const std::string block(free_bytes - left, 'x');
    filler.write(block.data(), static_cast<std::streamsize>(block.size()));
    filler.close();
    REQUIRE(filler.good());
  }
  void make_room() {
    std::error_code ignored;
    fs::remove(dir_ / "filler", ignored);
  }
  std::size_t file_limit() const { return mounted_ ? 0 : file_limit_; }

 private:
  fs::path dir_;
  std::size_t file_limit_;
  bool mounted_ = false;
};

struct Run {
  testing::ChildEnd end;
  bool timed_out = false;
  std::string output;
};

// Runs args (stdout and stderr into one log), under a file-size limit when file_limit > 0, for at most
// `seconds` (then SIGKILL: a hang fails the test instead of stalling the suite).
Run run_child(const std::vector<std::string>& args, std::size_t file_limit, double seconds) {
  const fs::path log = fs::temp_directory_path() / ("nerfcl_disk_full_" + std::to_string(::getpid()) + ".log");
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {  // the child: only async-signal-safe calls until exec
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) ::_exit(126);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    if (file_limit > 0) {
      const struct rlimit limit = {file_limit, file_limit};
      ::signal(SIGXFSZ, SIG_IGN);  // an ignored signal stays ignored across exec: writes fail with EFBIG
      if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(126);
    }
    ::execve(argv[0], argv.data(), environ);
    ::_exit(127);
  }
  Run run;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      run.timed_out = true;
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  run.end = testing::child_end(status);
  run.output = read_text(log);
  fs::remove(log);
  return run;
}

// `nerfcl train` of the kill test's small vanilla run (25x25 views), a checkpoint every 4 steps.
std::vector<std::string> train_args(const fs::path& out, int steps, bool resume) {
  std::vector<std::string> args = {NERFCL_BINARY,
                                   "train",
                                   "--preset",
                                   "cpu",
                                   "--data",
                                   std::string(NERFCL_SOURCE_DIR) + "/data/lego_100",
                                   "--downscale",
                                   "4",
                                   "--steps",
                                   std::to_string(steps),
                                   "--time-budget",
                                   "0",
                                   "--batch-rays",
                                   "128",
                                   "--samples",
                                   "8",
                                   "--fine-samples",
                                   "8",
                                   "--checkpoint-every",
                                   "4",
                                   "--eval-every",
                                   "0",
                                   "--eval-every-seconds",
                                   "0",
                                   "--max-test-views",
                                   "2",
                                   "--eval-views",
                                   "1",
                                   "--no-progress",
                                   "--out",
                                   out.string()};
  if (resume) args.push_back("--resume");
  return args;
}
}  // namespace

TEST_CASE("a full disk fails a checkpoint save with errno's reason and keeps the last checkpoint", "[train][disk]") {
  const fs::path root = fs::temp_directory_path() / ("nerfcl_disk_full_" + std::to_string(::getpid()));
  fs::remove_all(root);
  const fs::path base = root / "base";
  const Run trained = run_child(train_args(base, 8, false), 0, 300);
  INFO(trained.output);
  REQUIRE(trained.end.exited_with(0));
  const std::string saved = read_text(base / kCheckpointFile);
  REQUIRE(load_checkpoint((base / kCheckpointFile).string()).meta.at("step") == 8);
  // The checkpoint (~670 KB: weights and Adam moments) cannot fit in the room left, the run's small files
  // (config.json, cameras.json, metrics.csv: ~70 KB) can; the file-size limit sits between them too.
  REQUIRE(saved.size() > 512 * 1024);

  auto disk = std::make_unique<SmallDisk>(root / "small", 8 << 20, 256 * 1024);
  const fs::path model = root / "small" / "model";
  fs::copy(base, model, fs::copy_options::recursive);
  disk->fill_leaving(256 * 1024);
  // Resumed to step 16: its save at step 12 does not fit.
  const Run full = run_child(train_args(model, 16, true), disk->file_limit(), 300);
  INFO("the resumed run " << full.end << ":\n" << full.output);
  CHECK_FALSE(full.timed_out);
  CHECK(full.end.exited_with(1));
  CHECK_THAT(full.output, Catch::Contains(disk->reason()) && Catch::Contains("checkpoint.bin.tmp."));
  // The step-8 checkpoint is the one on disk, untouched; no temporary and no lock stay behind.
  CHECK(read_text(model / kCheckpointFile) == saved);
  CHECK(load_checkpoint((model / kCheckpointFile).string()).meta.at("step") == 8);
  CHECK(temporaries(model).empty());
  CHECK_FALSE(fs::exists(model / kRunLockFile));

  // With room again the run resumes from it and finishes.
  disk->make_room();
  const Run resumed = run_child(train_args(model, 16, true), 0, 300);
  INFO("with room again " << resumed.end << ":\n" << resumed.output);
  CHECK(resumed.end.exited_with(0));
  CHECK(load_checkpoint((model / kCheckpointFile).string()).meta.at("step") == 16);
  disk.reset();  // unmounted before the folder goes
  fs::remove_all(root);
}

// The back-end encodes each image in memory and image_io writes the bytes itself, so the write that does
// not fit reports errno's reason (a file-writing back-end may drop it and leave an empty image).
TEST_CASE("a full disk fails a render with errno's reason and leaves no partial image", "[train][disk]") {
  const fs::path root = fs::temp_directory_path() / ("nerfcl_disk_render_" + std::to_string(::getpid()));
  fs::remove_all(root);
  const fs::path model = root / "model";
  const Run trained = run_child(train_args(model, 4, false), 0, 300);
  INFO(trained.output);
  REQUIRE(trained.end.exited_with(0));

  // Room for a few of the 25x25 images (PNGs of ~1-2 KB, EXR depth maps of ~3 KB), not for the 4 x 2
  // files of two views; under the file-size limit not even the first PNG fits.
  auto disk = std::make_unique<SmallDisk>(root / "small", 1 << 20, 512);
  disk->fill_leaving(6 * 1024);
  const fs::path out = root / "small" / "renders";
  const Run render = run_child({NERFCL_BINARY, "render", "--model", model.string(), "--out", out.string(), "--split",
                                "test", "--max-views", "2"},
                               disk->file_limit(), 300);
  INFO("render " << render.end << ":\n" << render.output);
  CHECK_FALSE(render.timed_out);
  CHECK(render.end.exited_with(1));
  CHECK_THAT(render.output, Catch::Contains(disk->reason()));
  // Nothing half-written: no temporary, and every image there reads back whole.
  if (fs::exists(out)) {
    CHECK(temporaries(out).empty());
    for (const auto& entry : fs::directory_iterator(out)) {
      INFO(entry.path() << ": " << fs::file_size(entry.path()) << " bytes");
      CHECK_NOTHROW(read_image(entry.path().string()));
    }
  }
  disk.reset();
  fs::remove_all(root);
}
