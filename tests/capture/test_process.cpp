// nerfcl process end to end on scenes with known cameras (the textured room, ray-cast here): photos and a
// video in, poses out within 1% of the rig radius and 1 degree after a similarity; disconnected inputs;
// and every refusal, each exiting non-zero with nothing written.
#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "nerfcl/capture/colmap_log.h"
#include "nerfcl/capture/image_inputs.h"
#include "nerfcl/capture/similarity.h"
#include "nerfcl/data/colmap_loader.h"
#include "nerfcl/data/transforms_loader.h"
#include "support/test_context.h"
#include "textured_room.h"

using namespace nerfcl;
using nerfcl::testing::run_command;
using nerfcl::testing::run_nerfcl;
namespace fs = std::filesystem;

namespace {

// The capture-test bounds, the same the fox's capture is held to: median camera-centre error under 1% of
// the rig radius, median rotation error under 1 degree.
constexpr double kMaxCentreError = 0.01, kMaxRotationDegrees = 1.0;
constexpr int kWidth = 320, kHeight = 240;
constexpr float kFocal = 260, kOrbitRadius = 4;

fs::path fresh_folder(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_process_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string read_text(const fs::path& path) {
  std::ifstream file(path);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

std::vector<testing::RoomCamera> room_orbit(int count) {
  return testing::orbit_cameras(count, kOrbitRadius, 0.0f, 2 * static_cast<float>(M_PI) / count, 0.6f, 1.4f, kWidth,
                                kHeight, kFocal);
}

// count cameras along an arc, 15 degrees apart (the spacing of a 24-view orbit, which registers whole).
std::vector<testing::RoomCamera> room_arc(int count) {
  return testing::orbit_cameras(count, kOrbitRadius, 0.0f, 2 * static_cast<float>(M_PI) / 24, 0.6f, 1.4f, kWidth,
                                kHeight, kFocal);
}

// Photos of room from cameras, named prefix_000.png, ...
void write_room_photos(const fs::path& folder, const testing::TexturedRoom& room,
                       const std::vector<testing::RoomCamera>& cameras, const std::string& prefix) {
  fs::create_directories(folder);
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    char name[64];
    std::snprintf(name, sizeof(name), "%s_%03zu.png", prefix.c_str(), i);
    write_capture_image((folder / name).string(), testing::render_room(room, cameras[i]));
  }
}

// Nothing named scene or scene.tmp.* / scene.old.* beside it.
bool left_nothing(const fs::path& scene) {
  if (fs::exists(scene)) return false;
  for (const auto& entry : fs::directory_iterator(scene.parent_path()))
    if (entry.path().filename().string().rfind(scene.filename().string() + ".", 0) == 0) return false;
  return true;
}

// The processed scene's poses (both splits, by view name) against the known cameras, matched by the
// position of each view among the sorted names.
PoseComparison compare_with_truth(const fs::path& scene, const std::vector<testing::RoomCamera>& truth) {
  LoadOptions load;
  load.downscale = 4;  // the poses are what is compared; decoding small images is enough
  const Scene loaded = load_transforms_scene(scene.string(), load);
  std::map<std::string, std::array<float, 16>> by_name;
  for (const auto* split : {&loaded.train, &loaded.test})
    for (const View& view : *split) by_name[view.name] = view.camera_to_world;
  REQUIRE(by_name.size() == truth.size());
  std::vector<std::array<float, 16>> estimated, reference;
  std::size_t k = 0;
  for (const auto& [name, pose] : by_name) {
    estimated.push_back(pose);
    reference.push_back(truth[k++].camera_to_world);
  }
  return compare_poses(estimated, reference);
}

}  // namespace

TEST_CASE("nerfcl process recovers the cameras of photos with known poses", "[capture][process_e2e]") {
  const fs::path dir = fresh_folder("photos");
  const std::vector<testing::RoomCamera> cameras = room_orbit(24);
  write_room_photos(dir / "photos", testing::TexturedRoom{}, cameras, "room");
  const fs::path scene = dir / "scene";
  const auto run =
      run_nerfcl("process --images " + (dir / "photos").string() + " --out " + scene.string() + " --downscales 2");
  INFO(run.output);
  REQUIRE(run.exit_code == 0);
  // One line per stage, with its counts.
  CHECK_THAT(run.output, Catch::Contains("photos: 24 photos, 320x240, copied"));
  CHECK_THAT(run.output, Catch::Contains("features: 24 images, "));
  CHECK_THAT(run.output, Catch::Contains("matching: exhaustive, 276 pairs tried: "));
  CHECK_THAT(run.output, Catch::Contains("mapping: 24 of 24 images registered, "));
  CHECK_THAT(run.output, Catch::Contains("undistortion: not needed (OPENCV"));
  CHECK_THAT(run.output, Catch::Contains("scene: transforms.json (24 frames, OPENCV"));
  // The feature count of the line (read from COLMAP's database) is the sum its log gives per image.
  std::smatch features;
  REQUIRE(std::regex_search(run.output, features, std::regex("features: 24 images, ([0-9 ]+) SIFT")));
  std::string digits = features[1];
  digits.erase(std::remove(digits.begin(), digits.end(), ' '), digits.end());
  long long logged = 0;
  const auto entries = parse_extraction_log(read_text(scene / "colmap" / "feature_extractor.log"));
  CHECK(entries.size() == 24);
  for (const ExtractedImage& entry : entries) logged += entry.features;
  CHECK(std::stoll(digits) == logged);

  // nerfstudio's layout; the work files but the logs and the record are gone.
  CHECK(fs::is_regular_file(scene / "transforms.json"));
  CHECK(fs::is_regular_file(scene / "sparse" / "0" / "cameras.bin"));
  CHECK(fs::is_regular_file(scene / "colmap" / "process.json"));
  CHECK_FALSE(fs::exists(scene / "colmap" / "database.db"));
  CHECK_FALSE(fs::exists(scene / "images_8"));
  const ImageHeader half = read_image_header((scene / "images_2" / "room_000.png").string());
  const ImageHeader quarter = read_image_header((scene / "images_4" / "room_023.png").string());
  CHECK((half.width == 160 && half.height == 120));
  CHECK((quarter.width == 80 && quarter.height == 60));
  CHECK(read_text(scene / "images" / "room_005.png") == read_text(dir / "photos" / "room_005.png"));

  // The transforms loader (what `nerfcl train --data` picks) and the COLMAP loader both read it.
  const PoseComparison poses = compare_with_truth(scene, cameras);
  INFO("median centre error " << poses.median_centre_error / poses.rig_radius * 100 << "% of the rig radius, "
                              << "median rotation error " << poses.median_rotation_error << " deg");
  CHECK(poses.median_centre_error < kMaxCentreError * poses.rig_radius);
  CHECK(poses.median_rotation_error < kMaxRotationDegrees);
  LoadOptions small;
  small.downscale = 4;
  const Scene colmap = load_colmap_scene(scene.string(), small);
  CHECK(colmap.train.size() + colmap.test.size() == 24);
  const Scene loaded = load_transforms_scene(scene.string(), small);
  CHECK(loaded.train.front().intrinsics.fx == Approx(kFocal / 4).epsilon(0.01));  // COLMAP's focal within 1%
  const auto info = run_nerfcl("info --data " + scene.string());
  CHECK_THAT(info.output, Catch::Contains("transforms-json"));

  // An existing scene is refused, and replaced with --overwrite only after the new one is whole.
  const auto again = run_nerfcl("process --images " + (dir / "photos").string() + " --out " + scene.string());
  CHECK(again.exit_code != 0);
  CHECK_THAT(again.output, Catch::Contains("is not empty; pass --overwrite to replace it"));
  fs::remove_all(dir);
}

TEST_CASE("nerfcl process keeps the largest of disconnected models and names the images left out",
          "[capture][process_e2e]") {
  // Two rooms that share no texture (arcs of 14 and 8 views) and two frames of noise: COLMAP makes two models.
  const fs::path dir = fresh_folder("disconnected");
  const std::vector<testing::RoomCamera> a = room_arc(14);
  testing::TexturedRoom other;
  other.seed = 2;
  write_room_photos(dir / "photos", testing::TexturedRoom{}, a, "a");
  write_room_photos(dir / "photos", other, room_arc(8), "b");
  for (int i = 0; i < 2; ++i)
    write_capture_image((dir / "photos" / ("noise_" + std::to_string(i) + ".png")).string(),
                        testing::noise_image(kWidth, kHeight, 100 + i));
  const fs::path scene = dir / "scene";
  const std::string command = "process --images " + (dir / "photos").string() + " --out " + scene.string() +
                              " --downscales 0 --min-registered ";
  // 14 of 24 is below the default 0.8: refused, each image left out named, nothing written.
  const auto refused = run_nerfcl(command + "0.8");
  INFO(refused.output);
  CHECK(refused.exit_code != 0);
  CHECK_THAT(refused.output, Catch::Contains("COLMAP registered 14 of the 24 images"));
  CHECK_THAT(refused.output,
             Catch::Contains("COLMAP made 2 disconnected models (14, 8 images); kept the largest (14 images)"));
  CHECK_THAT(refused.output, Catch::Contains("not registered: b_000.png, b_001.png, b_002.png"));
  CHECK_THAT(refused.output, Catch::Contains("noise_0.png, noise_1.png"));
  CHECK(left_nothing(scene));
}

TEST_CASE("nerfcl process keeps the sharpest frame of each window of a video", "[capture][process_e2e]") {
  // 24 views, each shown as 3 frames of which the first and last are blurred: 72 frames at 30 fps. Keeping
  // 24 frames, the sharpest of each window of 3 is the middle one.
  const fs::path dir = fresh_folder("video");
  const std::vector<testing::RoomCamera> cameras = room_orbit(24);
  fs::create_directories(dir / "frames");
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const Image sharp = testing::render_room(testing::TexturedRoom{}, cameras[i]);
    // A 5 x 5 box blur (edges clamped) for the neighbours.
    Image blurred = sharp;
    for (int y = 0; y < kHeight; ++y)
      for (int x = 0; x < kWidth; ++x)
        for (int c = 0; c < 3; ++c) {
          float sum = 0;
          for (int dy = -2; dy <= 2; ++dy)
            for (int dx = -2; dx <= 2; ++dx)
              sum +=
                  sharp.data[(std::clamp(y + dy, 0, kHeight - 1) * kWidth + std::clamp(x + dx, 0, kWidth - 1)) * 3 + c];
          blurred.data[(y * kWidth + x) * 3 + c] = sum / 25;
        }
    for (int k = 0; k < 3; ++k) {
      char name[64];
      std::snprintf(name, sizeof(name), "f_%03zu.png", 3 * i + k);
      write_capture_image((dir / "frames" / name).string(), k == 1 ? sharp : blurred);
    }
  }
  const fs::path video = dir / "room.mp4";
  const auto encoded =
      run_command("ffmpeg -nostdin -v error -framerate 30 -i " + (dir / "frames" / "f_%03d.png").string() +
                  " -c:v libx264 -crf 12 -pix_fmt yuv420p " + video.string() + " 2>&1");
  INFO(encoded.output);
  REQUIRE(encoded.exit_code == 0);
  const fs::path scene = dir / "scene";
  const auto run =
      run_nerfcl("process --video " + video.string() + " --frames 24 --downscales 1 --out " + scene.string());
  INFO(run.output);
  REQUIRE(run.exit_code == 0);
  CHECK_THAT(run.output, Catch::Contains("frames: 24 of 72 frames (30 fps, 320x240)"));
  CHECK_THAT(run.output, Catch::Contains("matching: sequential, loop detection off (no --vocab-tree file)"));
  CHECK_THAT(run.output, Catch::Contains("mapping: 24 of 24 images registered"));
  const nlohmann::json record = nlohmann::json::parse(read_text(scene / "colmap" / "process.json"));
  REQUIRE(record["video_frames"].size() == 24);
  for (std::size_t k = 0; k < 24; ++k) {
    CHECK(record["video_frames"][k]["name"] ==
          "frame_" + std::string(k + 1 < 10 ? "0000" : "000") + std::to_string(k + 1) + ".jpg");
    CHECK(record["video_frames"][k]["source_frame"] == 3 * k + 1);
  }
  const PoseComparison poses = compare_with_truth(scene, cameras);
  INFO("median centre error " << poses.median_centre_error / poses.rig_radius * 100 << "% of the rig radius, "
                              << "median rotation error " << poses.median_rotation_error << " deg");
  CHECK(poses.median_centre_error < kMaxCentreError * poses.rig_radius);
  CHECK(poses.median_rotation_error < kMaxRotationDegrees);
  fs::remove_all(dir);
}

