// libFuzzer target: the text of an instant-ngp / nerfstudio transforms.json, through every frame's intrinsics.
#include <cstddef>
#include <cstdint>
#include <string>

#include "nerfcl/data/transforms_loader.h"
#include "nerfcl/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const nerfcl::TransformsFile file =
        nerfcl::parse_transforms_json(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json");
    for (const nerfcl::TransformsFrame& frame : file.frames) {
      nerfcl::transforms_pose_to_world(frame.transform_matrix, file);
      const nerfcl::Intrinsics k = nerfcl::transforms_intrinsics(file.camera, frame.camera, 64, 48, "fuzz");
      nerfcl::validate_distortion(k, "fuzz");
    }
  } catch (const nerfcl::Error&) {
  }
  return 0;
}
