// .npy parsing from memory and writing. The header is a Python dict literal such as
// {'descr': '<f4', 'fortran_order': False, 'shape': (106, 100, 100, 3), }; we parse exactly that
// grammar (strings, True/False, tuples of non-negative integers) and nothing more.
#include "nerfcl/data/npy.h"

#include <cctype>
#include <cstring>
#include <limits>

#include "loader_common.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

constexpr std::uint8_t kMagic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
constexpr std::size_t kMaxHeaderLength = 1 << 20;  // numpy itself refuses headers over 10000 bytes by default
constexpr std::size_t kMaxDimensions = 32;         // numpy's NPY_MAXDIMS

// A cursor over the header text; every failure names the position.
class DictParser {
 public:
  DictParser(const std::string& text, const std::string& source) : text_(text), source_(source) {}

  void skip_space() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  bool peek(char c) {
    skip_space();
    return pos_ < text_.size() && text_[pos_] == c;
  }
  void expect(char c) {
    if (!peek(c)) fail(std::string("expected '") + c + "'");
    ++pos_;
  }
  std::string string_literal() {
    skip_space();
    if (pos_ >= text_.size() || (text_[pos_] != '\'' && text_[pos_] != '"')) fail("expected a quoted string");
    const char quote = text_[pos_++];
    std::string value;
    while (pos_ < text_.size() && text_[pos_] != quote) {
      if (text_[pos_] == '\\') fail("escape sequences are not supported");
      value += text_[pos_++];
    }
    if (pos_ >= text_.size()) fail("unterminated string");
    ++pos_;
    return value;
  }
  bool boolean_literal() {
    skip_space();
    if (text_.compare(pos_, 4, "True") == 0) {
      pos_ += 4;
      return true;
    }
    if (text_.compare(pos_, 5, "False") == 0) {
      pos_ += 5;
      return false;
    }
    fail("expected True or False");
    return false;
  }
  std::vector<std::size_t> shape_tuple() {
    expect('(');
    std::vector<std::size_t> shape;
    while (!peek(')')) {
      skip_space();
      if (pos_ >= text_.size() || !std::isdigit(static_cast<unsigned char>(text_[pos_])))
        fail("expected a non-negative integer in the shape");
      std::size_t value = 0;
      while (pos_ < text_.size() && std::isdigit(static_cast<unsigned char>(text_[pos_]))) {
        const std::size_t digit = static_cast<std::size_t>(text_[pos_] - '0');
        if (value > (std::numeric_limits<std::size_t>::max() - digit) / 10) fail("shape dimension overflows");
        value = value * 10 + digit;
        ++pos_;
      }
      if (pos_ < text_.size() && text_[pos_] == 'L') ++pos_;  // Python 2 long suffix
      shape.push_back(value);
      if (shape.size() > kMaxDimensions) fail("more than 32 dimensions");
      if (peek(',')) {
        ++pos_;
      } else if (!peek(')')) {
        fail("expected ',' or ')' in the shape");
      }
    }
    ++pos_;
    return shape;
  }
  bool at_end() {
    skip_space();
    return pos_ >= text_.size();
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw Error(source_ + ": malformed .npy header (" + what + " at offset " + std::to_string(pos_) + " of '" +
                text_.substr(0, 120) + "')");
  }

 private:
  const std::string& text_;
  const std::string& source_;
  std::size_t pos_ = 0;
};

void parse_descr(const std::string& descr, const std::string& source, NpyHeader& header) {
  std::size_t pos = 0;
  char order = '|';
  if (!descr.empty() && std::strchr("<>|=", descr[0]) != nullptr) order = descr[pos++];
  if (pos >= descr.size() || std::strchr("fiubc", descr[pos]) == nullptr)
    throw Error(source + ": unsupported .npy dtype '" + descr + "' (only numeric dtypes are read)");
  header.kind = descr[pos++];
  if (pos >= descr.size() || descr.size() - pos > 2) throw Error(source + ": unsupported .npy dtype '" + descr + "'");
  int size = 0;
  for (; pos < descr.size(); ++pos) {
    if (!std::isdigit(static_cast<unsigned char>(descr[pos])))
      throw Error(source + ": unsupported .npy dtype '" + descr + "'");
    size = size * 10 + (descr[pos] - '0');
  }
  if (size < 1 || size > 16) throw Error(source + ": unsupported .npy item size in dtype '" + descr + "'");
  if (order == '>' && size > 1)
    throw Error(source + ": big-endian .npy data ('" + descr + "') is not supported; save it little-endian");
  header.item_size = size;
  header.descr = descr;
}

