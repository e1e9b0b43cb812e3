// Blender -> Blender export with a box downscale: RGBA is averaged premultiplied and un-premultiplied
// (downscale_box), so compositing the exported PNG over any background equals downscaling the
// composited original, up to 8-bit rounding (at most 1/255 per channel).
#include "nerfcl/data/scene_export.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "loader_common.h"
#include "nerfcl/data/blender_loader.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/data/image_ops.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Any image as straight RGBA (gray replicated, opaque alpha added when absent).
Image to_rgba(const Image& image) {
  Image out;
  out.width = image.width;
  out.height = image.height;
  out.channels = 4;
  const std::size_t pixels = static_cast<std::size_t>(image.width) * image.height;
  out.data.resize(pixels * 4);
  const int c = image.channels;
  const bool has_alpha = c == 2 || c == 4;
  for (std::size_t p = 0; p < pixels; ++p) {
    const float* px = &image.data[p * c];
    for (int k = 0; k < 3; ++k) out.data[p * 4 + k] = px[c >= 3 ? k : 0];
    out.data[p * 4 + 3] = has_alpha ? px[c - 1] : 1.0f;
  }
  return out;
}

// image centred on a transparent canvas of (factor W) x (factor H); factor 1 returns it unchanged.
Image centre_on_canvas(const Image& rgba, int factor) {
  if (factor == 1) return rgba;
  Image out;
  out.width = rgba.width * factor;
  out.height = rgba.height * factor;
  out.channels = 4;
  out.data.assign(static_cast<std::size_t>(out.width) * out.height * 4, 0.0f);
  const int x0 = (out.width - rgba.width) / 2, y0 = (out.height - rgba.height) / 2;
  for (int y = 0; y < rgba.height; ++y)
    std::copy_n(&rgba.data[static_cast<std::size_t>(y) * rgba.width * 4], static_cast<std::size_t>(rgba.width) * 4,
                &out.data[(static_cast<std::size_t>(y + y0) * out.width + x0) * 4]);
  return out;
}

// A view name used as a relative output path must stay inside the output folder.
fs::path safe_relative(const std::string& name, const std::string& source) {
  const fs::path relative = fs::path(name).lexically_normal();
  if (relative.empty() || relative.is_absolute() || *relative.begin() == "..")
    throw Error("export: frame path '" + name + "' of '" + source + "' leaves the scene folder");
  return relative;
}

}  // namespace

ExportReport export_blender_scene(const std::string& source, const ExportOptions& options) {
  if (!is_blender_scene(source))
    throw Error("export: '" + source + "' is not a Blender scene folder (no transforms_train.json)");
  if (options.out_dir.empty()) throw Error("export: no output folder given");
  if (options.downscale < 1 || options.downscale > kMaxDownscale)
    throw Error("export: downscale must be in [1, " + std::to_string(kMaxDownscale) + "], got " +
                std::to_string(options.downscale));
  if (options.test_every < 1) throw Error("export: test_every must be >= 1");
  if (options.canvas < 1 || options.canvas > 16)
    throw Error("export: canvas must be in [1, 16], got " + std::to_string(options.canvas));
  if (options.max_views_per_split < 0) throw Error("export: max_views_per_split must be >= 0");
  for (const std::string& split : options.splits)
    if (split != "train" && split != "val" && split != "test")
      throw Error("export: unknown split '" + split + "' (train, val or test)");
  std::error_code ec;
  if (fs::exists(options.out_dir, ec) && fs::equivalent(options.out_dir, source, ec))
    throw Error("export: the output folder is the source folder");
  fs::create_directories(options.out_dir, ec);
  if (ec) throw Error("export: cannot create '" + options.out_dir + "': " + ec.message());

  ExportReport report;
  for (const char* split : {"train", "val", "test"}) {
    bool wanted = false;
    for (const std::string& s : options.splits) wanted = wanted || s == split;
    const std::string json_path = (fs::path(source) / ("transforms_" + std::string(split) + ".json")).string();
    if (!wanted || !fs::exists(json_path, ec)) continue;
    const std::string text = detail::read_file_text(json_path, "transforms file");
    parse_blender_transforms(text, json_path);  // full validation; the JSON below is copied verbatim
    json root = json::parse(text);
    if (options.canvas > 1) {
      // Same focal on a canvas s times wider: tan(a'/2) = s tan(a/2) (the pinhole's half-width over f).
      const double angle = root["camera_angle_x"].get<double>();
      root["camera_angle_x"] = 2.0 * std::atan(double(options.canvas) * std::tan(0.5 * angle));
    }
    const json& frames = root["frames"];
    std::vector<std::size_t> kept;
    const std::size_t every = std::string(split) == "train" ? 1 : static_cast<std::size_t>(options.test_every);
    for (std::size_t i = 0; i < frames.size(); i += every) kept.push_back(i);
    if (options.max_views_per_split > 0 && kept.size() > static_cast<std::size_t>(options.max_views_per_split))
      kept.resize(static_cast<std::size_t>(options.max_views_per_split));

    json out_frames = json::array();
    std::vector<std::string> inputs, outputs;
    for (std::size_t i : kept) {
      json frame = frames[i];
      const std::string file_path = frame["file_path"].get<std::string>();
      const fs::path relative = safe_relative(blender_view_name(file_path), json_path);
      inputs.push_back(blender_image_path(source, file_path));
      outputs.push_back((fs::path(options.out_dir) / relative).string() + ".png");
      frame["file_path"] = "./" + relative.generic_string();
      out_frames.push_back(frame);
    }
    detail::parallel_for(kept.size(), 0, [&](std::size_t k) {
      const Image rgba = centre_on_canvas(to_rgba(read_image(inputs[k])), options.canvas);
      const Image small = downscale_box(rgba, options.downscale, "export of '" + inputs[k] + "'");
      std::error_code dir_ec;
      fs::create_directories(fs::path(outputs[k]).parent_path(), dir_ec);
      write_image(outputs[k], small);
    });
    root["frames"] = out_frames;
    detail::write_text_file((fs::path(options.out_dir) / ("transforms_" + std::string(split) + ".json")).string(),
                            root.dump(4) + "\n");
    report.views_written += static_cast<int>(kept.size());
    report.splits_written.push_back(split);
  }
  if (report.splits_written.empty()) throw Error("export: none of the requested splits exists in '" + source + "'");
  return report;
}

}  // namespace nerfcl
