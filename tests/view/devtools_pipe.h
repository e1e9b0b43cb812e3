// A headless Chromium driven over the DevTools protocol on a pipe (--remote-debugging-pipe: commands
// on the browser's fd 3, replies and events on its fd 4, each message JSON ended by a NUL byte), so the
// browser test needs no WebDriver, no websocket library and no network port of its own.
#pragma once

#include <sys/types.h>

#include <nlohmann/json.hpp>
#include <string>

namespace nerfcl::testing {

// The headless browser on PATH (chromium-headless-shell, else chromium), or "" when neither is.
std::string find_headless_browser();

class DevToolsBrowser {
 public:
  // Starts the browser (window width x height, a fresh profile in a temporary folder).
  DevToolsBrowser(const std::string& executable, int width, int height);
  ~DevToolsBrowser();
  DevToolsBrowser(const DevToolsBrowser&) = delete;
  DevToolsBrowser& operator=(const DevToolsBrowser&) = delete;

  // Opens url in a new tab and attaches to it; later page commands go to that tab.
  void open(const std::string& url);
  // Sends a command (to the tab when one is open and page is true) and returns its result; throws
  // std::runtime_error with the protocol's error, or after timeout_seconds without a reply.
  nlohmann::json call(const std::string& method, const nlohmann::json& params = nlohmann::json::object(),
                      bool page = true, double timeout_seconds = 60);
  // Evaluates a JavaScript expression in the tab and returns its value (JSON-serialisable values).
  nlohmann::json evaluate(const std::string& expression);
  // The tab as a PNG file's bytes.
  std::string screenshot();

 private:
  nlohmann::json read_message(double timeout_seconds);
  pid_t pid_ = -1;
  int to_browser_ = -1, from_browser_ = -1;
  int next_id_ = 1;
  std::string session_;
  std::string buffer_;
  std::string profile_;
};

std::string base64_decode(const std::string& text);

}  // namespace nerfcl::testing
