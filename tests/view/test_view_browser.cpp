// The viewer's page in a real headless browser (Debian's chromium-headless-shell, over the DevTools
// pipe): the page loads, a frame appears, a mouse drag orbits the camera and a new frame replaces it;
// the wheel, touch orbit and pinch move the camera; depth mode and a preset's exact pixels.
// NERFCL_VIEW_MODEL=DIR views that model instead of the test's own; NERFCL_VIEW_SCREENSHOT_DIR=DIR
// keeps the screenshots (the README's picture comes from there).
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <thread>
#include <vector>

#include "nerfcl/data/image_io.h"
#include "view/devtools_pipe.h"
#include "view/viewer_fixture.h"

using namespace nerfcl;
using namespace nerfcl::testing;
namespace fs = std::filesystem;

namespace {
// Waits until expression (JavaScript) is true in the page.
bool wait_until(DevToolsBrowser& browser, const std::string& expression, double seconds) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < deadline) {
    if (browser.evaluate("!!(" + expression + ")") == true) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

// A fingerprint of the canvas's pixels (FNV-1a over the RGBA bytes) and its size.
const char* kCanvasDigest = R"((() => {
  const c = document.getElementById("frame");
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
  let h = 2166136261;
  for (let i = 0; i < d.length; ++i) { h ^= d[i]; h = Math.imul(h, 16777619) >>> 0; }
  return c.width + "x" + c.height + ":" + h;
})())";

void keep_screenshot(const std::string& png, const std::string& name) {
  const char* dir = std::getenv("NERFCL_VIEW_SCREENSHOT_DIR");
  if (!dir) return;
  fs::create_directories(dir);
  std::ofstream(fs::path(dir) / name, std::ios::binary) << png;
}
}  // namespace

