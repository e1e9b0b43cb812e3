// libFuzzer target: .npz archives from memory, every member parsed, then the Tiny NeRF loader on it.
#include <cstddef>
#include <cstdint>

#include "nerfcl/data/npz.h"
#include "nerfcl/data/tiny_npz_loader.h"
#include "nerfcl/util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const nerfcl::NpzArchive archive = nerfcl::NpzArchive::open_memory(data, size, "fuzz");
    for (const std::string& name : archive.names()) {
      try {
        archive.header(name);
        archive.array(name);
      } catch (const nerfcl::Error&) {
      }
    }
    nerfcl::LoadOptions options;
    options.threads = 1;
    nerfcl::load_tiny_npz_archive(archive, "fuzz.npz", options);
  } catch (const nerfcl::Error&) {
  }
  return 0;
}
