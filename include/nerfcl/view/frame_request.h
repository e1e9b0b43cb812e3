// One frame a viewer asks for: a camera (pose and pinhole intrinsics), what to show, and who asks; parsed
// from an HTTP query and validated before any device work, so no request can crash or exhaust the server.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>

#include "nerfcl/data/scene.h"
#include "nerfcl/util/error.h"

namespace nerfcl {

// A request the server refuses with a 4xx status and this message.
class BadRequest : public Error {
 public:
  explicit BadRequest(const std::string& message) : Error(message) {}
};

enum class FrameMode { Color, Depth, Opacity };
const char* frame_mode_name(FrameMode mode);  // "color", "depth", "opacity"

// Frame size limits: a long side beyond this is a typo or an attack, not a view (the page's slider
// stops at 1024). 2048 x 2048 x (3 colour + depth + opacity) floats is 80 MiB of host memory at most.
constexpr int kMaxFrameSide = 2048;

struct FrameRequest {
  std::array<float, 16> camera_to_world{};  // row-major, OpenGL convention; last row 0 0 0 1
  Intrinsics intrinsics;                    // pixels of this frame
  FrameMode mode = FrameMode::Color;
  std::string format = "png";  // "png" (exact pixels) or "jpg" (smaller, for frames while the camera moves)
  std::string client;          // the asking page's id ([A-Za-z0-9_-], at most 64 characters), or empty
  std::uint64_t sequence = 0;  // the client's request counter: an older request of a client is dropped
};

// Parameters (all but the first four optional):
//   pose   12 or 16 comma-separated numbers, the camera-to-world rows (a missing 4th row is 0 0 0 1);
//   width, height  in [1, kMaxFrameSide];
//   fx     focal length in pixels, [0.001, 1e6] (a smaller one gives infinite ray directions); fy defaults to fx; cx,
//   cy default to width/2, height/2 and
//          must lie within 10 frame sizes of the frame;
//   mode   color | depth | opacity (default color); format png | jpg (default png);
//   client, seq  as FrameRequest.
// Throws BadRequest naming the parameter for a missing, unknown, malformed or out-of-range value: a
// non-finite number, a rotation block that is not orthonormal within 1e-3 or is a reflection (a pose a
// camera cannot have).
FrameRequest parse_frame_request(const std::map<std::string, std::string>& parameters);

}  // namespace nerfcl
