// Checkpoint files: exact round trip, and every kind of damage is detected with a clear message.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}
Checkpoint sample_checkpoint() {
  Checkpoint c;
  c.meta["step"] = 42;
  c.meta["note"] = "hello";
  c.arrays["a"] = {1.0f, -2.5f, 3.25e-20f, 7e30f};
  c.arrays["empty"] = {};
  c.bytes["grid"] = {0, 1, 255, 7};
  return c;
}
std::string read_all(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
void write_all(const fs::path& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(s.data(), static_cast<std::streamsize>(s.size()));
}
}  // namespace

TEST_CASE("checkpoints round-trip bit-exactly", "[train][checkpoint]") {
  const fs::path dir = temp_dir("ckpt_roundtrip");
  const fs::path path = dir / "c.bin";
  save_checkpoint(path.string(), sample_checkpoint());
  // The save leaves its file and nothing else: no temporary (path.tmp.<pid>), no previous copy yet.
  std::vector<std::string> files;
  for (const auto& entry : fs::directory_iterator(dir)) files.push_back(entry.path().filename().string());
  CHECK(files == std::vector<std::string>{"c.bin"});
  const Checkpoint back = load_checkpoint(path.string());
  CHECK(back.meta == sample_checkpoint().meta);
  CHECK(back.arrays == sample_checkpoint().arrays);
  CHECK(back.bytes == sample_checkpoint().bytes);
  CHECK_THROWS_WITH(back.array("missing"), Catch::Contains("no array 'missing'"));
}

TEST_CASE("damaged checkpoints are rejected with a specific message", "[train][checkpoint]") {
  const fs::path dir = temp_dir("ckpt_damage");
  const fs::path good = dir / "good.bin";
  save_checkpoint(good.string(), sample_checkpoint());
  const std::string bytes = read_all(good);

  write_all(dir / "truncated.bin", bytes.substr(0, bytes.size() - 5));
  CHECK_THROWS_WITH(load_checkpoint((dir / "truncated.bin").string()), Catch::Contains("truncated"));
  write_all(dir / "short.bin", bytes.substr(0, 10));
  CHECK_THROWS_WITH(load_checkpoint((dir / "short.bin").string()), Catch::Contains("truncated"));
  std::string flipped = bytes;
  flipped[flipped.size() - 3] ^= 0x10;
  write_all(dir / "flipped.bin", flipped);
  CHECK_THROWS_WITH(load_checkpoint((dir / "flipped.bin").string()), Catch::Contains("checksum"));
  write_all(dir / "magic.bin", "NOTACHECKPOINT" + bytes);
  CHECK_THROWS_WITH(load_checkpoint((dir / "magic.bin").string()), Catch::Contains("bad magic"));
  CHECK_THROWS_WITH(load_checkpoint((dir / "absent.bin").string()), Catch::Contains("cannot open"));
}

TEST_CASE("a failed or partial write never replaces a good checkpoint", "[train][checkpoint]") {
  const fs::path dir = temp_dir("ckpt_partial");
  const fs::path path = dir / "c.bin";
  save_checkpoint(path.string(), sample_checkpoint());
  // A crash mid-write leaves only the temporary file (path.tmp.<pid>); the real one must still load.
  const std::string temporary = path.string() + ".tmp." + std::to_string(::getpid());
  write_all(temporary, "NERFCLCK partial garbage");
  CHECK(load_checkpoint(path.string()).meta.at("step") == 42);
  // A write that cannot complete (its temporary path is a directory) throws, keeps the old file and
  // leaves the previous copy alone.
  fs::remove(temporary);
  fs::create_directories(temporary);
  Checkpoint other = sample_checkpoint();
  other.meta["step"] = 99;
  CHECK_THROWS_WITH(save_checkpoint(path.string(), other), Catch::Contains(temporary));
  CHECK(load_checkpoint(path.string()).meta.at("step") == 42);
  CHECK_FALSE(fs::exists(previous_checkpoint_path(path.string())));
  // Once it can: the old one becomes the previous copy, the new one takes its name.
  fs::remove(temporary);
  save_checkpoint(path.string(), other);
  CHECK(load_checkpoint(path.string()).meta.at("step") == 99);
  CHECK(load_checkpoint(previous_checkpoint_path(path.string())).meta.at("step") == 42);
  CHECK_FALSE(fs::exists(temporary));
}