std::uint64_t read_le(const std::uint8_t* p, int bytes) {
  std::uint64_t value = 0;
  for (int i = bytes - 1; i >= 0; --i) value = (value << 8) | p[i];
  return value;
}

// Byte size of shape * item_size; throws when it overflows size_t.
std::size_t byte_size(const std::vector<std::size_t>& shape, int item_size, const std::string& source) {
  std::size_t total = static_cast<std::size_t>(item_size);
  for (std::size_t dim : shape) {
    if (dim != 0 && total > std::numeric_limits<std::size_t>::max() / dim)
      throw Error(source + ": .npy shape is too large (byte size overflows)");
    total *= dim;
  }
  return total;
}

std::string shape_text(const std::vector<std::size_t>& shape) {
  std::string text = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) text += ", ";
    text += std::to_string(shape[i]);
  }
  if (shape.size() == 1) text += ",";
  return text + ")";
}

}  // namespace

std::size_t NpyArray::element_count() const {
  std::size_t count = 1;
  for (std::size_t dim : shape) count *= dim;
  return count;
}

std::string NpyArray::shape_string() const { return shape_text(shape); }

std::string npy_shape_string(const std::vector<std::size_t>& shape) { return shape_text(shape); }

std::string NpyArray::dtype_name() const {
  if (kind == 'f') return "float" + std::to_string(item_size * 8);
  if (kind == 'i') return "int" + std::to_string(item_size * 8);
  if (kind == 'u') return "uint" + std::to_string(item_size * 8);
  if (kind == 'b') return "bool";
  if (kind == 'c') return "complex" + std::to_string(item_size * 8);
  return descr;
}

NpyHeader parse_npy_header(const std::uint8_t* bytes, std::size_t size, const std::string& source) {
  if (size < 10 || std::memcmp(bytes, kMagic, sizeof(kMagic)) != 0)
    throw Error(source + ": not a .npy array (missing the \\x93NUMPY magic)");
  NpyHeader header;
  header.major_version = bytes[6];
  std::size_t length_bytes = 0;
  if (header.major_version == 1) {
    length_bytes = 2;
  } else if (header.major_version == 2 || header.major_version == 3) {
    length_bytes = 4;
  } else {
    throw Error(source + ": unsupported .npy format version " + std::to_string(header.major_version) + "." +
                std::to_string(bytes[7]) + " (1, 2 and 3 are read)");
  }
  if (size < 8 + length_bytes) throw Error(source + ": truncated .npy header");
  const std::size_t header_length = static_cast<std::size_t>(read_le(bytes + 8, static_cast<int>(length_bytes)));
  if (header_length > kMaxHeaderLength) throw Error(source + ": .npy header length is implausible");
  const std::size_t text_begin = 8 + length_bytes;
  if (header_length > size - text_begin)
    throw Error(source + ": truncated .npy header (needs " + std::to_string(header_length) + " bytes, " +
                std::to_string(size - text_begin) + " present)");
  const std::string text(reinterpret_cast<const char*>(bytes + text_begin), header_length);
  header.data_offset = text_begin + header_length;

  DictParser parser(text, source);
  bool have_descr = false, have_order = false, have_shape = false, fortran = false;
  parser.expect('{');
  while (!parser.peek('}')) {
    const std::string key = parser.string_literal();
    parser.expect(':');
    if (key == "descr" && !have_descr) {
      if (parser.peek('[')) throw Error(source + ": structured .npy dtypes are not supported");
      parse_descr(parser.string_literal(), source, header);
      have_descr = true;
    } else if (key == "fortran_order" && !have_order) {
      fortran = parser.boolean_literal();
      have_order = true;
    } else if (key == "shape" && !have_shape) {
      header.shape = parser.shape_tuple();
      have_shape = true;
    } else {
      parser.fail("unexpected or repeated key '" + key + "'");
    }
    if (parser.peek(',')) {
      parser.expect(',');
    } else if (!parser.peek('}')) {
      parser.fail("expected ',' or '}'");
    }
  }
  parser.expect('}');
  if (!parser.at_end()) parser.fail("text after the dictionary");
  if (!have_descr || !have_order || !have_shape)
    throw Error(source + ": .npy header lacks one of 'descr', 'fortran_order', 'shape'");
  if (fortran) throw Error(source + ": Fortran-order .npy arrays are not supported (save with C order)");
  byte_size(header.shape, header.item_size, source);  // overflow check
  return header;
}

