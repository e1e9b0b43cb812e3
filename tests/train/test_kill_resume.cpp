// Real signals to a real `nerfcl train` process: SIGKILL at seeded random moments (inside steps,
// checkpoint writes and evaluations), a resume after each, and the finished run's weights against an
// uninterrupted run's; every checkpoint a kill leaves behind must load. SIGINT / SIGTERM give exit
// codes 130 / 143 and a loadable checkpoint.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <thread>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/run_lock.h"
#include "support/child_end.h"
#include "support/test_context.h"

extern char** environ;

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
// A step-counted run small enough to take a few seconds: 200 steps (or `steps`), a checkpoint every 4, an
// evaluation every 10 (so kills land in all three phases).
std::vector<std::string> train_args(const fs::path& out, bool resume, int steps = 200) {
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
                                   "10",
                                   "--eval-every-seconds",
                                   "0",
                                   "--max-test-views",
                                   "1",
                                   "--eval-views",
                                   "1",
                                   "--log-every",
                                   "10",
                                   "--out",
                                   out.string()};
  if (resume) args.push_back("--resume");
  return args;
}

// Starts args as a child process, its stdout into stdout_path, its stderr discarded, with this process's
// environment plus extra_env ("NAME=value" entries).
pid_t spawn(const std::vector<std::string>& args, const std::string& stdout_path = "/dev/null",
            const std::vector<std::string>& extra_env = {}) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  std::vector<char*> envp;
  for (char** e = environ; *e; ++e) envp.push_back(*e);
  for (const std::string& e : extra_env) envp.push_back(const_cast<char*>(e.c_str()));
  envp.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  const int status = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  REQUIRE(status == 0);
  return pid;
}

// Waits for the child: how it ended.
testing::ChildEnd wait_for(pid_t pid) {
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  return testing::child_end(status);
}

// Waits up to `seconds`: how the child ended if it did by then, else nullopt.
std::optional<testing::ChildEnd> exit_within(pid_t pid, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) return testing::child_end(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return std::nullopt;
}

}  // namespace

TEST_CASE("SIGKILL at random moments, resumed each time, ends with the uninterrupted run's weights", "[train][kill]") {
  const fs::path straight = fs::temp_directory_path() / "nerfcl_kill_straight";
  const fs::path killed = fs::temp_directory_path() / "nerfcl_kill_resumed";
  fs::remove_all(straight);
  fs::remove_all(killed);
  // 400 steps: ~1.2 s of start-up and ~6.4 s of training here. At 200 steps (3.2 s of training) the first three
  // kill moments below (1.96, 2.41, 2.42 s) trained it all, so the fourth attempt finished and the run saw 3
  // kills; at 400 the six killing attempts train ~4.3 s of it, and a loaded machine trains less.
  constexpr int kSteps = 400;
  REQUIRE(wait_for(spawn(train_args(straight, false, kSteps))).exited_with(0));

  std::mt19937 random(2026);
  std::uniform_real_distribution<double> moment(0.2, 2.5);  // seconds after the start
  int kills = 0, resumes = 0, loads = 0;
  int saved_before = -1;  // the newest step on disk after the kills so far (-1: none saved yet)
  bool finished = false;
  for (int attempt = 0; attempt < 12 && !finished; ++attempt) {
    const bool resume = fs::exists(killed / kCheckpointFile) || fs::exists(killed / "checkpoint.prev.bin");
    if (!resume) fs::remove_all(killed);  // killed before its first checkpoint: start over
    const pid_t pid = spawn(train_args(killed, resume, kSteps));
    resumes += resume ? 1 : 0;
    const std::optional<testing::ChildEnd> early =
        attempt < 6 ? exit_within(pid, moment(random)) : std::optional<testing::ChildEnd>(wait_for(pid));
    if (!early) {
      ::kill(pid, SIGKILL);
      REQUIRE(wait_for(pid).killed_by(SIGKILL));
      ++kills;
      // Every checkpoint a kill leaves behind loads as it is, the newest one itself (no fallback needed:
      // it is only ever replaced by rename), and so does the previous copy. Saves fall every 4 steps, so
      // each holds a multiple of 4 in [4, kSteps]; the previous copy is the save before the newest; and
      // no kill loses what an earlier one left (each run resumes from the last save).
      int newest = -1, previous = -1;
      for (const fs::path& file : {killed / kCheckpointFile, killed / "checkpoint.prev.bin"})
        if (fs::exists(file)) {
          INFO("after kill " << kills << ": " << file);
          const int step = load_checkpoint(file.string()).meta.at("step").get<int>();
          CHECK(step % 4 == 0);
          CHECK(step >= 4);
          CHECK(step <= kSteps);
          (file.filename() == kCheckpointFile ? newest : previous) = step;
          ++loads;
        }
      INFO("after kill " << kills << ": newest step " << newest << ", previous " << previous);
      if (newest >= 0 && previous >= 0) CHECK(previous == newest - 4);
      CHECK(std::max(newest, previous) >= saved_before);
      saved_before = std::max({saved_before, newest, previous});
      continue;
    }
    INFO("the run " << *early);
    REQUIRE(early->exited_with(0));
    finished = true;
  }
  REQUIRE(finished);
  INFO(kills << " kills, " << resumes << " resumes, " << loads << " checkpoint files loaded after a kill");
  CHECK(kills >= 4);
  CHECK_FALSE(fs::exists(killed / kRunLockFile));  // the lock of the killed runs was taken over and released

  const Checkpoint a = load_checkpoint((straight / kCheckpointFile).string());
  const Checkpoint b = load_checkpoint((killed / kCheckpointFile).string());
  CHECK(b.meta.at("step") == kSteps);
  REQUIRE(a.arrays.size() == b.arrays.size());
  for (const auto& [name, values] : a.arrays) {
    INFO(name);
    CHECK(values == b.array(name));  // step-counted runs: bit-exact whatever the kills
  }
}