TEST_CASE("nerfcl process refuses what it cannot process, exiting non-zero with nothing written", "[capture]") {
  const fs::path dir = fresh_folder("refusals");
  const fs::path photos = dir / "photos", scene = dir / "scene";
  write_room_photos(photos, testing::TexturedRoom{}, room_orbit(3), "room");
  const std::string process = std::string(NERFCL_BINARY) + " process ";
  const std::string args = "--images " + photos.string() + " --out " + scene.string();
  struct Case {
    std::string what, command, message;
  };
  std::vector<Case> cases;
  // No colmap on PATH (a folder that lacks it), then ffmpeg missing where colmap is found.
  fs::create_directories(dir / "only_colmap");
  fs::create_symlink("/usr/bin/colmap", dir / "only_colmap" / "colmap");
  cases.push_back({"colmap missing", "/usr/bin/env PATH=" + (dir / "empty_bin").string() + " " + process + args,
                   "colmap is not installed (not found on PATH): install Debian's colmap package "
                   "(apt-get install colmap)"});
  const fs::path video = dir / "broken.mp4";
  std::ofstream(video) << "these bytes are no video";
  cases.push_back({"ffmpeg missing",
                   "/usr/bin/env PATH=" + (dir / "only_colmap").string() + " " + process + "--video " + video.string() +
                       " --out " + scene.string(),
                   "ffmpeg is not installed (not found on PATH): install Debian's ffmpeg package"});
  cases.push_back({"unreadable video", process + "--video " + video.string() + " --out " + scene.string(),
                   "ffmpeg cannot read the video '" + video.string() + "'"});
  cases.push_back({"missing video", process + "--video " + (dir / "none.mp4").string() + " --out " + scene.string(),
                   "does not exist"});
  cases.push_back({"both inputs", process + args + " --video " + video.string(), "exactly one of --images"});
  cases.push_back({"--frames with photos", process + args + " --frames 10", "--frames applies to --video only"});
  cases.push_back(
      {"unknown matcher", process + args + " --matcher vocab", "--matcher must be exhaustive or sequential"});
  cases.push_back({"unknown camera model", process + args + " --camera-model FOV", "--camera-model must be one of"});
  cases.push_back({"output inside the input",
                   process + "--images " + photos.string() + " --out " + (photos / "scene").string(), "overlap"});
  // Fewer than 3 photos, a file that is not an image, one that does not decode.
  const fs::path two = dir / "two", with_text = dir / "with_text", with_broken = dir / "with_broken";
  fs::create_directories(two);
  fs::copy(photos / "room_000.png", two / "room_000.png");
  fs::copy(photos / "room_001.png", two / "room_001.png");
  fs::copy(photos, with_text);
  std::ofstream(with_text / "notes.txt") << "shot on a cloudy day";
  fs::copy(photos, with_broken);
  std::ofstream(with_broken / "room_003.png") << "not a PNG";
  cases.push_back({"two photos", process + "--images " + two.string() + " --out " + scene.string(),
                   "holds 2 photos; a capture needs at least 3"});
  cases.push_back({"a text file", process + "--images " + with_text.string() + " --out " + scene.string(),
                   "notes.txt' is not an image"});
  cases.push_back({"an undecodable photo", process + "--images " + with_broken.string() + " --out " + scene.string(),
                   "room_003.png' is not an image nerfcl can read"});
  for (const Case& c : cases) {
    const auto result = run_command(c.command + " 2>&1");
    INFO(c.what << ": " << result.output);
    CHECK(result.exit_code != 0);
    CHECK_THAT(result.output, Catch::Contains(c.message));
    CHECK(left_nothing(scene));
  }
  // A non-empty output folder is refused and left as it was.
  fs::create_directories(scene);
  std::ofstream(scene / "keep.txt") << "mine";
  const auto occupied = run_command(process + args + " 2>&1");
  CHECK(occupied.exit_code != 0);
  CHECK_THAT(occupied.output, Catch::Contains("'" + scene.string() + "' exists and is not empty; pass --overwrite"));
  CHECK(read_text(scene / "keep.txt") == "mine");
  fs::remove_all(dir);
}
