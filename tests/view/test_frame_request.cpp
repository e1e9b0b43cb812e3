// Frame requests: a valid query parses to the camera it names; every malformed or out-of-range value
// is refused with a message naming the parameter (the server answers those with 400).
#include <catch2/catch.hpp>

#include "nerfcl/view/frame_request.h"

using namespace nerfcl;

namespace {
using Params = std::map<std::string, std::string>;
Params valid() {
  return {{"pose", "1,0,0,0.5,0,0,-1,-4,0,1,0,0.25"}, {"width", "64"}, {"height", "48"}, {"fx", "55.5"}};
}
void check_refused(Params params, const std::string& message) {
  INFO("expected refusal containing: " << message);
  CHECK_THROWS_AS(parse_frame_request(params), BadRequest);
  CHECK_THROWS_WITH(parse_frame_request(params), Catch::Contains(message));
}
}  // namespace

TEST_CASE("frame requests parse to their camera", "[view][request]") {
  Params params = valid();
  params["pose"] = "1,0,0,0.5,0,0,-1,-4,0,1,0,0.25";
  const FrameRequest request = parse_frame_request(params);
  const std::array<float, 16> expected = {1, 0, 0, 0.5f, 0, 0, -1, -4, 0, 1, 0, 0.25f, 0, 0, 0, 1};
  CHECK(request.camera_to_world == expected);
  CHECK(request.intrinsics.width == 64);
  CHECK(request.intrinsics.height == 48);
  CHECK(request.intrinsics.fx == 55.5f);
  CHECK(request.intrinsics.fy == 55.5f);  // fy defaults to fx
  CHECK(request.intrinsics.cx == 32.0f);  // cx, cy default to the frame centre
  CHECK(request.intrinsics.cy == 24.0f);
  CHECK(request.mode == FrameMode::Color);
  CHECK(request.format == "png");

  params["pose"] += ",0,0,0,1";  // a 16-number pose with its last row
  params["fy"] = "60";
  params["cx"] = "30.5";
  params["cy"] = "20";
  params["mode"] = "depth";
  params["format"] = "jpg";
  params["client"] = "c123-ab_Z";
  params["seq"] = "41";
  const FrameRequest full = parse_frame_request(params);
  CHECK(full.camera_to_world == expected);
  CHECK(full.intrinsics.fy == 60.0f);
  CHECK(full.intrinsics.cx == 30.5f);
  CHECK(full.mode == FrameMode::Depth);
  CHECK(full.format == "jpg");
  CHECK(full.client == "c123-ab_Z");
  CHECK(full.sequence == 41);
}

TEST_CASE("malformed frame requests are refused naming the parameter", "[view][request]") {
  const auto with = [](const std::string& name, const std::string& value) {
    Params params = valid();
    params[name] = value;
    return params;
  };
  const auto without = [](const std::string& name) {
    Params params = valid();
    params.erase(name);
    return params;
  };
  check_refused(without("pose"), "'pose' is required");
  check_refused(without("width"), "'width' is required");
  check_refused(without("fx"), "'fx' is required");
  check_refused(with("pose", "nan,0,0,0,0,1,0,0,0,0,1,0"), "'pose' is not a finite number");
  check_refused(with("pose", "inf,0,0,0,0,1,0,0,0,0,1,0"), "'pose' is not a finite number");
  check_refused(with("pose", "1e39,0,0,0,0,1,0,0,0,0,1,0"), "'pose' is not a finite number");
  check_refused(with("pose", "0x1p3,0,0,0,0,1,0,0,0,0,1,0"), "'pose' is not a finite number");
  check_refused(with("pose", "1,0,0,0,0,1,0,0,0,0,1"), "12 or 16 numbers");
  check_refused(with("pose", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1,0"), "12 or 16 numbers");
  check_refused(with("pose", "1,0,0,0,,1,0,0,0,0,1,0"), "'pose' is not a number");
  check_refused(with("pose", "2,0,0,0,0,1,0,0,0,0,1,0"), "not a rotation");
  check_refused(with("pose", "1,0,0,0,0,1,0,0,0,0,1,0,0,0,1,1"), "last row");
  check_refused(with("pose", "1,0,0,2e6,0,1,0,0,0,0,1,0"), "more than 1e6 units");
  check_refused(with("width", "0"), "'width' must be a whole number of pixels in [1, 2048]");
  check_refused(with("width", "100000"), "'width' must be a whole number of pixels in [1, 2048]");
  check_refused(with("height", "12.5"), "'height' must be a whole number");
  check_refused(with("height", "-1"), "'height' must be a whole number");
  check_refused(with("fx", "0"), "'fx' must be in [0.001, 1e6]");
  check_refused(with("fx", "-5"), "'fx' must be in [0.001, 1e6]");
  check_refused(with("fx", "1e-40"), "'fx' must be in [0.001, 1e6]");  // a denormal: infinite ray directions
  check_refused(with("fy", "1e7"), "'fy' must be in [0.001, 1e6]");
  check_refused(with("pose", "-1,0,0,0,0,1,0,0,0,0,1,0"), "reflection");
  check_refused(with("cx", "100000"), "10 frame sizes");
  check_refused(with("mode", "normals"), "'mode' must be color, depth or opacity");
  check_refused(with("format", "exr"), "'format' must be png or jpg");
  check_refused(with("client", "../../etc"), "'client' must be");
  check_refused(with("client", std::string(65, 'a')), "'client' must be");
  check_refused(with("seq", "-1"), "'seq' must be a whole number");
  check_refused(with("seq", "99999999999999999999"), "'seq' must be a whole number");
  check_refused(with("path", "/etc/passwd"), "unknown parameter 'path'");
  check_refused(with("fx", std::string(100, '1')), "'fx' is not a number");
}