// Files in dir whose name holds ".tmp." (write_file_atomic's temporaries).
std::vector<fs::path> temporaries(const fs::path& dir) {
  std::vector<fs::path> found;
  for (const auto& entry : fs::directory_iterator(dir))
    if (entry.path().filename().string().find(".tmp.") != std::string::npos) found.push_back(entry.path());
  return found;
}

TEST_CASE("kills inside a checkpoint write, mid-file and between the renames, lose nothing", "[train][kill]") {
  // NERFCL_FAULT_INJECT (checkpoint.cpp) SIGKILLs the trainer at a chosen point of its third checkpoint
  // save (the saves fall at steps 4, 8, 12, ...), where a random kill rarely lands.
  const fs::path straight = fs::temp_directory_path() / "nerfcl_fault_straight";
  fs::remove_all(straight);
  REQUIRE(wait_for(spawn(train_args(straight, false))).exited_with(0));
  const Checkpoint reference = load_checkpoint((straight / kCheckpointFile).string());
  for (const std::string point : {"mid-write", "between-renames"}) {
    INFO(point);
    const fs::path dir = fs::temp_directory_path() / ("nerfcl_fault_" + point);
    fs::remove_all(dir);
    CHECK(wait_for(spawn(train_args(dir, false), "/dev/null", {"NERFCL_FAULT_INJECT=" + point + ":3"}))
              .killed_by(SIGKILL));
    const std::vector<fs::path> left = temporaries(dir);
    REQUIRE(left.size() == 1);
    if (point == "mid-write") {
      // The newest checkpoint is untouched (step 8); the half-written file is only a temporary, and torn.
      CHECK(load_checkpoint((dir / kCheckpointFile).string()).meta.at("step") == 8);
      CHECK_THROWS_WITH(load_checkpoint(left.front().string()), Catch::Contains("truncated"));
    } else {
      // The current file became the previous copy; the new one is whole but not yet renamed.
      CHECK_FALSE(fs::exists(dir / kCheckpointFile));
      CHECK(load_checkpoint((dir / "checkpoint.prev.bin").string()).meta.at("step") == 8);
      CHECK(load_checkpoint(left.front().string()).meta.at("step") == 12);
    }
    // The resume continues from step 8, removes the dead run's temporary and ends with the weights of the
    // uninterrupted run.
    REQUIRE(wait_for(spawn(train_args(dir, true))).exited_with(0));
    CHECK(temporaries(dir).empty());
    const Checkpoint resumed = load_checkpoint((dir / kCheckpointFile).string());
    CHECK(resumed.meta.at("step") == 200);
    for (const auto& [name, values] : reference.arrays) {
      INFO(name);
      CHECK(values == resumed.array(name));
    }
  }
}