NpyArray parse_npy(const std::uint8_t* bytes, std::size_t size, const std::string& source) {
  const NpyHeader header = parse_npy_header(bytes, size, source);
  const std::size_t needed = byte_size(header.shape, header.item_size, source);
  const std::size_t available = size - header.data_offset;
  if (available < needed)
    throw Error(source + ": truncated .npy data (shape " + shape_text(header.shape) + " of '" + header.descr +
                "' needs " + std::to_string(needed) + " bytes, " + std::to_string(available) + " present)");
  NpyArray array;
  array.kind = header.kind;
  array.item_size = header.item_size;
  array.descr = header.descr;
  array.shape = header.shape;
  array.data.assign(bytes + header.data_offset, bytes + header.data_offset + needed);
  return array;
}

NpyArray read_npy_file(const std::string& path) {
  const std::vector<std::uint8_t> bytes = detail::read_file_bytes(path, ".npy file");
  return parse_npy(bytes.data(), bytes.size(), path);
}

std::vector<double> npy_to_double(const NpyArray& array, const std::string& what) {
  if (!array.is_float32() && !array.is_float64())
    throw Error(what + " has dtype " + array.dtype_name() + " ('" + array.descr + "'); float32 or float64 expected");
  const std::size_t count = array.element_count();
  std::vector<double> values(count);
  for (std::size_t i = 0; i < count; ++i) {
    if (array.item_size == 4) {
      const auto bits = static_cast<std::uint32_t>(read_le(array.data.data() + 4 * i, 4));
      float value;
      std::memcpy(&value, &bits, 4);
      values[i] = value;
    } else {
      const std::uint64_t bits = read_le(array.data.data() + 8 * i, 8);
      std::memcpy(&values[i], &bits, 8);
    }
  }
  return values;
}

std::vector<float> npy_to_float(const NpyArray& array, const std::string& what) {
  if (array.is_float32()) {
    const std::size_t count = array.element_count();
    std::vector<float> values(count);
    for (std::size_t i = 0; i < count; ++i) {
      const auto bits = static_cast<std::uint32_t>(read_le(array.data.data() + 4 * i, 4));
      std::memcpy(&values[i], &bits, 4);
    }
    return values;
  }
  const std::vector<double> wide = npy_to_double(array, what);
  return std::vector<float>(wide.begin(), wide.end());
}

std::vector<std::uint8_t> make_npy_raw(const std::string& descr, const std::vector<std::size_t>& shape,
                                       const std::vector<std::uint8_t>& data, int major_version) {
  std::string dict = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape_text(shape) + ", }";
  const std::size_t prefix = major_version == 1 ? 10 : 12;
  // Pad with spaces so the data starts at a multiple of 64, then a newline (as numpy does).
  std::size_t total = prefix + dict.size() + 1;
  dict.append((64 - total % 64) % 64, ' ');
  dict += '\n';
  if (major_version == 1 && dict.size() > 0xffff) return make_npy_raw(descr, shape, data, 2);
  std::vector<std::uint8_t> out(kMagic, kMagic + 6);
  out.push_back(static_cast<std::uint8_t>(major_version));
  out.push_back(0);
  const std::size_t length = dict.size();
  for (std::size_t i = 0; i < prefix - 8; ++i) out.push_back(static_cast<std::uint8_t>((length >> (8 * i)) & 0xff));
  out.insert(out.end(), dict.begin(), dict.end());
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

namespace {
template <typename T>
std::vector<std::uint8_t> make_npy_typed(const std::string& descr, const std::vector<std::size_t>& shape,
                                         const std::vector<T>& values) {
  std::size_t count = 1;
  for (std::size_t dim : shape) count *= dim;
  require(count == values.size(),
          "make_npy: shape " + shape_text(shape) + " does not match " + std::to_string(values.size()) + " values");
  std::vector<std::uint8_t> data(values.size() * sizeof(T));
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &values[i], sizeof(T));
    for (std::size_t b = 0; b < sizeof(T); ++b) data[i * sizeof(T) + b] = static_cast<std::uint8_t>(bits >> (8 * b));
  }
  return make_npy_raw(descr, shape, data, 1);
}
}  // namespace

std::vector<std::uint8_t> make_npy(const std::vector<std::size_t>& shape, const std::vector<float>& values) {
  return make_npy_typed("<f4", shape, values);
}
std::vector<std::uint8_t> make_npy(const std::vector<std::size_t>& shape, const std::vector<double>& values) {
  return make_npy_typed("<f8", shape, values);
}

}  // namespace nerfcl
