// How sharp a video frame is: the variance of the Laplacian of its grey image (Pech-Pacheco et al. 2000,
// what instant-ngp's colmap2nerf records per frame), and the choice of the sharpest frame of each window.
#pragma once

#include <cstddef>
#include <vector>

#include "nerfcl/data/image_io.h"

namespace nerfcl {

// Grey level of every pixel, Rec. 601 luma Y = 0.299 R + 0.587 G + 0.114 B (OpenCV's RGB -> GRAY); a 1- or
// 2-channel image's first channel as is; alpha ignored. width * height values, row-major.
std::vector<float> grey_of(const Image& image);

// Variance over the interior pixels (1 <= x < w - 1, 1 <= y < h - 1) of the 4-neighbour Laplacian
// L = g(x-1,y) + g(x+1,y) + g(x,y-1) + g(x,y+1) - 4 g(x,y), in grey units squared (the grey levels as
// given, e.g. [0, 1]). Blur removes the high frequencies L responds to, so the variance falls with it.
// Throws Error when the image is smaller than 3 x 3 or grey.size() != width * height.
double laplacian_variance(const std::vector<float>& grey, int width, int height);

// The index of the highest score in each of `count` consecutive windows of scores: window k covers
// [floor(k n / count), floor((k + 1) n / count)), the first highest on ties. All indices when count >= n.
// Throws Error when count < 1.
std::vector<std::size_t> sharpest_per_window(const std::vector<double>& scores, int count);

}  // namespace nerfcl
