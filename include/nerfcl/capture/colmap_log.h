// What COLMAP's logs say, read back: the feature extractor's per-image blocks ("Processed file [i/n]",
// "  Name: ...", an "  ERROR: ..." line or "  Features: N"), so a progress line can count features and
// an image COLMAP could not read is named.
#pragma once

#include <string>
#include <vector>

namespace nerfcl {

struct ExtractedImage {
  std::string name;
  long long features = -1;  // -1 when the block has no Features line
  std::string error;        // the text after "ERROR: ", empty when none
};

// The image blocks of a `colmap feature_extractor` log, in the order they appear. Lines that belong to no
// block (headers, warnings, timings) are ignored; carriage-return progress updates are read as line breaks.
std::vector<ExtractedImage> parse_extraction_log(const std::string& text);

// Minutes from COLMAP's "Elapsed time: X [minutes]" line (its last one), or -1 when there is none.
double parse_elapsed_minutes(const std::string& text);

}  // namespace nerfcl
