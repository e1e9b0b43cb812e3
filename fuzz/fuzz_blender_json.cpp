// libFuzzer target: the text of a Blender transforms_*.json.
#include <cstddef>
#include <cstdint>
#include <string>

#include "nerfcl/data/blender_loader.h"
#include "nerfcl/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const nerfcl::BlenderTransforms transforms =
        nerfcl::parse_blender_transforms(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json");
    for (const nerfcl::BlenderFrame& frame : transforms.frames) {
      nerfcl::blender_view_name(frame.file_path);
      nerfcl::blender_image_path("/scene", frame.file_path);
    }
  } catch (const nerfcl::Error&) {
  }
  return 0;
}
