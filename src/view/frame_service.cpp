// Frames one at a time, newest request first; the page's model description.
#include "nerfcl/view/frame_service.h"

#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "nerfcl/data/image_io.h"

namespace nerfcl {
namespace {
// Clients remembered for dropping stale requests; the least recently seen is forgotten beyond this, so
// the table is bounded however many pages connect (a forgotten client's next request simply renders).
constexpr std::size_t kMaxClients = 256;

Reply text_reply(int status, const std::string& text) {
  Reply reply;
  reply.status = status;
  reply.body = text + "\n";
  return reply;
}

// Decrements a counter when a scope ends, however it ends.
struct CountGuard {
  std::atomic<int>& count;
  ~CountGuard() { --count; }
};
}  // namespace

FrameService::FrameService(LiveModel& model, std::string device_name, int max_waiting)
    : model_(model), device_name_(std::move(device_name)), max_waiting_(max_waiting) {
  require(max_waiting >= 1, "FrameService: max_waiting must be >= 1");
  std::lock_guard<std::mutex> lock(render_mutex_);
  refresh_model();
}

bool FrameService::note_sequence(const std::string& client, std::uint64_t sequence) {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  auto it = newest_.find(client);
  if (it == newest_.end()) {
    if (newest_.size() >= kMaxClients) {
      newest_.erase(client_order_.front());
      client_order_.pop_front();
    }
    newest_[client] = sequence;
    client_order_.push_back(client);
    return true;
  }
  client_order_.remove(client);
  client_order_.push_back(client);
  if (sequence < it->second) return false;
  it->second = sequence;
  return true;
}

bool FrameService::is_newest(const std::string& client, std::uint64_t sequence) {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  const auto it = newest_.find(client);
  return it == newest_.end() || it->second <= sequence;
}

void FrameService::refresh_model() {
  model_.refresh();
  nlohmann::json json;
  json["device"] = device_name_;
  json["model"] = {{"folder", model_.model_dir()},
                   {"ready", model_.ready()},
                   {"type", model_.model_type()},
                   {"step", model_.step()},
                   {"reloads", model_.reloads()},
                   {"status", model_.status()},
                   {"elapsed_seconds", model_.elapsed_seconds()}};
  json["limits"] = {{"max_side", kMaxFrameSide}};
  if (const auto& cameras = model_.cameras()) {
    json["cameras"] = model_cameras_json(*cameras);
    json["cameras"]["source"] = camera_source_name(model_.camera_source());
  }
  std::lock_guard<std::mutex> lock(counters_mutex_);
  info_json_ = json.dump();
}

Reply FrameService::frame(const std::map<std::string, std::string>& parameters) {
  FrameRequest request;
  try {
    request = parse_frame_request(parameters);
  } catch (const BadRequest& error) {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++stats_.bad;
    return text_reply(400, error.what());
  }
  const bool tracked = !request.client.empty();
  // Busy first: a refused request must not supersede its client's older one that is waiting.
  if (waiting_.fetch_add(1) >= max_waiting_) {
    --waiting_;
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++stats_.busy;
    return text_reply(503, "busy: " + std::to_string(max_waiting_) + " requests already wait for the device");
  }
  if (tracked && !note_sequence(request.client, request.sequence)) {
    --waiting_;
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++stats_.superseded;
    return text_reply(409, "superseded: this client has asked for a newer frame");
  }
  std::unique_lock<std::mutex> device(render_mutex_);
  --waiting_;
  // A newer request of the same client arrived while this one waited: it will render instead.
  if (tracked && !is_newest(request.client, request.sequence)) {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    ++stats_.superseded;
    return text_reply(409, "superseded: this client has asked for a newer frame");
  }
  refresh_model();
  if (!model_.ready()) return text_reply(503, "no model to render yet: " + model_.status());
  const int renders = ++rendering_;
  const CountGuard guard{rendering_};
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    stats_.most_concurrent_renders = std::max(stats_.most_concurrent_renders, renders);
  }
  const auto start = std::chrono::steady_clock::now();
  Reply reply;
  try {
    const RenderedView view = model_.render(request);
    reply.body = encode_image(model_.picture(view, request.mode), request.format);
  } catch (const Error& error) {
    return text_reply(500, std::string("rendering failed: ") + error.what());
  }
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  reply.content_type = request.format == "png" ? "image/png" : "image/jpeg";
  reply.headers["X-Nerfcl-Step"] = std::to_string(model_.step());
  char text[32];
  std::snprintf(text, sizeof(text), "%.2f", ms);
  reply.headers["X-Nerfcl-Render-Ms"] = text;
  std::lock_guard<std::mutex> lock(counters_mutex_);
  ++stats_.frames;
  return reply;
}

Reply FrameService::info() {
  // While a frame renders, the description of the last refresh is current enough (it refreshes next).
  std::unique_lock<std::mutex> device(render_mutex_, std::try_to_lock);
  if (device.owns_lock()) refresh_model();
  Reply reply;
  reply.content_type = "application/json";
  std::lock_guard<std::mutex> lock(counters_mutex_);
  reply.body = info_json_;
  return reply;
}

FrameServiceStats FrameService::counters() const {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  return stats_;
}

Reply FrameService::stats() {
  const FrameServiceStats s = counters();
  Reply reply;
  reply.content_type = "application/json";
  reply.body = nlohmann::json{{"frames", s.frames},
                              {"superseded", s.superseded},
                              {"busy", s.busy},
                              {"bad", s.bad},
                              {"most_concurrent_renders", s.most_concurrent_renders}}
                   .dump();
  return reply;
}

}  // namespace nerfcl
