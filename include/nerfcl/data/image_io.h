// Image files in and out, all through OpenImageIO (src/data/image_io.cpp is its only user): PNG/EXR/
// JPEG reading as float in [0, 1] with straight alpha kept, PNG/EXR writing, animated GIF writing.
#pragma once

#include <string>
#include <vector>

namespace nerfcl {

// Interleaved pixels, row-major, row 0 = top; data.size() == width * height * channels. Alpha, when
// present, is the last channel and straight (colour NOT multiplied by alpha).
struct Image {
  int width = 0, height = 0, channels = 0;
  std::vector<float> data;
};

struct ImageHeader {
  int width = 0, height = 0, channels = 0;
};

// Upper bound on width * height accepted from a file header (guards against absurd allocations).
constexpr long long kMaxImagePixels = 1LL << 26;

// Decodes an image file. 8-bit values become value / 255, 16-bit value / 65535, float stays as stored.
// Throws Error for a missing, unreadable, truncated or corrupt file, or an unsupported format.
Image read_image(const std::string& path);
// Reads only the header (size and channel count).
ImageHeader read_image_header(const std::string& path);

// Writes .png (8-bit, values clamped to [0, 1] and rounded; NaN is an error) or .exr (32-bit float),
// chosen by the extension. 1..4 channels; with 2 or 4 the last is straight alpha. Written to
// path + ".tmp" first and renamed, so a reader never sees a half-written file.
void write_image(const std::string& path, const Image& image);

// The bytes of a .png (8-bit, the same rounding as write_image) or .jpg (8-bit, the given quality in
// [1, 100]) file holding image; format is "png" or "jpg". For serving frames without touching disk.
std::string encode_image(const Image& image, const std::string& format, int jpeg_quality = 90);
// Decodes the bytes of an image file (PNG, JPEG, ...) the way read_image decodes a file; what names the
// source in errors.
Image decode_image(const std::string& bytes, const std::string& what);

// Writes an animated GIF (OpenImageIO's GIF writer, one subimage per frame, "FramesPerSecond"), all
// frames the same size with 3 (RGB) or 4 channels. GIF stores 1/100 s delays, so fps is rounded.
void write_animated_gif(const std::string& path, const std::vector<Image>& frames, float fps);

// Number of subimages (frames) in an image file and the FramesPerSecond it states (0 if none).
struct ImageFileInfo {
  int subimages = 0;
  float frames_per_second = 0;
};
ImageFileInfo read_image_file_info(const std::string& path);
// Decodes one subimage (frame) of a multi-image file such as a GIF.
Image read_image_subimage(const std::string& path, int subimage);

}  // namespace nerfcl
