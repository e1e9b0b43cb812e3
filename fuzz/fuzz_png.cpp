// libFuzzer target: PNG decoding through read_image (OpenImageIO + libpng) from a temp file.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/nerfcl-fuzz-png-" + std::to_string(getpid()) + ".png";
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) return 0;
  std::fwrite(data, 1, size, file);
  std::fclose(file);
  try {
    nerfcl::read_image_header(path);
    nerfcl::read_image(path);
  } catch (const nerfcl::Error&) {
  }
  return 0;
}
