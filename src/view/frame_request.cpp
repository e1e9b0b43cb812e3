// Parsing and validating a frame request's parameters.
#include "nerfcl/view/frame_request.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <set>
#include <vector>

namespace nerfcl {
namespace {
const std::set<std::string> kKnownParameters = {"pose", "width", "height", "fx",     "fy",  "cx",
                                                "cy",   "mode",  "format", "client", "seq", "t"};

// A finite float from the whole of text (strtod: no trailing characters, no empty text, no hex
// floats or infinities smuggled in as "inf"/"nan").
float parse_number(const std::string& text, const std::string& name) {
  if (text.empty() || text.size() > 40) throw BadRequest("parameter '" + name + "' is not a number");
  for (char c : text)
    if (!(std::isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '+' || c == '.' || c == 'e' || c == 'E'))
      throw BadRequest("parameter '" + name + "' is not a finite number: '" + text + "'");
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || errno == ERANGE || !std::isfinite(value) || std::fabs(value) > 3.0e38)
    throw BadRequest("parameter '" + name + "' is not a finite number: '" + text + "'");
  return static_cast<float>(value);
}

int parse_size(const std::string& text, const std::string& name) {
  const float value = parse_number(text, name);
  if (value != std::floor(value) || value < 1 || value > kMaxFrameSide)
    throw BadRequest("parameter '" + name + "' must be a whole number of pixels in [1, " +
                     std::to_string(kMaxFrameSide) + "], got '" + text + "'");
  return static_cast<int>(value);
}

std::vector<float> parse_list(const std::string& text, const std::string& name) {
  std::vector<float> values;
  std::size_t start = 0;
  while (start <= text.size() && values.size() <= 16) {
    const std::size_t comma = text.find(',', start);
    const std::size_t end = comma == std::string::npos ? text.size() : comma;
    values.push_back(parse_number(text.substr(start, end - start), name));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return values;
}

std::array<float, 16> parse_pose(const std::string& text) {
  const std::vector<float> values = parse_list(text, "pose");
  if (values.size() != 12 && values.size() != 16)
    throw BadRequest("parameter 'pose' needs 12 or 16 numbers (camera-to-world rows), got " +
                     std::to_string(values.size()));
  std::array<float, 16> pose = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
  for (std::size_t i = 0; i < values.size(); ++i) pose[i] = values[i];
  if (pose[12] != 0 || pose[13] != 0 || pose[14] != 0 || pose[15] != 1)
    throw BadRequest("parameter 'pose': the last row must be 0 0 0 1");
  // R^T R = I within 1e-3 per entry: the page sends rotations built from unit vectors in double and
  // printed with 9 significant digits (error ~1e-8), so only a pose that is not a rotation fails.
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      double sum = 0;
      for (int r = 0; r < 3; ++r) sum += double(pose[r * 4 + a]) * double(pose[r * 4 + b]);
      if (std::fabs(sum - (a == b ? 1.0 : 0.0)) > 1e-3)
        throw BadRequest("parameter 'pose': its 3x3 block is not a rotation (columns not orthonormal)");
    }
  // A rotation, not a reflection: det R = +1 (the columns are orthonormal, so det is +-1).
  const double det = double(pose[0]) * (double(pose[5]) * pose[10] - double(pose[6]) * pose[9]) -
                     double(pose[1]) * (double(pose[4]) * pose[10] - double(pose[6]) * pose[8]) +
                     double(pose[2]) * (double(pose[4]) * pose[9] - double(pose[5]) * pose[8]);
  if (det < 0) throw BadRequest("parameter 'pose': its 3x3 block is a reflection (determinant -1), not a rotation");
  if (std::fabs(pose[3]) > 1e6f || std::fabs(pose[7]) > 1e6f || std::fabs(pose[11]) > 1e6f)
    throw BadRequest("parameter 'pose': the camera is more than 1e6 units from the origin");
  return pose;
}

const std::string& required(const std::map<std::string, std::string>& parameters, const std::string& name) {
  const auto it = parameters.find(name);
  if (it == parameters.end()) throw BadRequest("parameter '" + name + "' is required");
  return it->second;
}
}  // namespace

const char* frame_mode_name(FrameMode mode) {
  switch (mode) {
    case FrameMode::Color:
      return "color";
    case FrameMode::Depth:
      return "depth";
    case FrameMode::Opacity:
      return "opacity";
  }
  return "?";
}

FrameRequest parse_frame_request(const std::map<std::string, std::string>& parameters) {
  for (const auto& [name, value] : parameters)
    if (!kKnownParameters.count(name)) throw BadRequest("unknown parameter '" + name.substr(0, 64) + "'");
  FrameRequest request;
  request.camera_to_world = parse_pose(required(parameters, "pose"));
  Intrinsics& k = request.intrinsics;
  k.width = parse_size(required(parameters, "width"), "width");
  k.height = parse_size(required(parameters, "height"), "height");
  k.fx = parse_number(required(parameters, "fx"), "fx");
  k.fy = parameters.count("fy") ? parse_number(parameters.at("fy"), "fy") : k.fx;
  for (const auto& [value, name] : {std::pair{k.fx, "fx"}, std::pair{k.fy, "fy"}})
    if (!(value >= 1e-3f && value <= 1e6f))
      throw BadRequest(std::string("parameter '") + name + "' must be in [0.001, 1e6] pixels");
  k.cx = parameters.count("cx") ? parse_number(parameters.at("cx"), "cx") : 0.5f * float(k.width);
  k.cy = parameters.count("cy") ? parse_number(parameters.at("cy"), "cy") : 0.5f * float(k.height);
  if (std::fabs(k.cx) > 10.0f * float(k.width) || std::fabs(k.cy) > 10.0f * float(k.height))
    throw BadRequest("parameters 'cx', 'cy' lie more than 10 frame sizes away from the frame");
  if (parameters.count("mode")) {
    const std::string& mode = parameters.at("mode");
    if (mode == "color")
      request.mode = FrameMode::Color;
    else if (mode == "depth")
      request.mode = FrameMode::Depth;
    else if (mode == "opacity")
      request.mode = FrameMode::Opacity;
    else
      throw BadRequest("parameter 'mode' must be color, depth or opacity");
  }
  if (parameters.count("format")) {
    request.format = parameters.at("format");
    if (request.format != "png" && request.format != "jpg") throw BadRequest("parameter 'format' must be png or jpg");
  }
  if (parameters.count("client")) {
    request.client = parameters.at("client");
    bool ok = !request.client.empty() && request.client.size() <= 64;
    for (char c : request.client) ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_');
    if (!ok) throw BadRequest("parameter 'client' must be 1 to 64 characters of [A-Za-z0-9_-]");
  }
  if (parameters.count("seq")) {
    const std::string& text = parameters.at("seq");
    bool digits = !text.empty() && text.size() <= 18;
    for (char c : text) digits = digits && std::isdigit(static_cast<unsigned char>(c));
    if (!digits) throw BadRequest("parameter 'seq' must be a whole number below 10^18");
    request.sequence = std::stoull(text);
  }
  return request;
}

}  // namespace nerfcl
