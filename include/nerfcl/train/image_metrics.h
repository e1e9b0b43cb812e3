// Image quality metrics on host, in double: PSNR and the standard 11x11 Gaussian SSIM.
#pragma once

#include <cstddef>
#include <vector>

namespace nerfcl {

// Mean squared error over all values of two equally sized images (RGB float, any layout).
double mean_squared_error(const std::vector<float>& a, const std::vector<float>& b);

// PSNR for signals in [0, 1]: -10 log10(mse); +infinity when mse == 0 (identical images).
double psnr_from_mse_value(double mse);

// SSIM (Wang et al. 2004) of two HxWxC images in [0, 1]: 11x11 Gaussian window, sigma 1.5,
// K1 = 0.01, K2 = 0.03, L = 1, computed per channel over the 'valid' region (windows fully inside
// the image, as skimage/TF do) and averaged over channels. Images smaller than 11x11 use a window
// clipped to the image. Returns 1 for identical images.
double ssim(const std::vector<float>& a, const std::vector<float>& b, int width, int height, int channels);

}  // namespace nerfcl
