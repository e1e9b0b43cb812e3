// libFuzzer target: .npy parsing from memory. Only nerfcl::Error may escape the parser.
#include <cstddef>
#include <cstdint>

#include "nerfcl/data/npy.h"
#include "nerfcl/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const nerfcl::NpyArray array = nerfcl::parse_npy(data, size, "fuzz");
    if (array.is_float32() || array.is_float64()) nerfcl::npy_to_double(array, "fuzz");
  } catch (const nerfcl::Error&) {
  }
  try {
    nerfcl::parse_npy_header(data, size, "fuzz");
  } catch (const nerfcl::Error&) {
  }
  return 0;
}
