// Image quality metrics on host, in double: PSNR and the standard 11x11 Gaussian SSIM.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

namespace nerfcl {

// Mean squared error over all values of two equally sized images (RGB float, any layout).
double mean_squared_error(const std::vector<float>& a, const std::vector<float>& b);

// PSNR for signals in [0, 1]: -10 log10(mse); +infinity when mse == 0 (identical images).
double psnr_from_mse_value(double mse);

// Contrast of an RGB image (H*W*3): sqrt of the mean over pixels and channels of (value - channel mean)^2.
double rms_contrast(const std::vector<float>& rgb);

// A render is "a constant image" when it holds under a tenth of its target's contrast: a model that
// renders only the background (everything transparent) or one flat colour, whatever the scene.
constexpr double kConstantImageContrastRatio = 0.1;
bool is_constant_render(const std::vector<float>& render, const std::vector<float>& target);

// PSNR of the constant image `colour` against target: what the trivial predictor (the background alone)
// scores, the floor every trained model must clear.
double constant_image_psnr(const std::vector<float>& target, const std::array<float, 3>& colour);

// SSIM (Wang et al. 2004) of two HxWxC images in [0, 1]: 11x11 Gaussian window, sigma 1.5,
// K1 = 0.01, K2 = 0.03, L = 1, computed per channel over the 'valid' region (windows fully inside
// the image, as skimage/TF do) and averaged over channels. Images smaller than 11x11 use a window
// clipped to the image. Returns 1 for identical images.
double ssim(const std::vector<float>& a, const std::vector<float>& b, int width, int height, int channels);

}  // namespace nerfcl
