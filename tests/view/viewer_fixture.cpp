// The viewer tests' trained model and viewer process.
#include "view/viewer_fixture.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdio>
#include <regex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "support/test_context.h"

extern char** environ;

namespace nerfcl::testing {
namespace fs = std::filesystem;

const ViewerModel& trained_viewer_model() {
  static const ViewerModel model = [] {
    ViewerModel m;
    const fs::path root = fs::temp_directory_path() / ("nerfcl_test_viewer_" + std::to_string(::getpid()));
    fs::remove_all(root);
    m.model = root / "model";
    m.renders = root / "renders";
    // The default preset (hash grid, empty-space skipping) as a user trains it, shortened to 60 steps; one ray
    // per pixel (its 60 steps never reach supersample_after anyway): a supersampled pipeline's 4x buffers
    // slow each frame's set-up, and test_view_server times a hung-up client's frame against the next request.
    const CommandResult train = run_nerfcl("train --data " + std::string(NERFCL_SOURCE_DIR) +
                                           "/data/lego_100 --downscale 2 --steps 60 --time-budget 0 --supersample 1 "
                                           "--eval-every 0 --eval-every-seconds 0 --max-test-views 2 --out " +
                                           m.model.string());
    INFO(train.output);
    REQUIRE(train.exit_code == 0);
    const CommandResult render =
        run_nerfcl("render --model " + m.model.string() + " --split test --max-views 1 --out " + m.renders.string());
    INFO(render.output);
    REQUIRE(render.exit_code == 0);
    return m;
  }();
  return model;
}

ViewerProcess::ViewerProcess(const fs::path& model_dir, const std::string& extra_args) {
  int out[2];
  REQUIRE(::pipe2(out, O_CLOEXEC) == 0);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
  posix_spawn_file_actions_addclose(&actions, out[0]);
  const std::string command =
      std::string("exec ") + NERFCL_BINARY + " view --model '" + model_dir.string() + "' --port 0 " + extra_args;
  std::vector<char*> argv = {const_cast<char*>("/bin/sh"), const_cast<char*>("-c"), const_cast<char*>(command.c_str()),
                             nullptr};
  // Default signal actions in the child (the test process may ignore SIGPIPE): the viewer must survive
  // hung-up clients on its own.
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  sigset_t defaults;
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGPIPE);
  posix_spawnattr_setsigdefault(&attributes, &defaults);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETSIGDEF);
  REQUIRE(posix_spawn(&pid_, "/bin/sh", &actions, &attributes, argv.data(), environ) == 0);
  posix_spawnattr_destroy(&attributes);
  posix_spawn_file_actions_destroy(&actions);
  ::close(out[1]);
  // The first stdout line names the URL: "... at http://127.0.0.1:PORT/".
  std::string text;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  const std::regex url(R"(http://127\.0\.0\.1:(\d+)/)");
  std::smatch match;
  char buffer[256];
  while (!std::regex_search(text, match, url) && std::chrono::steady_clock::now() < deadline) {
    const ssize_t got = ::read(out[0], buffer, sizeof(buffer));
    if (got <= 0) break;
    text.append(buffer, static_cast<std::size_t>(got));
  }
  ::close(out[0]);  // later output goes nowhere (the viewer ignores SIGPIPE-free printf failures)
  INFO("viewer said: " << text);
  REQUIRE(std::regex_search(text, match, url));
  port_ = std::stoi(match[1].str());
}

bool ViewerProcess::running() const {
  if (pid_ <= 0) return false;
  int status = 0;
  return ::waitpid(pid_, &status, WNOHANG) == 0;
}

ChildEnd ViewerProcess::stop() {
  if (pid_ <= 0) return ChildEnd{};
  ::kill(pid_, SIGTERM);
  int status = 0;
  const pid_t done = ::waitpid(pid_, &status, 0);
  pid_ = -1;
  if (done <= 0) return ChildEnd{};
  return child_end(status);
}

ViewerProcess::~ViewerProcess() { stop(); }

std::string number_list(const float* values, int count) {
  std::string text;
  char number[32];
  for (int i = 0; i < count; ++i) {
    std::snprintf(number, sizeof(number), "%.9g", double(values[i]));
    text += (i ? "," : "") + std::string(number);
  }
  return text;
}

nlohmann::json get_json(httplib::Client& client, const std::string& path) {
  const httplib::Result result = client.Get(path);
  REQUIRE(result);
  REQUIRE(result->status == 200);
  return nlohmann::json::parse(result->body);
}

std::string frame_query(const nlohmann::json& view, const std::string& extra) {
  std::array<float, 16> pose{};
  for (int i = 0; i < 16; ++i) pose[i] = view.at("camera_to_world")[i].get<float>();
  const float k[4] = {view.at("fx").get<float>(), view.at("fy").get<float>(), view.at("cx").get<float>(),
                      view.at("cy").get<float>()};
  return "/api/frame?pose=" + number_list(pose.data(), 12) + "&width=" + std::to_string(view.at("width").get<int>()) +
         "&height=" + std::to_string(view.at("height").get<int>()) + "&fx=" + number_list(k, 1) +
         "&fy=" + number_list(k + 1, 1) + "&cx=" + number_list(k + 2, 1) + "&cy=" + number_list(k + 3, 1) + extra;
}

std::string sized_query(const nlohmann::json& view, int side, const std::string& extra) {
  nlohmann::json scaled = view;
  const float s = float(side) / view.at("width").get<float>();
  scaled["width"] = side;
  scaled["height"] = side;
  for (const char* key : {"fx", "fy", "cx", "cy"}) scaled[key] = view.at(key).get<float>() * s;
  return frame_query(scaled, extra);
}

const nlohmann::json& find_view(const nlohmann::json& info, const std::string& name) {
  for (const nlohmann::json& view : info.at("cameras").at("views"))
    if (view.at("name") == name) return view;
  FAIL("no view named " << name << " in /api/info");
  throw std::logic_error("unreachable");
}

}  // namespace nerfcl::testing
