// The viewer's HTTP server (cpp-httplib, Debian's libcpp-httplib-dev): the page, its script, and the
// frame service's three JSON/image routes. Nothing else is served: no route maps a request path to
// the file system, and any other path or method gets 404/405.
#pragma once

#include <memory>
#include <string>

#include "nerfcl/view/frame_service.h"

namespace nerfcl {

struct WebServerOptions {
  std::string host = "127.0.0.1";  // loopback unless the user asks for another interface
  int port = 8080;                 // 0: any free port (port() tells which)
  int threads = 8;                 // connections served at once (a browser opens up to 6)
};

class WebServer {
 public:
  // Binds the socket (throws Error naming host and port when it cannot, e.g. the port is taken).
  WebServer(FrameService& service, const WebServerOptions& options);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  int port() const;
  // Serves until stop() (from another thread); returns once the listening loop has ended.
  void run();
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The page's files by request path ("/" is index.html), or nullptr; embedded at build time from
// src/view/page/.
struct WebAsset {
  const char* content_type;
  const char* text;
};
const WebAsset* find_web_asset(const std::string& path);

}  // namespace nerfcl
