// What the viewer's server answers, apart from HTTP itself: frames rendered one at a time per device
// (the newest request of each client wins, a stale one is dropped, never queued), the model's
// description for the page, and counters the tests and the benchmark read.
#pragma once

#include <atomic>
#include <cstdint>
#include <list>
#include <map>
#include <mutex>
#include <string>

#include "nerfcl/view/live_model.h"

namespace nerfcl {

struct Reply {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
  std::map<std::string, std::string> headers;
};

struct FrameServiceStats {
  std::uint64_t frames = 0;         // frames rendered and sent
  std::uint64_t superseded = 0;     // requests dropped because their client had asked for a newer frame
  std::uint64_t busy = 0;           // requests refused because too many waited for the device
  std::uint64_t bad = 0;            // requests refused as malformed
  int most_concurrent_renders = 0;  // the most renders ever in progress at once (1 by construction)
};

class FrameService {
 public:
  // max_waiting (>= 1): requests that may wait for the device while one renders; more get 503.
  explicit FrameService(LiveModel& model, std::string device_name, int max_waiting = 4);

  // GET /api/frame: 200 image/png or image/jpeg (headers X-Nerfcl-Step, X-Nerfcl-Render-Ms); 400 for
  // a malformed request (parse_frame_request), 409 when superseded, 503 when busy or no model is loaded.
  Reply frame(const std::map<std::string, std::string>& parameters);
  // GET /api/info: JSON with the model (type, step, status), its cameras (model_cameras_json plus their
  // source) and the frame limits. Refreshes the model unless a frame is rendering.
  Reply info();
  // GET /api/stats: FrameServiceStats as JSON.
  Reply stats();
  FrameServiceStats counters() const;

 private:
  // Records request sequence as its client's newest; false when the client already sent a newer one.
  bool note_sequence(const std::string& client, std::uint64_t sequence);
  bool is_newest(const std::string& client, std::uint64_t sequence);
  // Refreshes the model and rewrites the info JSON; called with render_mutex_ held.
  void refresh_model();

  LiveModel& model_;
  std::string device_name_;
  int max_waiting_;
  std::mutex render_mutex_;  // one frame at a time on the device; also guards model_
  std::atomic<int> waiting_{0}, rendering_{0};
  mutable std::mutex counters_mutex_;  // guards stats_, newest_, client_order_
  FrameServiceStats stats_;
  std::map<std::string, std::uint64_t> newest_;  // client -> its newest sequence
  std::list<std::string> client_order_;          // least recently seen first (at most kMaxClients)
  std::string info_json_;                        // the model's description as of the last refresh
};

}  // namespace nerfcl
