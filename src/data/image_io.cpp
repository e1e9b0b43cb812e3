// Image files in and out: what every back-end shares (image_backend.h names the back-end's part). Sizes
// and channel counts are checked here, 8-bit levels become value / 255 and 16-bit value / 65535, writes
// clamp and round to 8 bits and refuse NaN. The back-end encodes a file in memory; it is written here to
// path + ".tmp.<pid>" with write(2) (a full disk or a file-size limit says errno's reason), flushed and
// renamed, so a file is whole under its name or absent.
#include "nerfcl/data/image_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>

#include "image_backend.h"
#include "nerfcl/util/error.h"

namespace nerfcl {

namespace image_backend {
ImageHeader checked_header(int width, int height, int channels, const std::string& what) {
  if (width < 1 || height < 1)
    throw Error("image '" + what + "' has an invalid size " + std::to_string(width) + "x" + std::to_string(height));
  if (static_cast<long long>(width) * height > kMaxImagePixels)
    throw Error("image '" + what + "' is " + std::to_string(width) + "x" + std::to_string(height) +
                ", larger than the accepted " + std::to_string(kMaxImagePixels) + " pixels");
  if (channels < 1 || channels > 4)
    throw Error("image '" + what + "' has " + std::to_string(channels) + " channels; 1 to 4 are supported");
  return ImageHeader{width, height, channels};
}
}  // namespace image_backend

namespace {

namespace fs = std::filesystem;

std::string lower_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

void check_readable(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error("image '" + path + "' does not exist");
  if (fs::is_directory(path, ec)) throw Error("image '" + path + "' is a folder");
}

// Stored samples as float: 8-bit as value / 255, 16-bit as value / 65535 (exact), float unchanged.
Image to_float(image_backend::StoredImage stored) {
  Image image;
  image.width = stored.header.width;
  image.height = stored.header.height;
  image.channels = stored.header.channels;
  if (!stored.u8.empty()) {
    image.data.resize(stored.u8.size());
    for (std::size_t i = 0; i < stored.u8.size(); ++i) image.data[i] = static_cast<float>(stored.u8[i]) / 255.0f;
  } else if (!stored.u16.empty()) {
    image.data.resize(stored.u16.size());
    for (std::size_t i = 0; i < stored.u16.size(); ++i) image.data[i] = static_cast<float>(stored.u16[i]) / 65535.0f;
  } else {
    image.data = std::move(stored.f32);
  }
  return image;
}

void check_image(const Image& image, const std::string& path) {
  if (image.width < 1 || image.height < 1 || image.channels < 1 || image.channels > 4)
    throw Error("cannot write image '" + path + "': invalid shape " + std::to_string(image.width) + "x" +
                std::to_string(image.height) + "x" + std::to_string(image.channels));
  const std::size_t expected = static_cast<std::size_t>(image.width) * image.height * image.channels;
  if (image.data.size() != expected)
    throw Error("cannot write image '" + path + "': holds " + std::to_string(image.data.size()) + " values, " +
                std::to_string(expected) + " expected for " + std::to_string(image.width) + "x" +
                std::to_string(image.height) + "x" + std::to_string(image.channels));
}

// [0, 1] float -> 8 bit: clamp, then round to nearest (v * 255 + 0.5). NaN has no sensible value.
std::vector<std::uint8_t> to_8bit(const std::vector<float>& data, const std::string& path) {
  std::vector<std::uint8_t> out(data.size());
  for (std::size_t i = 0; i < data.size(); ++i) {
    const float v = data[i];
    if (std::isnan(v)) throw Error("cannot write image '" + path + "': value " + std::to_string(i) + " is NaN");
    out[i] = static_cast<std::uint8_t>(std::floor(std::clamp(v, 0.0f, 1.0f) * 255.0f + 0.5f));
  }
  return out;
}

// Flushes a written file to the disk, so that the rename after it never exposes a torn file.
void sync_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  const bool ok = fd >= 0 && ::fsync(fd) == 0;
  const std::string reason = ok ? "" : std::strerror(errno);
  if (fd >= 0) ::close(fd);
  if (!ok) throw Error("cannot flush '" + path + "' to disk: " + reason);
}

// The temporary a write of path goes to, unique to this process.
std::string temporary_for(const std::string& path) { return path + ".tmp." + std::to_string(::getpid()); }

// Writes bytes to temporary with write(2), so that a full disk or a file-size limit reports errno's reason.
void write_bytes(const std::string& temporary, const std::string& path, const std::string& bytes) {
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error("cannot write image '" + path + "': " + std::strerror(errno));
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string reason = n < 0 ? std::strerror(errno) : "nothing written";
      ::close(fd);
      throw Error("cannot write image '" + path + "': " + reason);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::close(fd) != 0) throw Error("cannot write image '" + path + "': " + std::strerror(errno));
}

