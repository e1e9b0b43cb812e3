// The viewer's HTTP routes on cpp-httplib, with a bounded connection queue.
#include "nerfcl/view/web_server.h"

#include <httplib.h>

#include <condition_variable>
#include <deque>
#include <thread>
#include <vector>

namespace nerfcl {
namespace {
// cpp-httplib's own pool queues accepted connections without limit. This one holds at most `capacity`
// waiting connections: past that, the accepting thread waits for a worker (and the kernel's listen
// backlog refuses the rest), so a flood of connections cannot grow the server's memory.
class BoundedPool : public httplib::TaskQueue {
 public:
  BoundedPool(std::size_t threads, std::size_t capacity) : capacity_(capacity) {
    for (std::size_t i = 0; i < threads; ++i) workers_.emplace_back([this] { work(); });
  }
  void enqueue(std::function<void()> job) override {
    std::unique_lock<std::mutex> lock(mutex_);
    space_.wait(lock, [&] { return jobs_.size() < capacity_ || stopping_; });
    if (stopping_) return;
    jobs_.push_back(std::move(job));
    ready_.notify_one();
  }
  void shutdown() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
    }
    ready_.notify_all();
    space_.notify_all();
    for (std::thread& worker : workers_) worker.join();
  }

 private:
  void work() {
    for (;;) {
      std::function<void()> job;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        ready_.wait(lock, [&] { return !jobs_.empty() || stopping_; });
        if (jobs_.empty()) return;  // stopping, and every accepted connection served
        job = std::move(jobs_.front());
        jobs_.pop_front();
      }
      space_.notify_one();
      job();
    }
  }
  std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable ready_, space_;
  std::deque<std::function<void()>> jobs_;
  std::vector<std::thread> workers_;
  bool stopping_ = false;
};

std::map<std::string, std::string> query_parameters(const httplib::Request& request) {
  std::map<std::string, std::string> parameters;
  for (const auto& [name, value] : request.params) {
    // A repeated parameter is ambiguous: refuse it rather than pick one.
    if (parameters.count(name)) throw BadRequest("parameter '" + name.substr(0, 64) + "' is given twice");
    parameters[name] = value;
  }
  return parameters;
}

void send(httplib::Response& response, const Reply& reply) {
  response.status = reply.status;
  for (const auto& [name, value] : reply.headers) response.set_header(name, value);
  response.set_header("Cache-Control", "no-store");
  response.set_content(reply.body, reply.content_type.c_str());
}
}  // namespace

struct WebServer::Impl {
  httplib::Server server;
  int port = 0;
};

WebServer::WebServer(FrameService& service, const WebServerOptions& options) : impl_(std::make_unique<Impl>()) {
  require(options.threads >= 1 && options.threads <= 64, "the server needs 1 to 64 threads");
  httplib::Server& server = impl_->server;
  const std::size_t threads = static_cast<std::size_t>(options.threads);
  server.new_task_queue = [threads] { return new BoundedPool(threads, 2 * threads); };
  server.set_payload_max_length(4096);  // no route takes a body
  server.set_keep_alive_timeout(2);     // idle browser connections give their worker back soon
  server.set_read_timeout(5);
  server.set_write_timeout(10);
  server.set_default_headers({{"X-Content-Type-Options", "nosniff"}});

  // cpp-httplib's route patterns are regular expressions: the dots are escaped, and the asset is looked
  // up by the route (never by the request's path), so no other path reaches these handlers.
  for (const auto& [pattern, path] :
       {std::pair{"/", "/"}, std::pair{"/index\\.html", "/index.html"}, std::pair{"/viewer\\.js", "/viewer.js"}}) {
    const WebAsset* asset = find_web_asset(path);
    require(asset != nullptr, std::string("the page has no ") + path);
    server.Get(pattern, [asset](const httplib::Request&, httplib::Response& response) {
      response.set_content(asset->text, asset->content_type);
    });
  }
  server.Get("/api/frame", [&service](const httplib::Request& request, httplib::Response& response) {
    try {
      send(response, service.frame(query_parameters(request)));
    } catch (const BadRequest& error) {
      send(response, Reply{400, "text/plain; charset=utf-8", std::string(error.what()) + "\n", {}});
    }
  });
  server.Get("/api/info",
             [&service](const httplib::Request&, httplib::Response& response) { send(response, service.info()); });
  server.Get("/api/stats",
             [&service](const httplib::Request&, httplib::Response& response) { send(response, service.stats()); });
  // Other methods on the served paths: 405, so a client learns the path exists but is read-only.
  const auto refuse = [](const httplib::Request&, httplib::Response& response) {
    response.status = 405;
    response.set_header("Allow", "GET");
    response.set_content("only GET is served\n", "text/plain; charset=utf-8");
  };
  for (const char* path : {"/", "/index\\.html", "/viewer\\.js", "/api/frame", "/api/info", "/api/stats"}) {
    server.Post(path, refuse);
    server.Put(path, refuse);
    server.Delete(path, refuse);
    server.Patch(path, refuse);
  }
  server.set_error_handler([](const httplib::Request&, httplib::Response& response) {
    if (response.body.empty()) {
      const std::string text = response.status == 404
                                   ? "not found: the viewer serves /, /viewer.js and /api/*"
                                   : "request refused (HTTP " + std::to_string(response.status) + ")";
      response.set_content(text + "\n", "text/plain; charset=utf-8");
    }
  });
  server.set_exception_handler([](const httplib::Request&, httplib::Response& response, std::exception_ptr error) {
    std::string text = "internal error";
    try {
      std::rethrow_exception(error);
    } catch (const std::exception& e) {
      text += std::string(": ") + e.what();
    } catch (...) {
    }
    response.status = 500;
    response.set_content(text + "\n", "text/plain; charset=utf-8");
  });

  // On loopback, only requests that name this machine: a web page elsewhere cannot reach the viewer
  // through DNS rebinding (its Host header names its own domain) or embed its frames cross-site.
  if (options.host == "127.0.0.1" || options.host == "localhost") {
    server.set_pre_routing_handler([this](const httplib::Request& request, httplib::Response& response) {
      const std::string host = request.get_header_value("Host");
      const std::string port = ":" + std::to_string(impl_->port);
      const bool local = host == "127.0.0.1" + port || host == "localhost" + port || host == "[::1]" + port;
      if (local && request.get_header_value("Sec-Fetch-Site") != "cross-site")
        return httplib::Server::HandlerResponse::Unhandled;
      response.status = 403;
      response.set_content("refused: the viewer answers requests for 127.0.0.1 or localhost from its own page\n",
                           "text/plain; charset=utf-8");
      return httplib::Server::HandlerResponse::Handled;
    });
  }
  if (options.port == 0) {
    impl_->port = server.bind_to_any_port(options.host);
  } else {
    require(options.port > 0 && options.port < 65536, "--port must be in [0, 65535]");
    impl_->port = server.bind_to_port(options.host, options.port) ? options.port : -1;
  }
  require(impl_->port > 0, "cannot listen on " + options.host + ":" + std::to_string(options.port) +
                               " (is the port taken, or the address not this machine's?)");
}

WebServer::~WebServer() { stop(); }

int WebServer::port() const { return impl_->port; }

void WebServer::run() { impl_->server.listen_after_bind(); }

void WebServer::stop() {
  if (impl_->server.is_running()) impl_->server.stop();
}

}  // namespace nerfcl
