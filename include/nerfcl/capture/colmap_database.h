// Counts read from a COLMAP database (SQLite, read-only): images, SIFT features, tentative and verified
// image pairs and their matches, for the progress lines of `nerfcl process`.
#pragma once

#include <string>
#include <vector>

namespace nerfcl {

struct ColmapDatabaseCounts {
  long long images = 0;                              // rows of `images`
  long long features = 0;                            // sum of `keypoints.rows`
  long long matched_pairs = 0;                       // `matches` rows with at least one match
  long long matches = 0;                             // their matches (sum of rows)
  long long verified_pairs = 0;                      // `two_view_geometries` rows with inliers
  long long inlier_matches = 0;                      // their inlier matches
  std::vector<std::string> images_without_features;  // names of images with no keypoints row (or 0 rows)
};

// Throws Error naming the file when it cannot be opened or lacks COLMAP's tables.
ColmapDatabaseCounts read_colmap_database_counts(const std::string& path);

}  // namespace nerfcl
