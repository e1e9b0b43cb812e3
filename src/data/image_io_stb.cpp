// The lean build's image back-end: Debian's header-only stb_image / stb_image_write, compiled into this
// file alone (static functions, PNG and JPEG decoders only). PNG (8 and 16 bit) and JPEG are read, PNG is
// written, PNG and JPEG frames are encoded; EXR, TIFF and GIF are refused with a pointer to the full build.
// Readers are picked by the file extension and the file must carry that format's signature. stb keeps
// alpha straight (it never premultiplies unless asked). A PNG's tRNS colour key outside a palette is ignored
// (the image keeps its stored channel count).
#include <cctype>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "image_backend.h"
#include "nerfcl/util/build_variant.h"
#include "nerfcl/util/error.h"

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#define STBI_ONLY_JPEG
#define STBI_NO_STDIO  // files are read here, into memory
#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STBI_WRITE_NO_STDIO
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <stb/stb_image.h>
#include <stb/stb_image_write.h>
#pragma GCC diagnostic pop

namespace nerfcl::image_backend {
namespace {

namespace fs = std::filesystem;

enum class Format { Png, Jpeg };

std::string lower_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

// The reader a file's extension names; formats only the full build reads are refused as such.
Format format_of(const std::string& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".png") return Format::Png;
  if (ext == ".jpg" || ext == ".jpeg") return Format::Jpeg;
  if (ext == ".exr" || ext == ".tif" || ext == ".tiff" || ext == ".gif")
    throw Error("cannot read image '" + path + "': " + ext.substr(1) + " files are read by " + kFullBuild +
                "; this lean build reads PNG and JPEG");
  throw Error("cannot read image '" + path + "': unsupported format (this lean build reads PNG and JPEG)");
}

bool has_signature(const std::string& bytes, Format format) {
  static const char kPng[] = "\x89PNG\r\n\x1a\n";
  if (format == Format::Png) return bytes.size() >= 8 && bytes.compare(0, 8, kPng, 8) == 0;
  return bytes.size() >= 2 && static_cast<unsigned char>(bytes[0]) == 0xFF &&
         static_cast<unsigned char>(bytes[1]) == 0xD8;
}

std::string read_bytes(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  if (!file && !file.eof()) throw Error("cannot read image '" + path + "': the file cannot be read");
  return bytes;
}

const stbi_uc* data_of(const std::string& bytes) { return reinterpret_cast<const stbi_uc*>(bytes.data()); }

// The header of bytes (a whole file in format), checked; what names the source.
ImageHeader parse_header(const std::string& bytes, Format format, const std::string& what, const std::string& prefix) {
  if (!has_signature(bytes, format))
    throw Error(prefix + ": not a " + (format == Format::Png ? "PNG" : "JPEG") + " file (corrupt or truncated file?)");
  int width = 0, height = 0, channels = 0;
  if (!stbi_info_from_memory(data_of(bytes), static_cast<int>(bytes.size()), &width, &height, &channels))
    throw Error(prefix + ": " + stbi_failure_reason() + " (corrupt or truncated file?)");
  return checked_header(width, height, channels, what);
}

// Decodes bytes into samples as stored: 16-bit PNGs as 16 bit, everything else as 8 bit.
StoredImage decode_bytes(const std::string& bytes, Format format, const std::string& what, const std::string& prefix) {
  if (bytes.size() > static_cast<std::size_t>(INT32_MAX)) throw Error(prefix + ": the file is too large");
  StoredImage stored;
  stored.header = parse_header(bytes, format, what, prefix);
  const int channels = stored.header.channels;
  const std::size_t count = static_cast<std::size_t>(stored.header.width) * stored.header.height * channels;
  const int size = static_cast<int>(bytes.size());
  int width = 0, height = 0, in_file = 0;
  if (format == Format::Png && stbi_is_16_bit_from_memory(data_of(bytes), size)) {
    stbi_us* pixels = stbi_load_16_from_memory(data_of(bytes), size, &width, &height, &in_file, channels);
    if (!pixels) throw Error(prefix + ": " + stbi_failure_reason() + " (corrupt or truncated file?)");
    stored.u16.assign(pixels, pixels + count);
    stbi_image_free(pixels);
  } else {
    stbi_uc* pixels = stbi_load_from_memory(data_of(bytes), size, &width, &height, &in_file, channels);
    if (!pixels) throw Error(prefix + ": " + stbi_failure_reason() + " (corrupt or truncated file?)");
    stored.u8.assign(pixels, pixels + count);
    stbi_image_free(pixels);
  }
  if (width != stored.header.width || height != stored.header.height)
    throw Error(prefix + ": the header and the decoded size differ (corrupt file?)");
  return stored;
}

// stb's writers hand their output to a callback in pieces: gather them into a string.
void append_bytes(void* context, void* data, int size) {
  static_cast<std::string*>(context)->append(static_cast<const char*>(data), static_cast<std::size_t>(size));
}

}  // namespace

const char* name() { return "stb"; }

ImageHeader read_header(const std::string& path) {
  const Format format = format_of(path);
  return parse_header(read_bytes(path), format, path, "cannot read image '" + path + "'");
}

bool read(const std::string& path, int subimage, StoredImage& out) {
  const Format format = format_of(path);
  const std::string bytes = read_bytes(path);
  if (subimage > 0) {  // PNG and JPEG files hold one image
    parse_header(bytes, format, path, "cannot read image '" + path + "'");
    return false;
  }
  out = decode_bytes(bytes, format, path, "cannot read image '" + path + "'");
  return true;
}

ImageFileInfo file_info(const std::string& path) {
  read_header(path);  // a readable PNG or JPEG: one image, no frame rate
  return ImageFileInfo{1, 0.0f};
}

StoredImage decode(const std::string& bytes, bool png, const std::string& what) {
  return decode_bytes(bytes, png ? Format::Png : Format::Jpeg, what, "cannot decode " + what);
}

std::string encode_file(const std::string& path, const std::string& ext, const ImageHeader& shape,
                        const std::vector<std::uint8_t>& u8, const std::vector<float>&) {
  if (ext != ".png")
    throw Error("cannot write image '" + path + "': " + ext.substr(1) + " files are written by " + kFullBuild +
                "; this lean build writes PNG");
  return encode(shape, u8, "png", 100, "image '" + path + "'");
}

std::string encode(const ImageHeader& shape, const std::vector<std::uint8_t>& u8, const std::string& format,
                   int jpeg_quality, const std::string& what) {
  std::string bytes;
  const int ok = format == "png" ? stbi_write_png_to_func(append_bytes, &bytes, shape.width, shape.height,
                                                          shape.channels, u8.data(), shape.width * shape.channels)
                                 : stbi_write_jpg_to_func(append_bytes, &bytes, shape.width, shape.height,
                                                          shape.channels, u8.data(), jpeg_quality);
  if (!ok || bytes.empty()) throw Error("cannot encode " + what + " as " + format + " (stb)");
  return bytes;
}

std::string encode_gif(const std::string& path, int, int, const std::vector<std::vector<std::uint8_t>>&, float) {
  throw Error("cannot write GIF '" + path + "': animated GIFs are written by " + std::string(kFullBuild) +
              "; this lean build writes PNG frames");
}

}  // namespace nerfcl::image_backend
