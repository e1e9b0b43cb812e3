// Pixel operations shared by the loaders and the exporter: background compositing to RGB and the
// K x K box-filter downscale (premultiplied for images with alpha).
#pragma once

#include <array>
#include <string>
#include <vector>

#include "nerfcl/data/image_io.h"

namespace nerfcl {

// RGB (width*height*3) of an image with 1..4 channels: gray is replicated, and with alpha (2 or 4
// channels) each channel is composited over `background` as c = rgb*a + bg*(1-a) on straight alpha.
std::vector<float> composite_to_rgb(const Image& image, const std::array<float, 3>& background);

// Box filter: every output pixel is the mean of a factor x factor block. Without alpha the channels are
// averaged directly. With alpha (last channel of 2 or 4) colour is averaged premultiplied and then
// un-premultiplied: C = sum(c_k a_k) / sum(a_k) (0 where all a_k = 0), A = mean(a_k). Then
// composite(C, A, bg) equals the mean of composite(c_k, a_k, bg) for every bg.
// Throws Error (naming `what`) when factor < 1 or does not divide width and height.
Image downscale_box(const Image& image, int factor, const std::string& what = "image");

}  // namespace nerfcl
