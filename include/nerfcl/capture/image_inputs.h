// The photos of a capture: the input folder checked (image files only, decodable, one size, at least 3),
// staged into the scene's images/ (copied byte for byte, or box-downscaled to a largest side), and the
// images_2/4/8 copies nerfstudio's layout holds beside it.
#pragma once

#include <string>
#include <vector>

#include "nerfcl/data/image_io.h"

namespace nerfcl {

// The fewest photos a capture can have (two views fix no scale-free structure reliably; COLMAP's own minimum
// for a model is an initial pair plus one).
constexpr int kMinCaptureImages = 3;

// True for the extensions `nerfcl process` takes as photos: .jpg, .jpeg, .png in any case.
bool is_capture_image_name(const std::string& name);

// The photos of folder, sorted by name: every regular file that does not start with '.', each of which must
// have a photo extension (else Error naming it: "is not an image"). Sub-folders are not entered. Throws
// Error when the folder is missing or holds fewer than kMinCaptureImages photos.
std::vector<std::string> list_capture_images(const std::string& folder);

// Decodes every photo (threads as data/loader_common's parallel_for) and returns their common size; throws
// Error naming the first that does not decode ("not an image nerfcl can read") or differs in size.
ImageHeader check_capture_images(const std::string& folder, const std::vector<std::string>& names, int threads = 0);

// The smallest integer factor K with max(width, height) / K <= max_size (1 when max_size is 0 or the image
// already fits).
int factor_for_max_size(int width, int height, int max_size);

// Image cropped on the right and at the bottom to multiples of factor, then box-downscaled by it
// (data/image_ops.h): floor(W / K) x floor(H / K), as nerfstudio's downscales are, and continuous image
// coordinates still map u -> u / K (the crop removes only the last pixels).
Image crop_and_downscale(const Image& image, int factor, const std::string& what);

// Writes image durably in the format of path's extension: .jpg / .jpeg (quality 95) or .png.
void write_capture_image(const std::string& path, const Image& image);

// Copies the photos into out_folder: byte for byte with factor 1, else crop_and_downscale by factor.
void stage_capture_images(const std::string& folder, const std::vector<std::string>& names,
                          const std::string& out_folder, int factor, int threads = 0);

// images_2, images_4, ... images_(2^levels) under scene: each photo of scene/images (the given names)
// cropped and downscaled, under the same file name. Returns the folder names written.
std::vector<std::string> write_downscaled_copies(const std::string& scene, const std::vector<std::string>& names,
                                                 int levels, int threads = 0);

}  // namespace nerfcl
