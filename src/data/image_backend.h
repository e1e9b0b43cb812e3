// What src/data/image_io.cpp asks of its image back-end: OpenImageIO in the full build (image_io_oiio.cpp),
// Debian's header-only stb in the lean build (image_io_stb.cpp). A back-end only decodes and encodes samples
// as files store them; image_io.cpp owns everything both share: path and size checks, value / 255 and
// value / 65535, clamping and rounding to 8 bits, NaN refusal, argument checks, temporary file and rename.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "nerfcl/data/image_io.h"

namespace nerfcl::image_backend {

// Samples as stored, interleaved, row 0 = top: exactly one of u8, u16, f32 holds
// width * height * channels values.
struct StoredImage {
  ImageHeader header;
  std::vector<std::uint8_t> u8;
  std::vector<std::uint16_t> u16;
  std::vector<float> f32;
};

// Defined in image_io.cpp, called by a back-end before it allocates pixels: the header, or Error when it is
// not one image_io accepts (at least 1x1, at most kMaxImagePixels pixels, 1 to 4 channels); what names the
// source in the message.
ImageHeader checked_header(int width, int height, int channels, const std::string& what);

// The back-end's name for messages ("OpenImageIO", "stb").
const char* name();

// path is an existing regular file (image_io.cpp checked). Readers are chosen by the extension alone; a
// corrupt, truncated or unsupported file is an Error naming path.
ImageHeader read_header(const std::string& path);
// Decodes subimage (>= 0) into out; false when the file has no such subimage.
bool read(const std::string& path, int subimage, StoredImage& out);
ImageFileInfo file_info(const std::string& path);
// bytes hold a PNG (png true) or a JPEG file; what names them in errors.
StoredImage decode(const std::string& bytes, bool png, const std::string& what);

// The bytes of a file of the given shape in the format path's extension ext names: 8-bit samples (.png)
// or float samples (.exr); Error naming path when this back-end cannot write it. image_io.cpp writes them.
std::string encode_file(const std::string& path, const std::string& ext, const ImageHeader& shape,
                        const std::vector<std::uint8_t>& u8, const std::vector<float>& f32);
// The bytes of a "png" or "jpg" file of 8-bit samples (jpeg_quality in [1, 100]); what names it in errors.
std::string encode(const ImageHeader& shape, const std::vector<std::uint8_t>& u8, const std::string& format,
                   int jpeg_quality, const std::string& what);
// The bytes of an animated GIF of RGB 8-bit frames, all width x height, at fps frames per second, for path.
std::string encode_gif(const std::string& path, int width, int height,
                       const std::vector<std::vector<std::uint8_t>>& frames, float fps);

}  // namespace nerfcl::image_backend
