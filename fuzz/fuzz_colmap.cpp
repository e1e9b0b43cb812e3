// libFuzzer target: COLMAP model files. The first byte picks the parser (cameras, images, points; text or
// binary), the rest is the file.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "nerfcl/data/colmap_model.h"
#include "nerfcl/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::vector<std::uint8_t> bytes(data + 1, data + size);
  const std::string text(bytes.begin(), bytes.end());
  try {
    switch (data[0] % 6) {
      case 0:
        for (const nerfcl::ColmapCamera& camera : nerfcl::parse_colmap_cameras_text(text, "fuzz"))
          nerfcl::validate_distortion(nerfcl::colmap_intrinsics(camera, "fuzz"), "fuzz");
        break;
      case 1:
        for (const nerfcl::ColmapCamera& camera : nerfcl::parse_colmap_cameras_binary(bytes, "fuzz"))
          nerfcl::validate_distortion(nerfcl::colmap_intrinsics(camera, "fuzz"), "fuzz");
        break;
      case 2:
        nerfcl::parse_colmap_images_text(text, "fuzz");
        break;
      case 3:
        nerfcl::parse_colmap_images_binary(bytes, "fuzz");
        break;
      case 4:
        nerfcl::parse_colmap_points_text(text, "fuzz");
        break;
      default:
        nerfcl::parse_colmap_points_binary(bytes, "fuzz");
        break;
    }
  } catch (const nerfcl::Error&) {
  }
  return 0;
}
