// The DevTools-protocol pipe client of the browser test.
#include "view/devtools_pipe.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <vector>

extern char** environ;

namespace nerfcl::testing {
namespace fs = std::filesystem;

std::string find_headless_browser() {
  for (const char* name : {"chromium-headless-shell", "chromium"}) {
    const char* path = std::getenv("PATH");
    std::string dirs = path ? path : "/usr/bin";
    std::size_t start = 0;
    while (start <= dirs.size()) {
      const std::size_t colon = dirs.find(':', start);
      const std::string dir = dirs.substr(start, colon == std::string::npos ? std::string::npos : colon - start);
      const fs::path candidate = fs::path(dir) / name;
      if (!dir.empty() && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
      if (colon == std::string::npos) break;
      start = colon + 1;
    }
  }
  return "";
}

DevToolsBrowser::DevToolsBrowser(const std::string& executable, int width, int height) {
  int commands[2], replies[2];  // [0] read end, [1] write end
  if (::pipe2(commands, O_CLOEXEC) != 0 || ::pipe2(replies, O_CLOEXEC) != 0) throw std::runtime_error("pipe() failed");
  profile_ = (fs::temp_directory_path() / ("nerfcl_test_browser_" + std::to_string(::getpid()))).string();
  fs::remove_all(profile_);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  // The browser reads commands on fd 3 and writes replies on fd 4.
  posix_spawn_file_actions_adddup2(&actions, commands[0], 3);
  posix_spawn_file_actions_adddup2(&actions, replies[1], 4);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  const std::vector<std::string> args = {executable,
                                         "--headless",
                                         "--remote-debugging-pipe",
                                         "--no-sandbox",  // the test may run as root (CI containers)
                                         "--disable-gpu",
                                         "--disable-dev-shm-usage",  // containers' /dev/shm is often 64 MiB
                                         "--no-first-run",
                                         "--user-data-dir=" + profile_,
                                         "--window-size=" + std::to_string(width) + "," + std::to_string(height),
                                         "about:blank"};
  std::vector<char*> argv;
  for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
  argv.push_back(nullptr);
  const int spawned = posix_spawn(&pid_, executable.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(commands[0]);
  ::close(replies[1]);
  to_browser_ = commands[1];
  from_browser_ = replies[0];
  if (spawned != 0) throw std::runtime_error("cannot start " + executable);
  ::signal(SIGPIPE, SIG_IGN);  // a browser that died must fail a write, not kill the test process
}

DevToolsBrowser::~DevToolsBrowser() {
  try {
    call("Browser.close", nlohmann::json::object(), false, 10);
  } catch (...) {
  }
  if (to_browser_ >= 0) ::close(to_browser_);
  if (from_browser_ >= 0) ::close(from_browser_);
  if (pid_ > 0) {
    int status = 0;
    for (int i = 0; i < 50 && ::waitpid(pid_, &status, WNOHANG) == 0; ++i) ::usleep(100000);
    if (::waitpid(pid_, &status, WNOHANG) == 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status, 0);
    }
  }
  std::error_code ec;
  fs::remove_all(profile_, ec);
}

nlohmann::json DevToolsBrowser::read_message(double timeout_seconds) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  for (;;) {
    const std::size_t end = buffer_.find('\0');
    if (end != std::string::npos) {
      const std::string message = buffer_.substr(0, end);
      buffer_.erase(0, end + 1);
      return nlohmann::json::parse(message);
    }
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) throw std::runtime_error("no message from the browser in time");
    pollfd fd{from_browser_, POLLIN, 0};
    if (::poll(&fd, 1, static_cast<int>(left.count())) <= 0) continue;
    char chunk[65536];
    const ssize_t got = ::read(from_browser_, chunk, sizeof(chunk));
    if (got <= 0) throw std::runtime_error("the browser closed its DevTools pipe");
    buffer_.append(chunk, static_cast<std::size_t>(got));
  }
}

nlohmann::json DevToolsBrowser::call(const std::string& method, const nlohmann::json& params, bool page,
                                     double timeout_seconds) {
  const int id = next_id_++;
  nlohmann::json message = {{"id", id}, {"method", method}, {"params", params}};
  if (page && !session_.empty()) message["sessionId"] = session_;
  const std::string text = message.dump() + std::string(1, '\0');
  std::size_t sent = 0;
  while (sent < text.size()) {
    const ssize_t wrote = ::write(to_browser_, text.data() + sent, text.size() - sent);
    if (wrote <= 0) throw std::runtime_error("cannot write to the browser's DevTools pipe");
    sent += static_cast<std::size_t>(wrote);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_seconds);
  for (;;) {
    const double left = std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    const nlohmann::json reply = read_message(std::max(0.001, left));
    if (!reply.contains("id") || reply.at("id") != id) continue;  // an event, or another command's reply
    if (reply.contains("error")) throw std::runtime_error(method + ": " + reply.at("error").dump());
    return reply.value("result", nlohmann::json::object());
  }
}

void DevToolsBrowser::open(const std::string& url) {
  const nlohmann::json target = call("Target.createTarget", {{"url", url}}, false);
  const nlohmann::json attached =
      call("Target.attachToTarget", {{"targetId", target.at("targetId")}, {"flatten", true}}, false);
  session_ = attached.at("sessionId").get<std::string>();
  call("Runtime.enable");
}

nlohmann::json DevToolsBrowser::evaluate(const std::string& expression) {
  const nlohmann::json result =
      call("Runtime.evaluate", {{"expression", expression}, {"returnByValue", true}, {"awaitPromise", true}});
  if (result.contains("exceptionDetails"))
    throw std::runtime_error("JavaScript threw: " + result.at("exceptionDetails").dump());
  return result.at("result").value("value", nlohmann::json());
}

std::string DevToolsBrowser::screenshot() {
  return base64_decode(call("Page.captureScreenshot", {{"format", "png"}}).at("data").get<std::string>());
}

std::string base64_decode(const std::string& text) {
  std::string out;
  int bits = 0, value = 0;
  for (const char c : text) {
    int digit;
    if (c >= 'A' && c <= 'Z')
      digit = c - 'A';
    else if (c >= 'a' && c <= 'z')
      digit = c - 'a' + 26;
    else if (c >= '0' && c <= '9')
      digit = c - '0' + 52;
    else if (c == '+')
      digit = 62;
    else if (c == '/')
      digit = 63;
    else
      continue;  // '=' padding, line breaks
    value = (value << 6) | digit;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((value >> bits) & 0xFF));
    }
  }
  return out;
}

}  // namespace nerfcl::testing
