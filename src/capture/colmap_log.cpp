// COLMAP log reading (see colmap_log.h).
#include "nerfcl/capture/colmap_log.h"

#include <cstdlib>
#include <sstream>

namespace nerfcl {
namespace {

// The text after `key` on a line that starts (after spaces) with it, trimmed; false when it does not.
bool field_after(const std::string& line, const std::string& key, std::string* value) {
  const std::size_t start = line.find_first_not_of(' ');
  if (start == std::string::npos || line.compare(start, key.size(), key) != 0) return false;
  std::string rest = line.substr(start + key.size());
  const std::size_t first = rest.find_first_not_of(" \t");
  const std::size_t last = rest.find_last_not_of(" \t\r");
  *value = first == std::string::npos ? "" : rest.substr(first, last - first + 1);
  return true;
}

}  // namespace

std::vector<ExtractedImage> parse_extraction_log(const std::string& text) {
  std::vector<ExtractedImage> images;
  std::string normalised = text;
  for (char& c : normalised)
    if (c == '\r') c = '\n';
  std::istringstream stream(normalised);
  std::string line, value;
  bool in_block = false;
  while (std::getline(stream, line)) {
    if (field_after(line, "Processed file [", &value)) {
      images.emplace_back();
      in_block = true;
      continue;
    }
    if (!in_block) continue;
    ExtractedImage& image = images.back();
    if (field_after(line, "Name:", &value)) {
      image.name = value;
    } else if (field_after(line, "ERROR:", &value)) {
      image.error = value;
    } else if (field_after(line, "Features:", &value)) {
      char* end = nullptr;
      const long long count = std::strtoll(value.c_str(), &end, 10);
      if (end != value.c_str()) image.features = count;
    } else if (line.empty() || line[0] != ' ') {
      in_block = false;  // a block's lines are indented; anything else ends it
    }
  }
  return images;
}

double parse_elapsed_minutes(const std::string& text) {
  const std::string key = "Elapsed time: ";
  const std::size_t at = text.rfind(key);
  if (at == std::string::npos) return -1;
  const char* start = text.c_str() + at + key.size();
  char* end = nullptr;
  const double minutes = std::strtod(start, &end);
  return end == start ? -1 : minutes;
}

}  // namespace nerfcl
