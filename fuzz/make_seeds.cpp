// Writes small valid seed inputs for the fuzz targets into <out>/<target>/ (default fuzz/corpus).
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "nerfcl/data/image_io.h"
#include "nerfcl/data/npy.h"
#include "nerfcl/data/npz.h"

namespace fs = std::filesystem;

namespace {
void write(const fs::path& path, const std::vector<std::uint8_t>& bytes) {
  fs::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
}
void write(const fs::path& path, const std::string& text) {
  write(path, std::vector<std::uint8_t>(text.begin(), text.end()));
}
}  // namespace

int main(int argc, char** argv) {
  const fs::path out = argc > 1 ? argv[1] : "fuzz/corpus";
  const std::vector<double> pose = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 4, 0, 0, 0, 1};
  std::vector<double> poses;
  for (int i = 0; i < 2; ++i) poses.insert(poses.end(), pose.begin(), pose.end());
  const std::vector<float> images(2 * 2 * 2 * 3, 0.5f);
  // npy: float32 and float64, several ranks and versions.
  write(out / "fuzz_npy" / "f4_2x3.npy", nerfcl::make_npy({2, 3}, std::vector<float>{1, 2, 3, 4, 5, 6}));
  write(out / "fuzz_npy" / "f8_scalar.npy", nerfcl::make_npy({}, std::vector<double>{138.9}));
  write(out / "fuzz_npy" / "f8_poses.npy", nerfcl::make_npy({2, 4, 4}, poses));
  write(out / "fuzz_npy" / "v2_u1.npy", nerfcl::make_npy_raw("|u1", {3}, {1, 2, 3}, 2));
  write(out / "fuzz_npy" / "v3_i4.npy", nerfcl::make_npy_raw("<i4", {1}, {1, 0, 0, 0}, 3));
  // npz: a valid 2-image Tiny NeRF archive, stored and deflated.
  const std::map<std::string, std::vector<std::uint8_t>> members = {
      {"images", nerfcl::make_npy({2, 2, 2, 3}, images)},
      {"poses", nerfcl::make_npy({2, 4, 4}, poses)},
      {"focal", nerfcl::make_npy({}, std::vector<float>{2.0f})}};
  for (bool deflate : {false, true}) {
    const fs::path path = out / "fuzz_npz" / (deflate ? "tiny_deflated.npz" : "tiny_stored.npz");
    fs::create_directories(path.parent_path());
    nerfcl::write_npz(path.string(), members, deflate);
  }
  // Blender JSON.
  write(out / "fuzz_blender_json" / "two_frames.json",
        std::string("{\"camera_angle_x\": 0.6911112070083618, \"frames\": [") +
            "{\"file_path\": \"./train/r_0\", \"rotation\": 0.0125, \"transform_matrix\": "
            "[[-0.9999, 0.0041, -0.0133, -0.0537], [-0.0139, -0.2996, 0.9539, 3.8454], "
            "[0.0, 0.9540, 0.2997, 1.2080], [0.0, 0.0, 0.0, 1.0]]},"
            "{\"file_path\": \"train/r_1.png\", \"transform_matrix\": "
            "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]}]}");
  write(out / "fuzz_blender_json" / "empty_frames.json", std::string("{\"camera_angle_x\": 0.5, \"frames\": []}"));
  // transforms.json (instant-ngp's fox header, one OPENCV frame with per-frame focal) and COLMAP files; the
  // first byte of a fuzz_colmap input picks the parser (0 cameras.txt, 1 cameras.bin, 2 images.txt, ...).
  write(out / "fuzz_transforms_json" / "opencv.json",
        std::string("{\"fl_x\": 1375.52, \"fl_y\": 1374.49, \"k1\": 0.0578, \"k2\": -0.0805, \"p1\": -0.00098, "
                    "\"p2\": 0.00016, \"cx\": 554.6, \"cy\": 965.3, \"w\": 64, \"h\": 48, \"aabb_scale\": 4, "
                    "\"frames\": [{\"file_path\": \"images/0001.jpg\", \"fl_x\": 50, \"transform_matrix\": "
                    "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]}], \"train_filenames\": "
                    "[\"images/0001.jpg\"]}"));
  write(out / "fuzz_colmap" / "cameras.txt",
        std::string(1, '\x00') +
            "# cameras\n1 SIMPLE_RADIAL 720 1280 1000 360 640 0.05\n2 OPENCV 64 48 50 50 32 24 0.1 0 0 0\n");
  std::string camera_bin = std::string(1, '\x01');
  const auto append = [&](const void* p, std::size_t n) { camera_bin.append(static_cast<const char*>(p), n); };
  const std::uint64_t one = 1, width = 64, height = 48;
  const std::int32_t id = 1, model = 0;  // SIMPLE_PINHOLE: f cx cy
  const double params[3] = {50, 32, 24};
  append(&one, 8), append(&id, 4), append(&model, 4), append(&width, 8), append(&height, 8), append(params, 24);
  write(out / "fuzz_colmap" / "cameras.bin", camera_bin);
  // images.bin (selector 3): one image with one 2-D point; points3D.bin (selector 5): one point seen by it.
  std::string images_bin = std::string(1, '\x03');
  const auto put = [](std::string& s, const void* p, std::size_t n) { s.append(static_cast<const char*>(p), n); };
  const double image_pose[7] = {1, 0, 0, 0, 0, 0, 4};
  const double xy[2] = {10.5, 20.5};
  const std::int64_t no_point = -1;
  put(images_bin, &one, 8), put(images_bin, &id, 4), put(images_bin, image_pose, 56), put(images_bin, &id, 4);
  images_bin += std::string("train/r_0.png") + '\0';
  put(images_bin, &one, 8), put(images_bin, xy, 16), put(images_bin, &no_point, 8);
  write(out / "fuzz_colmap" / "images.bin", images_bin);
  std::string points_bin = std::string(1, '\x05');
  const double xyz[3] = {0.5, 0.2, -0.1}, error = 0.7;
  const std::uint8_t rgb[3] = {255, 128, 0};
  const std::int32_t point2d = 0;
  put(points_bin, &one, 8), put(points_bin, &one, 8), put(points_bin, xyz, 24), put(points_bin, rgb, 3);
  put(points_bin, &error, 8), put(points_bin, &one, 8), put(points_bin, &id, 4), put(points_bin, &point2d, 4);
  write(out / "fuzz_colmap" / "points3D.bin", points_bin);
  write(out / "fuzz_colmap" / "images.txt",
        std::string(
            "\x02# images\n1 1 0 0 0 0 0 4 1 train/r_0.png\n\n2 0.7071068 0.7071068 0 0 1 2 3 1 b.png\n1 2 -1\n"));
  write(out / "fuzz_colmap" / "points3D.txt", std::string("\x04# points\n1 0.5 0.2 -0.1 255 128 0 0.7 1 0 2 5\n"));
  // The viewer's frame queries: a minimal one and one with every parameter.
  write(out / "fuzz_frame_request" / "minimal.txt",
        std::string("pose=1,0,0,0,0,0,-1,-4,0,1,0,0&width=50&height=50&fx=69.4"));
  write(out / "fuzz_frame_request" / "full.txt",
        std::string("pose=1,0,0,0,0,0,-1,-4,0,1,0,0,0,0,0,1&width=64&height=48&fx=55.5&fy=60&cx=30.5&cy=20"
                    "&mode=depth&format=jpg&client=c1&seq=7&t=3"));
  // PNG: gray, RGB, RGBA, gray+alpha, written by the project's own writer.
  for (int channels : {1, 2, 3, 4}) {
    nerfcl::Image image{5, 3, channels, std::vector<float>(5 * 3 * channels)};
    for (std::size_t i = 0; i < image.data.size(); ++i) image.data[i] = static_cast<float>(i % 7) / 6.0f;
    const fs::path path = out / "fuzz_png" / ("c" + std::to_string(channels) + ".png");
    fs::create_directories(path.parent_path());
    nerfcl::write_image(path.string(), image);
  }
  std::cout << "seeds written under " << out << "\n";
  return 0;
}
