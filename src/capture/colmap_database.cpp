// COLMAP database counts through SQLite's C API (see colmap_database.h).
#include "nerfcl/capture/colmap_database.h"

#include <sqlite3.h>

#include <functional>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

class Database {
 public:
  explicit Database(const std::string& path) : path_(path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      const std::string reason = db_ ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      throw Error("cannot open the COLMAP database '" + path + "': " + reason);
    }
  }
  ~Database() { sqlite3_close(db_); }
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  // Runs sql and calls row(statement) for every result row.
  void query(const std::string& sql, const std::function<void(sqlite3_stmt*)>& row) {
    sqlite3_stmt* statement = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK)
      throw Error("COLMAP database '" + path_ + "': " + sqlite3_errmsg(db_) + " (in: " + sql + ")");
    int step = 0;
    while ((step = sqlite3_step(statement)) == SQLITE_ROW) row(statement);
    const bool done = step == SQLITE_DONE;
    const std::string reason = done ? "" : sqlite3_errmsg(db_);
    sqlite3_finalize(statement);
    if (!done) throw Error("COLMAP database '" + path_ + "': " + reason + " (in: " + sql + ")");
  }
  // Two integers of a one-row query (count and sum).
  std::pair<long long, long long> pair_of(const std::string& sql) {
    std::pair<long long, long long> out{0, 0};
    query(sql, [&](sqlite3_stmt* s) { out = {sqlite3_column_int64(s, 0), sqlite3_column_int64(s, 1)}; });
    return out;
  }

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

}  // namespace

ColmapDatabaseCounts read_colmap_database_counts(const std::string& path) {
  Database db(path);
  ColmapDatabaseCounts counts;
  counts.images = db.pair_of("SELECT COUNT(*), 0 FROM images").first;
  const auto features = db.pair_of("SELECT COUNT(*), COALESCE(SUM(rows), 0) FROM keypoints");
  counts.features = features.second;
  const auto matches = db.pair_of("SELECT COUNT(*), COALESCE(SUM(rows), 0) FROM matches WHERE rows > 0");
  counts.matched_pairs = matches.first;
  counts.matches = matches.second;
  const auto verified = db.pair_of("SELECT COUNT(*), COALESCE(SUM(rows), 0) FROM two_view_geometries WHERE rows > 0");
  counts.verified_pairs = verified.first;
  counts.inlier_matches = verified.second;
  db.query(
      "SELECT images.name FROM images LEFT JOIN keypoints ON images.image_id = keypoints.image_id "
      "WHERE keypoints.rows IS NULL OR keypoints.rows = 0 ORDER BY images.name",
      [&](sqlite3_stmt* s) {
        counts.images_without_features.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)));
      });
  return counts;
}

}  // namespace nerfcl
