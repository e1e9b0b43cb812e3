// .npy header/data parsing (v1, v2, v3; every rejection path) and .npz archives written with libzip,
// stored and deflated, read from files and from memory, intact and corrupt.
#include <catch2/catch.hpp>
#include <cstring>

#include "data_test_util.h"
#include "nerfcl/data/npy.h"
#include "nerfcl/data/npz.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
using nerfcl::testing::TempDir;
namespace fs = std::filesystem;

namespace {
// A hand-written .npy with an arbitrary header text (padded like numpy), for malformed-header tests.
std::vector<std::uint8_t> npy_with_header(const std::string& dict, int major = 1, std::size_t data_bytes = 0) {
  std::vector<std::uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<std::uint8_t>(major), 0};
  const std::string text = dict + "\n";
  const std::size_t length = text.size();
  const int length_bytes = major == 1 ? 2 : 4;
  for (int i = 0; i < length_bytes; ++i) out.push_back(static_cast<std::uint8_t>((length >> (8 * i)) & 0xff));
  out.insert(out.end(), text.begin(), text.end());
  out.resize(out.size() + data_bytes, 0);
  return out;
}

NpyArray parse(const std::vector<std::uint8_t>& bytes) { return parse_npy(bytes.data(), bytes.size(), "test.npy"); }
}  // namespace

TEST_CASE("npy round-trips float32 and float64 arrays of any rank", "[data][npy]") {
  const std::vector<float> values = testing::random_8bit_image(4, 3, 2, 5).data;  // 24 values
  const NpyArray a = parse(make_npy({2, 3, 4}, values));
  CHECK(a.is_float32());
  CHECK(a.descr == "<f4");
  CHECK(a.shape == std::vector<std::size_t>{2, 3, 4});
  CHECK(a.shape_string() == "(2, 3, 4)");
  CHECK(npy_to_float(a, "a") == values);
  const std::vector<double> wide = {1.0 / 3.0, -2.5e300, 0.0, 7.0};
  const NpyArray b = parse(make_npy({4}, wide));
  CHECK(b.is_float64());
  CHECK(b.shape_string() == "(4,)");
  CHECK(npy_to_double(b, "b") == wide);
  const NpyArray scalar = parse(make_npy({}, std::vector<double>{138.88887889922103}));
  CHECK(scalar.shape.empty());
  CHECK(scalar.element_count() == 1);
  CHECK(scalar.shape_string() == "()");
  CHECK(npy_to_double(scalar, "focal")[0] == 138.88887889922103);
  CHECK(npy_to_float(scalar, "focal")[0] == 138.88887889922103f);
  // The data starts at a multiple of 64, as numpy writes it.
  CHECK(parse_npy_header(make_npy({3}, std::vector<float>{1, 2, 3}).data(), 200, "h").data_offset % 64 == 0);
}

TEST_CASE("npy reads format versions 2 and 3 and liberal header spellings", "[data][npy]") {
  const std::vector<std::uint8_t> data = {0, 0, 128, 63, 0, 0, 0, 64};  // float32 1, 2 little-endian
  for (int version : {1, 2, 3}) {
    const NpyArray a = parse(make_npy_raw("<f4", {2}, data, version));
    CHECK(npy_to_float(a, "v") == std::vector<float>{1.0f, 2.0f});
  }
  // Key order, double quotes, no trailing comma, Python 2 long suffix, '=' and '|' byte orders.
  auto bytes = npy_with_header("{\"shape\": (2L,), \"fortran_order\": False, \"descr\": \"=f4\"}", 1, 0);
  bytes.insert(bytes.end(), data.begin(), data.end());
  CHECK(npy_to_float(parse(bytes), "v") == std::vector<float>{1.0f, 2.0f});
  const NpyArray bytes_array = parse(make_npy_raw("|u1", {3}, {1, 2, 3}));
  CHECK(bytes_array.kind == 'u');
  CHECK(bytes_array.item_size == 1);
  CHECK(bytes_array.dtype_name() == "uint8");
  // Extra bytes after the data are ignored (np.save never writes them, but they do no harm).
  auto padded = make_npy(std::vector<std::size_t>{1}, std::vector<float>{5.0f});
  padded.push_back(0xAB);
  CHECK(npy_to_float(parse(padded), "p") == std::vector<float>{5.0f});
}