TEST_CASE("in a headless browser the page shows a frame and a drag orbits to a new one", "[view][browser]") {
  const std::string executable = find_headless_browser();
  INFO("the browser test needs chromium-headless-shell (or chromium) on PATH; .ci/install-deps installs it");
  REQUIRE_FALSE(executable.empty());
  const char* other_model = std::getenv("NERFCL_VIEW_MODEL");
  const fs::path model = other_model ? fs::path(other_model) : trained_viewer_model().model;
  ViewerProcess viewer(model);
  DevToolsBrowser browser(executable, 1000, 640);
  browser.open("http://127.0.0.1:" + std::to_string(viewer.port()) + "/");

  // The first full-resolution frame (not a coarse moving one) is drawn.
  REQUIRE(wait_until(
      browser, "window.nerfclViewer && window.nerfclViewer.lastFrame && !window.nerfclViewer.lastFrame.coarse", 120));
  CHECK(browser.evaluate("document.title") == "nerfcl view");
  const std::string before = browser.evaluate(kCanvasDigest).get<std::string>();
  const int frames_before = browser.evaluate("window.nerfclViewer.frames").get<int>();
  CHECK(frames_before >= 1);
  // The status panel names the model's step.
  CHECK_THAT(browser.evaluate("document.getElementById('status').textContent").get<std::string>(),
             Catch::Contains("step"));
  const std::string first_png = browser.screenshot();
  const Image first_shot = decode_image(first_png, "the first screenshot");
  CHECK(first_shot.width == 1000);
  keep_screenshot(first_png, "viewer.png");

  // A left-button drag of 150 pixels to the right across the frame, in 10 moves. The orbit turns by
  // -dx · π / max(300, stage height) radians (viewer.js, orbitBy): 150 pixels to the right, that much less
  // azimuth, whatever the browser coalesces (each move adds its own dx).
  const double azimuth_before = browser.evaluate("window.nerfclViewer.azimuth").get<double>();
  const double radians_per_pixel =
      M_PI / std::max(300.0, browser.evaluate("document.getElementById('stage').clientHeight").get<double>());
  const auto mouse = [&](const std::string& type, int x, int y, int buttons) {
    browser.call("Input.dispatchMouseEvent", {{"type", type},
                                              {"x", x},
                                              {"y", y},
                                              {"button", "left"},
                                              {"buttons", buttons},
                                              {"clickCount", type == "mouseMoved" ? 0 : 1}});
  };
  mouse("mousePressed", 300, 320, 1);
  for (int i = 1; i <= 10; ++i) {
    mouse("mouseMoved", 300 + 15 * i, 320, 1);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  }
  mouse("mouseReleased", 450, 320, 0);
  // While moving it shows coarse frames; once still it refines: a full-resolution frame that differs.
  REQUIRE(wait_until(browser,
                     "window.nerfclViewer.frames > " + std::to_string(frames_before) +
                         " && !window.nerfclViewer.lastFrame.coarse && !window.nerfclViewer.interacting &&"
                         " !window.nerfclViewer.inFlight",
                     120));
  const std::string after = browser.evaluate(kCanvasDigest).get<std::string>();
  CHECK(after.substr(0, after.find(':')) == before.substr(0, before.find(':')));  // same frame size
  CHECK(after != before);                                                         // another picture
  // Summed in ten steps of 15 pixels: rounding well below 1e-9 radians.
  CHECK(browser.evaluate("window.nerfclViewer.azimuth").get<double>() ==
        Approx(azimuth_before - 150 * radians_per_pixel).margin(1e-9));
  keep_screenshot(browser.screenshot(), "viewer_after_drag.png");

  // The wheel zooms: a full-resolution frame of another picture again.
  const int frames_dragged = browser.evaluate("window.nerfclViewer.frames").get<int>();
  const double radius = browser.evaluate("window.nerfclViewer.radius").get<double>();
  browser.call("Input.dispatchMouseEvent",
               {{"type", "mouseWheel"}, {"x", 300}, {"y", 320}, {"deltaX", 0}, {"deltaY", -300}});
  REQUIRE(wait_until(browser,
                     "window.nerfclViewer.frames > " + std::to_string(frames_dragged) +
                         " && !window.nerfclViewer.lastFrame.coarse && !window.nerfclViewer.inFlight",
                     120));
  CHECK(browser.evaluate("window.nerfclViewer.radius").get<double>() < radius);  // closer
  CHECK(browser.evaluate(kCanvasDigest).get<std::string>() != after);

  // Touch: one finger orbits, two fingers spreading apart zoom in (the page reads pointer events, which
  // the browser makes from these touch points).
  browser.call("Emulation.setTouchEmulationEnabled", {{"enabled", true}, {"maxTouchPoints", 2}});
  const auto touch = [&](const std::string& type, const std::vector<std::pair<int, int>>& points) {
    nlohmann::json list = nlohmann::json::array();
    for (std::size_t i = 0; i < points.size(); ++i)
      list.push_back({{"x", points[i].first}, {"y", points[i].second}, {"id", int(i)}});
    browser.call("Input.dispatchTouchEvent", {{"type", type}, {"touchPoints", list}});
  };
  const double azimuth = browser.evaluate("window.nerfclViewer.azimuth").get<double>();
  touch("touchStart", {{300, 320}});
  for (int i = 1; i <= 8; ++i) touch("touchMove", {{300 + 12 * i, 320}});
  touch("touchEnd", {});
  CHECK(browser.evaluate("window.nerfclViewer.azimuth").get<double>() != azimuth);
  const double before_pinch = browser.evaluate("window.nerfclViewer.radius").get<double>();
  touch("touchStart", {{280, 320}, {320, 320}});
  for (int i = 1; i <= 8; ++i) touch("touchMove", {{280 - 10 * i, 320}, {320 + 10 * i, 320}});
  touch("touchEnd", {});
  CHECK(browser.evaluate("window.nerfclViewer.radius").get<double>() < before_pinch);
  const int frames_touched = browser.evaluate("window.nerfclViewer.frames").get<int>();
  REQUIRE(wait_until(browser,
                     "window.nerfclViewer.frames > " + std::to_string(frames_touched) +
                         " || (!window.nerfclViewer.lastFrame.coarse && !window.nerfclViewer.inFlight &&"
                         " !window.nerfclViewer.interacting)",
                     120));
  browser.call("Emulation.setTouchEmulationEnabled", {{"enabled", false}});

  // Depth mode: a click on the radio button renders the depth picture.
  const std::string zoomed = browser.evaluate(kCanvasDigest).get<std::string>();
  browser.evaluate("document.querySelector('input[value=depth]').click()");
  REQUIRE(wait_until(browser, "window.nerfclViewer.lastFrame.key.includes('\"mode\":\"depth\"')", 120));
  CHECK(browser.evaluate(kCanvasDigest).get<std::string>() != zoomed);
  if (other_model) return;

  // A training view's preset at its own size: the canvas holds exactly the pixels `nerfcl render`
  // wrote for that view (the page sends the preset's pose and intrinsics unchanged; PNG and canvas are
  // lossless; an untagged PNG is drawn as sRGB without conversion).
  browser.evaluate("document.querySelector('input[value=color]').click()");
  browser.evaluate(R"((() => {
    const select = document.getElementById("preset");
    select.value = [...select.options].find((o) => o.text === "test/r_0").value;
    select.dispatchEvent(new Event("change"));
    const slider = document.getElementById("resolution");
    slider.value = "50";
    slider.dispatchEvent(new Event("input"));
  })())");
  REQUIRE(wait_until(browser,
                     "window.nerfclViewer.lastFrame.key.includes('\"mode\":\"color\"') && "
                     "window.nerfclViewer.lastFrame.width === 50 && window.nerfclViewer.presetPose && "
                     "!window.nerfclViewer.inFlight",
                     120));
  const nlohmann::json pixels = browser.evaluate(R"((() => {
    const c = document.getElementById("frame");
    return Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data);
  })())");
  const Image written = read_image((trained_viewer_model().renders / "r_0.png").string());
  REQUIRE(written.width == 50);
  REQUIRE(pixels.size() == std::size_t(50 * 50 * 4));
  int differing = 0;
  for (std::size_t p = 0; p < 50 * 50; ++p)
    for (int c = 0; c < 3; ++c)
      differing += pixels[p * 4 + c].get<int>() != int(std::lround(written.data[p * 3 + c] * 255.0f));
  CHECK(differing == 0);
}