// Runs write (which fills temporary), flushes it, then renames it to path; on any failure temporary is removed.
template <class Write>
void write_then_rename(const std::string& temporary, const std::string& path, Write write) {
  std::error_code ec;
  try {
    write();
    sync_file(temporary);
  } catch (...) {
    fs::remove(temporary, ec);
    throw;
  }
  fs::rename(temporary, path, ec);
  if (ec) {
    fs::remove(temporary, ec);
    throw Error("cannot rename '" + temporary + "' to '" + path + "': " + ec.message());
  }
}

}  // namespace

Image read_image(const std::string& path) {
  check_readable(path);
  image_backend::StoredImage stored;
  if (!image_backend::read(path, 0, stored)) throw Error("image '" + path + "' holds no image");
  return to_float(std::move(stored));
}

ImageHeader read_image_header(const std::string& path) {
  check_readable(path);
  return image_backend::read_header(path);
}

Image read_image_subimage(const std::string& path, int subimage) {
  check_readable(path);
  image_backend::StoredImage stored;
  if (subimage < 0 || !image_backend::read(path, subimage, stored))
    throw Error("image '" + path + "' has no subimage " + std::to_string(subimage));
  return to_float(std::move(stored));
}

ImageFileInfo read_image_file_info(const std::string& path) {
  check_readable(path);
  return image_backend::file_info(path);
}

void write_image(const std::string& path, const Image& image) {
  check_image(image, path);
  const std::string ext = lower_extension(path);
  if (ext != ".png" && ext != ".exr")
    throw Error("cannot write image '" + path + "': only .png and .exr are written (got '" + ext + "')");
  const ImageHeader shape{image.width, image.height, image.channels};
  const bool png = ext == ".png";
  const std::string bytes =
      image_backend::encode_file(path, ext, shape, png ? to_8bit(image.data, path) : std::vector<std::uint8_t>(),
                                 png ? std::vector<float>() : image.data);
  const std::string temporary = temporary_for(path);
  write_then_rename(temporary, path, [&] { write_bytes(temporary, path, bytes); });
}

std::string encode_image(const Image& image, const std::string& format, int jpeg_quality) {
  const std::string what = "an in-memory ." + format + " frame";
  check_image(image, what);
  require(format == "png" || format == "jpg", "cannot encode " + what + ": only png and jpg are encoded");
  require(jpeg_quality >= 1 && jpeg_quality <= 100, "JPEG quality must be in [1, 100]");
  const std::vector<std::uint8_t> pixels = to_8bit(image.data, what);
  return image_backend::encode(ImageHeader{image.width, image.height, image.channels}, pixels, format, jpeg_quality,
                               what);
}

Image decode_image(const std::string& bytes, const std::string& what) {
  require(!bytes.empty(), "cannot decode " + what + ": no bytes");
  // The format is sniffed from the bytes: PNG and JPEG signatures.
  const bool png = bytes.size() > 4 && bytes.compare(1, 3, "PNG") == 0;
  const bool jpeg =
      bytes.size() > 2 && static_cast<unsigned char>(bytes[0]) == 0xFF && static_cast<unsigned char>(bytes[1]) == 0xD8;
  require(png || jpeg, "cannot decode " + what + ": neither PNG nor JPEG data");
  return to_float(image_backend::decode(bytes, png, what));
}

void write_animated_gif(const std::string& path, const std::vector<Image>& frames, float fps) {
  if (frames.empty()) throw Error("cannot write GIF '" + path + "': no frames");
  if (!(fps > 0.0f) || !std::isfinite(fps) || fps > 100.0f)
    throw Error("cannot write GIF '" + path + "': frames per second must be in (0, 100], got " + std::to_string(fps));
  for (std::size_t i = 0; i < frames.size(); ++i) {
    check_image(frames[i], path);
    if (frames[i].channels != 3)
      throw Error("cannot write GIF '" + path + "': frame " + std::to_string(i) + " has " +
                  std::to_string(frames[i].channels) + " channels; RGB frames are expected");
    if (frames[i].width != frames[0].width || frames[i].height != frames[0].height)
      throw Error("cannot write GIF '" + path + "': frame " + std::to_string(i) + " is " +
                  std::to_string(frames[i].width) + "x" + std::to_string(frames[i].height) + ", frame 0 is " +
                  std::to_string(frames[0].width) + "x" + std::to_string(frames[0].height));
  }
  std::vector<std::vector<std::uint8_t>> bytes;
  for (const Image& frame : frames) bytes.push_back(to_8bit(frame.data, path));
  const std::string encoded = image_backend::encode_gif(path, frames[0].width, frames[0].height, bytes, fps);
  const std::string temporary = temporary_for(path);
  write_then_rename(temporary, path, [&] { write_bytes(temporary, path, encoded); });
}

}  // namespace nerfcl
