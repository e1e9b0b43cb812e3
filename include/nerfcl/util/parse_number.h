// Numbers read from the whole of a text, strictly: "12" is 12; "2x", "", " 3", "+3", "0x10", "1e3" and
// values out of range are refused rather than read in part (atoi's "2x" is 2). Options, environment
// variables and list items that hold a number go through these.
#pragma once

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <string>

#include "nerfcl/util/error.h"

namespace nerfcl {

// A decimal integer: an optional '-' and digits, nothing else; nullopt when text is not one or leaves
// the range of long long.
inline std::optional<long long> parse_integer(const std::string& text) {
  const std::size_t digits_from = !text.empty() && text[0] == '-' ? 1 : 0;
  if (text.size() == digits_from) return std::nullopt;
  for (std::size_t i = digits_from; i < text.size(); ++i)
    if (text[i] < '0' || text[i] > '9') return std::nullopt;
  errno = 0;
  const long long value = std::strtoll(text.c_str(), nullptr, 10);
  if (errno == ERANGE) return std::nullopt;
  return value;
}

// A finite decimal number ("0.5", "-2", "1e-3"); nullopt for anything else, hexadecimal, inf and nan
// included, or for text with anything before or after the number.
inline std::optional<double> parse_real(const std::string& text) {
  if (text.empty() || !(text[0] == '-' || text[0] == '.' || (text[0] >= '0' && text[0] <= '9'))) return std::nullopt;
  if (text.find_first_of("xXpP") != std::string::npos) return std::nullopt;
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || errno == ERANGE || !std::isfinite(value)) return std::nullopt;
  return value;
}

// parse_integer within [min, max], else Error "<what>: '<text>' is not an integer in [min, max]".
inline long long parse_integer_in(const std::string& text, long long min, long long max, const std::string& what) {
  const std::optional<long long> value = parse_integer(text);
  if (!value || *value < min || *value > max)
    throw Error(what + ": '" + text + "' is not an integer in [" + std::to_string(min) + ", " + std::to_string(max) +
                "]");
  return *value;
}

}  // namespace nerfcl
