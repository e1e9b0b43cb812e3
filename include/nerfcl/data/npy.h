// NumPy .npy arrays from memory: header parsing (format v1, v2, v3; little-endian; C order only),
// conversion of float32/float64 data to float or double, and writing (for tests and exports).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace nerfcl {

// One parsed .npy array. `data` holds the raw little-endian element bytes in C order.
struct NpyArray {
  char kind = 0;                   // 'f' float, 'i' signed int, 'u' unsigned int, 'b' bool, ...
  int item_size = 0;               // bytes per element
  std::string descr;               // the header's dtype string, e.g. "<f4" (for messages)
  std::vector<std::size_t> shape;  // () for a scalar
  std::vector<std::uint8_t> data;

  std::size_t element_count() const;
  bool is_float32() const { return kind == 'f' && item_size == 4; }
  bool is_float64() const { return kind == 'f' && item_size == 8; }
  std::string shape_string() const;  // "(106, 100, 100, 3)"
  std::string dtype_name() const;    // "float32", "float64", "int64", ... or descr
};

// The header of an .npy buffer: everything but the data; data_offset is where the data begins.
struct NpyHeader {
  int major_version = 0;
  char kind = 0;
  int item_size = 0;
  std::string descr;
  std::vector<std::size_t> shape;
  std::size_t data_offset = 0;
};

// "(106, 100, 100, 3)", "(20,)", "()" as Python prints shapes.
std::string npy_shape_string(const std::vector<std::size_t>& shape);

// Parses the magic, version and header dictionary. Throws Error (prefixed with `source`) for a bad
// magic, an unknown version, a malformed dictionary, big-endian or Fortran-order data, or a shape whose
// byte size overflows. Does not look at the data.
NpyHeader parse_npy_header(const std::uint8_t* bytes, std::size_t size, const std::string& source = "npy");
// Parses a whole .npy buffer; throws Error when the data is shorter than the header's shape needs.
NpyArray parse_npy(const std::uint8_t* bytes, std::size_t size, const std::string& source = "npy");
NpyArray read_npy_file(const std::string& path);

// Element values of a float32 or float64 array; throws Error naming `what` for any other dtype.
std::vector<float> npy_to_float(const NpyArray& array, const std::string& what);
std::vector<double> npy_to_double(const NpyArray& array, const std::string& what);

// Serialises a float32 (item_size 4) or float64 (8) array as .npy v1.0 (v2.0 if the header needs it).
std::vector<std::uint8_t> make_npy(const std::vector<std::size_t>& shape, const std::vector<float>& values);
std::vector<std::uint8_t> make_npy(const std::vector<std::size_t>& shape, const std::vector<double>& values);
// Low-level: any descr (e.g. "<i4") with raw bytes; used by tests to build wrong-dtype files.
std::vector<std::uint8_t> make_npy_raw(const std::string& descr, const std::vector<std::size_t>& shape,
                                       const std::vector<std::uint8_t>& data, int major_version = 1);

}  // namespace nerfcl
