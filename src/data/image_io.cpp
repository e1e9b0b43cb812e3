// The only file that talks to OpenImageIO. Readers are picked by file extension only (no format
// guessing), PNG alpha is kept straight via "oiio:UnassociatedAlpha", and every failure becomes an
// Error that names the file.
#include "nerfcl/data/image_io.h"

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;

std::string lower_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

// OIIO keeps a per-thread global error for failed create(); fetch it so it does not leak into the next call.
std::string global_oiio_error() {
  std::string text = OIIO::geterror();
  return text.empty() ? "unknown OpenImageIO error" : text;
}

std::string input_error(OIIO::ImageInput& input) {
  std::string text = input.geterror();
  return text.empty() ? "unknown OpenImageIO error" : text;
}

// Opens `path` with the reader its extension names and straight alpha requested.
std::unique_ptr<OIIO::ImageInput> open_input(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error("image '" + path + "' does not exist");
  if (fs::is_directory(path, ec)) throw Error("image '" + path + "' is a folder");
  auto input = OIIO::ImageInput::create(path, /*do_open=*/false);
  if (!input) throw Error("cannot read image '" + path + "': unsupported format (" + global_oiio_error() + ")");
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);  // the Blender PNGs store straight alpha: do not premultiply
  OIIO::ImageSpec spec;
  if (!input->open(path, spec, config))
    throw Error("cannot read image '" + path + "': " + input_error(*input) + " (corrupt or truncated file?)");
  return input;
}

