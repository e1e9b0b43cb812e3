// The full build's image back-end, the only file that talks to OpenImageIO. Readers are picked by file
// extension only (no format guessing), PNG alpha is kept straight via "oiio:UnassociatedAlpha", and every
// failure becomes an Error that names the file.
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <cmath>
#include <memory>

#include "image_backend.h"
#include "nerfcl/util/error.h"

namespace nerfcl::image_backend {
namespace {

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
  auto input = OIIO::ImageInput::create(path, /*do_open=*/false);
  if (!input) throw Error("cannot read image '" + path + "': unsupported format (" + global_oiio_error() + ")");
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);  // the Blender PNGs store straight alpha: do not premultiply
  OIIO::ImageSpec spec;
  if (!input->open(path, spec, config))
    throw Error("cannot read image '" + path + "': " + input_error(*input) + " (corrupt or truncated file?)");
  return input;
}

ImageHeader spec_header(const OIIO::ImageSpec& spec, const std::string& path) {
  if (spec.deep) throw Error("image '" + path + "' is a deep image, which is not supported");
  if (spec.depth > 1)
    throw Error("image '" + path + "' has an invalid size " + std::to_string(spec.width) + "x" +
                std::to_string(spec.height));
  return checked_header(spec.width, spec.height, spec.nchannels, path);
}

// Reads the current subimage as stored: 8-bit and 16-bit samples as integers (image_io.cpp divides them
// exactly, not OIIO's own conversion), anything else as float.
StoredImage decode_current(OIIO::ImageInput& input, int subimage, const std::string& path) {
  const OIIO::ImageSpec& spec = input.spec();
  StoredImage stored;
  stored.header = spec_header(spec, path);
  const int channels = stored.header.channels;
  const std::size_t count = static_cast<std::size_t>(stored.header.width) * stored.header.height * channels;
  bool ok = false;
  if (spec.format == OIIO::TypeDesc::UINT8) {
    stored.u8.resize(count);
    ok = input.read_image(subimage, 0, 0, channels, OIIO::TypeDesc::UINT8, stored.u8.data());
  } else if (spec.format == OIIO::TypeDesc::UINT16) {
    stored.u16.resize(count);
    ok = input.read_image(subimage, 0, 0, channels, OIIO::TypeDesc::UINT16, stored.u16.data());
  } else {
    stored.f32.resize(count);
    ok = input.read_image(subimage, 0, 0, channels, OIIO::TypeDesc::FLOAT, stored.f32.data());
  }
  if (!ok) throw Error("cannot decode image '" + path + "': " + input_error(input) + " (corrupt or truncated file?)");
  return stored;
}

OIIO::ImageSpec output_spec(int width, int height, int channels, OIIO::TypeDesc format) {
  OIIO::ImageSpec spec(width, height, channels, format);
  spec.alpha_channel = (channels == 2 || channels == 4) ? channels - 1 : -1;
  spec.attribute("oiio:UnassociatedAlpha", 1);  // our data is straight alpha: do not un-premultiply on write
  return spec;
}

[[noreturn]] void fail_write(OIIO::ImageOutput& output, const std::string& path) {
  std::string text = output.geterror();
  throw Error("cannot write image '" + path + "': " + (text.empty() ? "unknown OpenImageIO error" : text));
}

}  // namespace

const char* name() { return "OpenImageIO"; }

ImageHeader read_header(const std::string& path) {
  auto input = open_input(path);
  const ImageHeader header = spec_header(input->spec(), path);
  input->close();
  return header;
}

bool read(const std::string& path, int subimage, StoredImage& out) {
  auto input = open_input(path);
  if (subimage > 0 && !input->seek_subimage(subimage, 0)) {
    input->geterror();  // seeking past the last subimage records an error; the caller reports it
    return false;
  }
  out = decode_current(*input, subimage, path);
  input->close();
  return true;
}