TEST_CASE("SIGINT and SIGTERM finish the step, checkpoint and exit 130 / 143", "[train][kill]") {
  for (const int signal : {SIGINT, SIGTERM}) {
    INFO("signal " << signal);
    const fs::path dir = fs::temp_directory_path() / ("nerfcl_signal_" + std::to_string(signal));
    fs::remove_all(dir);
    std::vector<std::string> args = train_args(dir, false);
    args[9] = "100000";  // --steps: it only stops on the signal
    const pid_t pid = spawn(args);
    // Wait for the first checkpoint (training is under way), then signal.
    for (int i = 0; i < 3000 && !fs::exists(dir / kCheckpointFile); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    REQUIRE(fs::exists(dir / kCheckpointFile));
    ::kill(pid, signal);
    const testing::ChildEnd end = wait_for(pid);
    INFO("the run " << end);
    CHECK(end.exited_with(128 + signal));  // its handler's exit, not a death by the signal
    const Checkpoint checkpoint = load_checkpoint((dir / kCheckpointFile).string());
    CHECK(checkpoint.meta.at("step").get<int>() >= 4);
    CHECK_FALSE(fs::exists(dir / kRunLockFile));
  }
}

TEST_CASE("a second trainer into the folder of a live run is refused", "[train][kill]") {
  const fs::path dir = fs::temp_directory_path() / "nerfcl_lock_live";
  fs::remove_all(dir);
  std::vector<std::string> args = train_args(dir, false);
  args[9] = "100000";
  const pid_t pid = spawn(args);
  // Once the first checkpoint exists, a --resume would otherwise be accepted: only the lock refuses it.
  for (int i = 0; i < 3000 && !fs::exists(dir / kCheckpointFile); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(fs::exists(dir / kRunLockFile));
  std::string command;
  for (const std::string& a : train_args(dir, true)) command += "'" + a + "' ";
  const testing::CommandResult second = testing::run_command(command);
  CHECK(second.exit_code != 0);
  CHECK_THAT(second.output,
             Catch::Contains("in use by a live training run") && Catch::Contains("pid " + std::to_string(pid)));
  ::kill(pid, SIGTERM);
  const testing::ChildEnd end = wait_for(pid);
  INFO("the first run " << end);
  CHECK(end.exited_with(128 + SIGTERM));
}

TEST_CASE("render stops on SIGINT after a whole view, leaving no partial image or GIF", "[train][kill]") {
  const fs::path model = fs::temp_directory_path() / "nerfcl_signal_render_model";
  const fs::path out = fs::temp_directory_path() / "nerfcl_signal_render_out";
  fs::remove_all(model);
  fs::remove_all(out);
  std::vector<std::string> args = train_args(model, false);
  args[9] = "8";  // --steps: any trained model will do
  REQUIRE(wait_for(spawn(args)).exited_with(0));
  const pid_t pid = spawn({NERFCL_BINARY, "render", "--model", model.string(), "--out", out.string(), "--orbit", "2000",
                           "--gif", (out / "orbit.gif").string()});
  for (int i = 0; i < 3000 && !(fs::exists(out) && !fs::is_empty(out)); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ::kill(pid, SIGINT);
  const testing::ChildEnd end = wait_for(pid);
  INFO("render " << end);
  CHECK(end.exited_with(128 + SIGINT));  // its handler's exit, not a death by the signal
  CHECK_FALSE(fs::exists(out / "orbit.gif"));
  int images = 0;
  for (const auto& entry : fs::directory_iterator(out)) {
    INFO(entry.path());
    CHECK(entry.path().string().find(".tmp") == std::string::npos);  // nothing half-written
    ++images;
  }
  CHECK(images > 0);
  CHECK(images < 4 * 2000);  // it stopped early (colour, depth PNG + EXR, opacity per view)
}

TEST_CASE("eval stops on SIGINT after a whole view and writes no JSON", "[train][kill]") {
  const fs::path model = fs::temp_directory_path() / "nerfcl_signal_eval_model";
  const fs::path out = fs::temp_directory_path() / "nerfcl_signal_eval_out";
  fs::remove_all(model);
  fs::remove_all(out);
  fs::create_directories(out);
  std::vector<std::string> args = train_args(model, false);
  args[7] = "2";  // --downscale: 50x50 views, so scoring the 100 training views takes a few seconds
  args[9] = "8";  // --steps: any trained model will do
  REQUIRE(wait_for(spawn(args)).exited_with(0));
  const fs::path table = out / "table.txt";
  const pid_t pid = spawn(
      {NERFCL_BINARY, "eval", "--model", model.string(), "--split", "train", "--json", (out / "scores.json").string()},
      table.string());
  // The header is printed once the signal handlers are in place, before the first view.
  auto text = [&]() {
    std::ifstream file(table);
    std::stringstream content;
    content << file.rdbuf();
    return content.str();
  };
  for (int i = 0; i < 3000 && text().find("PSNR") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(text().find("PSNR") != std::string::npos);
  ::kill(pid, SIGINT);
  const testing::ChildEnd end = wait_for(pid);
  INFO("eval " << end);
  CHECK(end.exited_with(128 + SIGINT));  // its handler's exit, not a death by the signal
  CHECK_FALSE(fs::exists(out / "scores.json"));
  const std::string printed = text();
  CHECK(printed.find("mean") == std::string::npos);  // no summary of a partial split
  int rows = 0;
  for (std::size_t at = printed.find("train/r_"); at != std::string::npos; at = printed.find("train/r_", at + 1))
    ++rows;
  CHECK(rows < 100);  // it stopped early (rows printed as views finish)
  for (const auto& entry : fs::directory_iterator(out)) {
    INFO(entry.path());
    CHECK(entry.path().string().find(".tmp") == std::string::npos);  // nothing half-written
  }
}