ImageHeader checked_header(const OIIO::ImageSpec& spec, const std::string& path) {
  if (spec.deep) throw Error("image '" + path + "' is a deep image, which is not supported");
  if (spec.width < 1 || spec.height < 1 || spec.depth > 1)
    throw Error("image '" + path + "' has an invalid size " + std::to_string(spec.width) + "x" +
                std::to_string(spec.height));
  if (static_cast<long long>(spec.width) * spec.height > kMaxImagePixels)
    throw Error("image '" + path + "' is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                ", larger than the accepted " + std::to_string(kMaxImagePixels) + " pixels");
  if (spec.nchannels < 1 || spec.nchannels > 4)
    throw Error("image '" + path + "' has " + std::to_string(spec.nchannels) + " channels; 1 to 4 are supported");
  return ImageHeader{spec.width, spec.height, spec.nchannels};
}

// Decodes the current subimage: 8-bit as value / 255, 16-bit as value / 65535 (exact, not OIIO's
// own conversion), anything else as float.
Image decode_current(OIIO::ImageInput& input, int subimage, const std::string& path) {
  const OIIO::ImageSpec& spec = input.spec();
  const ImageHeader header = checked_header(spec, path);
  Image image;
  image.width = header.width;
  image.height = header.height;
  image.channels = header.channels;
  const std::size_t count = static_cast<std::size_t>(header.width) * header.height * header.channels;
  image.data.resize(count);
  bool ok = false;
  if (spec.format == OIIO::TypeDesc::UINT8) {
    std::vector<std::uint8_t> raw(count);
    ok = input.read_image(subimage, 0, 0, header.channels, OIIO::TypeDesc::UINT8, raw.data());
    for (std::size_t i = 0; i < count && ok; ++i) image.data[i] = static_cast<float>(raw[i]) / 255.0f;
  } else if (spec.format == OIIO::TypeDesc::UINT16) {
    std::vector<std::uint16_t> raw(count);
    ok = input.read_image(subimage, 0, 0, header.channels, OIIO::TypeDesc::UINT16, raw.data());
    for (std::size_t i = 0; i < count && ok; ++i) image.data[i] = static_cast<float>(raw[i]) / 65535.0f;
  } else {
    ok = input.read_image(subimage, 0, 0, header.channels, OIIO::TypeDesc::FLOAT, image.data.data());
  }
  if (!ok) throw Error("cannot decode image '" + path + "': " + input_error(input) + " (corrupt or truncated file?)");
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

OIIO::ImageSpec output_spec(int width, int height, int channels, OIIO::TypeDesc format) {
  OIIO::ImageSpec spec(width, height, channels, format);
  spec.alpha_channel = (channels == 2 || channels == 4) ? channels - 1 : -1;
  spec.attribute("oiio:UnassociatedAlpha", 1);  // our data is straight alpha: do not un-premultiply on write
  return spec;
}

void finish_write(const std::string& temporary, const std::string& path) {
  std::error_code ec;
  fs::rename(temporary, path, ec);
  if (ec) {
    fs::remove(temporary, ec);
    throw Error("cannot rename '" + temporary + "' to '" + path + "': " + ec.message());
  }
}

[[noreturn]] void fail_write(OIIO::ImageOutput& output, const std::string& temporary, const std::string& path) {
  std::string text = output.geterror();
  std::error_code ec;
  fs::remove(temporary, ec);
  throw Error("cannot write image '" + path + "': " + (text.empty() ? "unknown OpenImageIO error" : text));
}

}  // namespace

Image read_image(const std::string& path) {
  auto input = open_input(path);
  Image image = decode_current(*input, 0, path);
  input->close();
  return image;
}

ImageHeader read_image_header(const std::string& path) {
  auto input = open_input(path);
  const ImageHeader header = checked_header(input->spec(), path);
  input->close();
  return header;
}

Image read_image_subimage(const std::string& path, int subimage) {
  auto input = open_input(path);
  if (subimage < 0 || !input->seek_subimage(subimage, 0)) {
    input->geterror();
    throw Error("image '" + path + "' has no subimage " + std::to_string(subimage));
  }
  Image image = decode_current(*input, subimage, path);
  input->close();
  return image;
}

ImageFileInfo read_image_file_info(const std::string& path) {
  auto input = open_input(path);
  ImageFileInfo info;
  const OIIO::ParamValue* fps = input->spec().find_attribute("FramesPerSecond");
  if (fps != nullptr) {
    if (fps->type() == OIIO::TypeRational) {
      const int* ratio = static_cast<const int*>(fps->data());
      info.frames_per_second = ratio[1] != 0 ? static_cast<float>(ratio[0]) / static_cast<float>(ratio[1]) : 0.0f;
    } else {
      info.frames_per_second = fps->get_float();
    }
  }
  while (input->seek_subimage(info.subimages, 0)) ++info.subimages;
  input->geterror();  // seeking past the last subimage records an error; it is expected
  input->close();
  return info;
}

void write_image(const std::string& path, const Image& image) {
  check_image(image, path);
  const std::string ext = lower_extension(path);
  if (ext != ".png" && ext != ".exr")
    throw Error("cannot write image '" + path + "': only .png and .exr are written (got '" + ext + "')");
  const std::string temporary = path + ".tmp";
  auto output = OIIO::ImageOutput::create(path);  // the format comes from the final name, not the .tmp
  if (!output) throw Error("cannot write image '" + path + "': " + global_oiio_error());
  const bool png = ext == ".png";
  const OIIO::ImageSpec spec =
      output_spec(image.width, image.height, image.channels, png ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT);
  const std::vector<std::uint8_t> bytes = png ? to_8bit(image.data, path) : std::vector<std::uint8_t>();
  if (!output->open(temporary, spec)) fail_write(*output, temporary, path);
  bool ok;
  if (png) {
    ok = output->write_image(OIIO::TypeDesc::UINT8, bytes.data());
  } else {
    ok = output->write_image(OIIO::TypeDesc::FLOAT, image.data.data());
  }
  if (!ok || !output->close()) fail_write(*output, temporary, path);
  finish_write(temporary, path);
}

std::string encode_image(const Image& image, const std::string& format, int jpeg_quality) {
  const std::string what = "an in-memory ." + format + " frame";
  check_image(image, what);
  require(format == "png" || format == "jpg", "cannot encode " + what + ": only png and jpg are encoded");
  require(jpeg_quality >= 1 && jpeg_quality <= 100, "JPEG quality must be in [1, 100]");
  OIIO::ImageSpec spec = output_spec(image.width, image.height, image.channels, OIIO::TypeDesc::UINT8);
  if (format == "jpg") spec.attribute("CompressionQuality", jpeg_quality);
  const std::vector<std::uint8_t> pixels = to_8bit(image.data, what);
  std::vector<unsigned char> buffer;
  OIIO::Filesystem::IOVecOutput proxy(buffer);  // the writer's bytes go to buffer, no file is opened
  auto output = OIIO::ImageOutput::create("frame." + format, &proxy);
  if (!output) throw Error("cannot encode " + what + ": " + global_oiio_error());
  if (!output->open("frame." + format, spec)) fail_write(*output, "", what);
  if (!output->write_image(OIIO::TypeDesc::UINT8, pixels.data()) || !output->close()) fail_write(*output, "", what);
  return std::string(buffer.begin(), buffer.end());
}

Image decode_image(const std::string& bytes, const std::string& what) {
  require(!bytes.empty(), "cannot decode " + what + ": no bytes");
  OIIO::Filesystem::IOMemReader proxy(const_cast<char*>(bytes.data()), bytes.size());
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);
  // The format is sniffed from the bytes: PNG and JPEG signatures.
  const bool png = bytes.size() > 4 && bytes.compare(1, 3, "PNG") == 0;
  const bool jpeg =
      bytes.size() > 2 && static_cast<unsigned char>(bytes[0]) == 0xFF && static_cast<unsigned char>(bytes[1]) == 0xD8;
  require(png || jpeg, "cannot decode " + what + ": neither PNG nor JPEG data");
  const std::string name = png ? "frame.png" : "frame.jpg";  // names the reader; no file is opened
  auto input = OIIO::ImageInput::create(name, /*do_open=*/false, &config, &proxy);
  if (!input || !input->set_ioproxy(&proxy)) throw Error("cannot decode " + what + ": " + global_oiio_error());
  OIIO::ImageSpec spec;
  if (!input->open(name, spec, config)) throw Error("cannot decode " + what + ": " + input_error(*input));
  Image image = decode_current(*input, 0, what);
  input->close();
  return image;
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
  const std::string temporary = path + ".tmp";
  auto output = OIIO::ImageOutput::create(path);
  if (!output) throw Error("cannot write GIF '" + path + "': " + global_oiio_error());
  // FramesPerSecond as a rational with millisecond resolution; the writer turns it into 1/100 s delays.
  const int ratio[2] = {static_cast<int>(std::lround(fps * 1000.0f)), 1000};
  std::vector<OIIO::ImageSpec> specs(frames.size(),
                                     output_spec(frames[0].width, frames[0].height, 3, OIIO::TypeDesc::UINT8));
  for (OIIO::ImageSpec& spec : specs) spec.attribute("FramesPerSecond", OIIO::TypeRational, ratio);
  if (!output->open(temporary, static_cast<int>(specs.size()), specs.data())) fail_write(*output, temporary, path);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (i > 0 && !output->open(temporary, specs[i], OIIO::ImageOutput::AppendSubimage))
      fail_write(*output, temporary, path);
    if (!output->write_image(OIIO::TypeDesc::UINT8, bytes[i].data())) fail_write(*output, temporary, path);
  }
  if (!output->close()) fail_write(*output, temporary, path);
  finish_write(temporary, path);
}

}  // namespace nerfcl