ImageFileInfo file_info(const std::string& path) {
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

StoredImage decode(const std::string& bytes, bool png, const std::string& what) {
  OIIO::Filesystem::IOMemReader proxy(const_cast<char*>(bytes.data()), bytes.size());
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);
  const std::string file_name = png ? "frame.png" : "frame.jpg";  // names the reader; no file is opened
  auto input = OIIO::ImageInput::create(file_name, /*do_open=*/false, &config, &proxy);
  if (!input || !input->set_ioproxy(&proxy)) throw Error("cannot decode " + what + ": " + global_oiio_error());
  OIIO::ImageSpec spec;
  if (!input->open(file_name, spec, config)) throw Error("cannot decode " + what + ": " + input_error(*input));
  StoredImage stored = decode_current(*input, 0, what);
  input->close();
  return stored;
}

std::string encode_file(const std::string& path, const std::string& ext, const ImageHeader& shape,
                        const std::vector<std::uint8_t>& u8, const std::vector<float>& f32) {
  const bool png = ext == ".png";
  const OIIO::ImageSpec spec =
      output_spec(shape.width, shape.height, shape.channels, png ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT);
  std::vector<unsigned char> buffer;
  OIIO::Filesystem::IOVecOutput proxy(buffer);  // the writer's bytes go to buffer; image_io.cpp writes the file
  auto output = OIIO::ImageOutput::create(path, &proxy);  // the format from path's extension
  if (!output) throw Error("cannot write image '" + path + "': " + global_oiio_error());
  if (!output->open(path, spec)) fail_write(*output, path);
  const bool ok = png ? output->write_image(OIIO::TypeDesc::UINT8, u8.data())
                      : output->write_image(OIIO::TypeDesc::FLOAT, f32.data());
  if (!ok || !output->close()) fail_write(*output, path);
  return std::string(buffer.begin(), buffer.end());
}

std::string encode(const ImageHeader& shape, const std::vector<std::uint8_t>& u8, const std::string& format,
                   int jpeg_quality, const std::string& what) {
  OIIO::ImageSpec spec = output_spec(shape.width, shape.height, shape.channels, OIIO::TypeDesc::UINT8);
  if (format == "jpg") spec.attribute("CompressionQuality", jpeg_quality);
  std::vector<unsigned char> buffer;
  OIIO::Filesystem::IOVecOutput proxy(buffer);  // the writer's bytes go to buffer, no file is opened
  auto output = OIIO::ImageOutput::create("frame." + format, &proxy);
  if (!output) throw Error("cannot encode " + what + ": " + global_oiio_error());
  if (!output->open("frame." + format, spec)) fail_write(*output, what);
  if (!output->write_image(OIIO::TypeDesc::UINT8, u8.data()) || !output->close()) fail_write(*output, what);
  return std::string(buffer.begin(), buffer.end());
}

std::string encode_gif(const std::string& path, int width, int height,
                       const std::vector<std::vector<std::uint8_t>>& frames, float fps) {
  std::vector<unsigned char> buffer;
  OIIO::Filesystem::IOVecOutput proxy(buffer);
  auto output = OIIO::ImageOutput::create(path, &proxy);
  if (!output) throw Error("cannot write GIF '" + path + "': " + global_oiio_error());
  // FramesPerSecond as a rational with millisecond resolution; the writer turns it into 1/100 s delays.
  const int ratio[2] = {static_cast<int>(std::lround(fps * 1000.0f)), 1000};
  std::vector<OIIO::ImageSpec> specs(frames.size(), output_spec(width, height, 3, OIIO::TypeDesc::UINT8));
  for (OIIO::ImageSpec& spec : specs) spec.attribute("FramesPerSecond", OIIO::TypeRational, ratio);
  if (!output->open(path, static_cast<int>(specs.size()), specs.data())) fail_write(*output, path);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (i > 0 && !output->open(path, specs[i], OIIO::ImageOutput::AppendSubimage)) fail_write(*output, path);
    if (!output->write_image(OIIO::TypeDesc::UINT8, frames[i].data())) fail_write(*output, path);
  }
  if (!output->close()) fail_write(*output, path);
  return std::string(buffer.begin(), buffer.end());
}

}  // namespace nerfcl::image_backend
