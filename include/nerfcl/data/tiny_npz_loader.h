// Tiny NeRF .npz scenes: images (N,H,W,3) float32, poses (N,4,4), focal (scalar).
#pragma once

#include <string>

#include "nerfcl/data/npz.h"
#include "nerfcl/data/scene.h"

namespace nerfcl {

constexpr float kTinyNear = 2.0f;
constexpr float kTinyFar = 6.0f;
// The first kTinyTrainViews images are train, the rest test; with fewer than kTinyTrainViews + 1
// images all but the last are train and the last is test.
constexpr int kTinyTrainViews = 100;

// Splits of n images: train count (test = n - train). Throws Error when n < 2.
int tiny_train_count(int image_count);

// Loads from an opened archive; `path` is only recorded and used in messages.
Scene load_tiny_npz_archive(const NpzArchive& archive, const std::string& path, const LoadOptions& options);
Scene load_tiny_npz_scene(const std::string& path, const LoadOptions& options);
SceneSummary inspect_tiny_npz_scene(const std::string& path, const LoadOptions& options);

}  // namespace nerfcl
