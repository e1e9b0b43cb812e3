// libFuzzer target: the viewer's frame-request parser on arbitrary query strings ("a=b&c=d", split the
// way the HTTP server hands parameters over). Only nerfcl::BadRequest may escape it.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "nerfcl/view/frame_request.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string query(reinterpret_cast<const char*>(data), size);
  std::map<std::string, std::string> parameters;
  std::size_t start = 0;
  while (start <= query.size()) {
    const std::size_t amp = query.find('&', start);
    const std::string item = query.substr(start, amp == std::string::npos ? std::string::npos : amp - start);
    const std::size_t eq = item.find('=');
    parameters[item.substr(0, eq)] = eq == std::string::npos ? "" : item.substr(eq + 1);
    if (amp == std::string::npos) break;
    start = amp + 1;
  }
  try {
    const nerfcl::FrameRequest request = nerfcl::parse_frame_request(parameters);
    // What the parser promises: a frame the server can allocate, finite intrinsics and pose.
    if (request.intrinsics.width < 1 || request.intrinsics.width > nerfcl::kMaxFrameSide ||
        request.intrinsics.height < 1 || request.intrinsics.height > nerfcl::kMaxFrameSide)
      __builtin_trap();
    for (float v : request.camera_to_world)
      if (!(v == v) || v > 1e7f || v < -1e7f) __builtin_trap();
  } catch (const nerfcl::BadRequest&) {
  }
  return 0;
}