TEST_CASE("npy rejects malformed, unsupported and truncated input with specific messages", "[data][npy]") {
  const std::vector<std::uint8_t> good = make_npy({2, 2}, std::vector<float>{1, 2, 3, 4});
  CHECK_THROWS_WITH(parse({}), Catch::Contains("missing the \\x93NUMPY magic"));
  CHECK_THROWS_WITH(parse({'P', 'K', 3, 4, 0, 0, 0, 0, 0, 0, 0}), Catch::Contains("magic"));
  auto version = good;
  version[6] = 4;
  CHECK_THROWS_WITH(parse(version), Catch::Contains("unsupported .npy format version 4"));
  CHECK_THROWS_WITH(parse(std::vector<std::uint8_t>(good.begin(), good.begin() + 40)),
                    Catch::Contains("truncated .npy header"));
  CHECK_THROWS_WITH(parse(std::vector<std::uint8_t>(good.begin(), good.end() - 1)),
                    Catch::Contains("truncated .npy data") && Catch::Contains("needs 16 bytes, 15 present"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }", 1, 16)),
                    Catch::Contains("Fortran-order"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }", 1, 8)),
                    Catch::Contains("big-endian"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': [('x', '<f4')], 'fortran_order': False, 'shape': (2,), }")),
                    Catch::Contains("structured"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '|O', 'fortran_order': False, 'shape': (2,), }")),
                    Catch::Contains("unsupported .npy dtype '|O'"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<U8', 'fortran_order': False, 'shape': (2,), }")),
                    Catch::Contains("unsupported .npy dtype"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'shape': (2,), }")),
                    Catch::Contains("lacks one of 'descr', 'fortran_order', 'shape'"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), 'x': 1}")),
                    Catch::Contains("unexpected or repeated key 'x'"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2 3), }")),
                    Catch::Contains("malformed .npy header"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (-2,), }")),
                    Catch::Contains("non-negative integer"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'fortran_order': Maybe, 'shape': (2,), }")),
                    Catch::Contains("True or False"));
  CHECK_THROWS_WITH(parse(npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), } junk")),
                    Catch::Contains("text after the dictionary"));
  CHECK_THROWS_WITH(
      parse(npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296), }")),
      Catch::Contains("too large"));
  CHECK_THROWS_WITH(
      parse(npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999999999999999,), }")),
      Catch::Contains("overflows"));
  // Header length beyond the buffer.
  auto lying = good;
  lying[8] = 0xff, lying[9] = 0xff;
  CHECK_THROWS_WITH(parse(lying), Catch::Contains("truncated .npy header"));
  // A numeric dtype that is not float is parsed, then refused where floats are needed.
  const NpyArray ints = parse(make_npy_raw("<i4", {2}, {1, 0, 0, 0, 2, 0, 0, 0}));
  CHECK(ints.dtype_name() == "int32");
  CHECK_THROWS_WITH(npy_to_float(ints, "'poses'"),
                    Catch::Contains("'poses' has dtype int32") && Catch::Contains("float32 or float64 expected"));
  CHECK_THROWS_WITH(read_npy_file("/nonexistent/poses_bounds.npy"), Catch::Contains("does not exist"));
}

TEST_CASE("npz archives round-trip stored and deflated, from file and memory", "[data][npz]") {
  TempDir dir;
  const std::vector<float> images = testing::random_8bit_image(5, 4, 3, 21).data;
  const std::vector<double> focal = {138.88887889922103};
  for (bool deflate : {false, true}) {
    const std::string path = dir.str(deflate ? "deflated.npz" : "stored.npz");
    write_npz(path, {{"images", make_npy({1, 4, 5, 3}, images)}, {"focal", make_npy({}, focal)}}, deflate);
    CHECK_FALSE(fs::exists(path + ".tmp"));
    const NpzArchive archive = NpzArchive::open_file(path);
    CHECK(archive.contains("images"));
    CHECK(archive.contains("focal"));
    CHECK_FALSE(archive.contains("poses"));
    CHECK(npy_to_float(archive.array("images"), "images") == images);
    CHECK(npy_to_double(archive.array("focal"), "focal") == focal);
    const NpyHeader header = archive.header("images");
    CHECK(header.shape == std::vector<std::size_t>{1, 4, 5, 3});
    CHECK(header.descr == "<f4");
    CHECK_THROWS_WITH(archive.array("poses"), Catch::Contains("has no array 'poses'") && Catch::Contains("focal"));
    const std::vector<std::uint8_t> bytes = testing::read_bytes(path);
    const NpzArchive memory = NpzArchive::open_memory(bytes.data(), bytes.size(), "mem");
    CHECK(npy_to_float(memory.array("images"), "images") == images);
  }
  // The bundled Tiny NeRF file is a numpy.savez_compressed archive.
  const NpzArchive tiny = NpzArchive::open_file(testing::source_dir() + "/data/tiny_nerf/tiny_nerf_lego_derived.npz");
  CHECK(tiny.header("images").shape == std::vector<std::size_t>{106, 100, 100, 3});
  CHECK(tiny.header("focal").descr == "<f8");
}

TEST_CASE("npz rejects missing, corrupt and truncated archives", "[data][npz]") {
  TempDir dir;
  const std::string path = dir.str("a.npz");
  write_npz(path, {{"images", make_npy({64, 3}, std::vector<float>(192, 0.5f))}}, true);
  const std::vector<std::uint8_t> bytes = testing::read_bytes(path);
  CHECK_THROWS_WITH(NpzArchive::open_file(dir.str("missing.npz")), Catch::Contains("does not exist"));
  CHECK_THROWS_WITH(NpzArchive::open_file(dir.str()), Catch::Contains("is a folder"));
  CHECK_THROWS_WITH(NpzArchive::open_memory(nullptr, 0, "empty"), Catch::Contains("cannot open npz 'empty'"));
  const std::string garbage = "this is not a zip archive at all, just text";
  CHECK_THROWS_WITH(NpzArchive::open_memory(reinterpret_cast<const std::uint8_t*>(garbage.data()), garbage.size(), "g"),
                    Catch::Contains("not a ZIP archive"));
  // Cut off the central directory: libzip cannot find the archive's end.
  CHECK_THROWS_WITH(NpzArchive::open_memory(bytes.data(), bytes.size() / 2, "half"),
                    Catch::Contains("cannot open npz"));
  testing::write_bytes(dir.str("half.npz"), std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + bytes.size() / 2));
  CHECK_THROWS_WITH(NpzArchive::open_file(dir.str("half.npz")), Catch::Contains("cannot open npz"));
  // Damage the compressed member data (after the 30-byte local header + name): inflate or CRC fails.
  std::vector<std::uint8_t> damaged = bytes;
  for (std::size_t i = 45; i < 60 && i < damaged.size(); ++i) damaged[i] ^= 0x5A;
  bool threw = false;
  try {
    const NpzArchive archive = NpzArchive::open_memory(damaged.data(), damaged.size(), "damaged");
    archive.array("images");
  } catch (const Error& error) {
    threw = true;
    CHECK(std::string(error.what()).find("damaged") != std::string::npos);
  }
  CHECK(threw);
}
