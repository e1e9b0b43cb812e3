// `nerfcl view` as a user's browser meets it, over real HTTP to a real child process: frames equal
// `nerfcl render`'s pixels for the same pose, bad requests get 4xx and leave the server answering, one
// frame renders at a time with the newest request of a client winning, and a run in progress is followed
// checkpoint by checkpoint without ever loading a torn one.
#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <csignal>
#include <future>
#include <nlohmann/json.hpp>
#include <thread>

#include "nerfcl/data/image_io.h"
#include "support/test_context.h"
#include "view/viewer_fixture.h"

using namespace nerfcl;
using namespace nerfcl::testing;
namespace fs = std::filesystem;

TEST_CASE("a viewer frame has the pixels `nerfcl render` writes for the same pose", "[view][server]") {
  const ViewerModel& trained = trained_viewer_model();
  ViewerProcess viewer(trained.model);
  httplib::Client client("127.0.0.1", viewer.port());
  client.set_read_timeout(120);
  const nlohmann::json info = get_json(client, "/api/info");
  CHECK(info.at("model").at("ready") == true);
  CHECK(info.at("model").at("step") == 60);
  CHECK(info.at("model").at("type") == "hash");
  CHECK(info.at("cameras").at("source") == "cameras.json");
  // Presets are every train view and the test views the run loaded (2), in that order.
  const nlohmann::json& views = info.at("cameras").at("views");
  CHECK(views.size() == 100 + 2);
  const nlohmann::json& view = find_view(info, "test/r_0");

  // Same model, pose, intrinsics and chunking (the training batch) as `nerfcl render`, and the same
  // 8-bit rounding: the frames must be identical to the files, value for value (no tolerance: any
  // difference means the viewer renders another camera or another model).
  for (const auto& [mode, suffix] : std::vector<std::pair<std::string, std::string>>{
           {"color", ".png"}, {"depth", "_depth.png"}, {"opacity", "_acc.png"}}) {
    INFO("mode " << mode);
    const httplib::Result frame = client.Get(frame_query(view, "&mode=" + mode));
    REQUIRE(frame);
    REQUIRE(frame->status == 200);
    CHECK(frame->get_header_value("Content-Type") == "image/png");
    CHECK(frame->get_header_value("X-Nerfcl-Step") == "60");
    const Image served = decode_image(frame->body, "the served frame");
    const Image written = read_image((trained.renders / ("r_0" + suffix)).string());
    REQUIRE(served.width == written.width);
    REQUIRE(served.height == written.height);
    REQUIRE(served.channels == written.channels);
    std::size_t differing = 0;
    for (std::size_t i = 0; i < served.data.size(); ++i) differing += served.data[i] != written.data[i];
    CHECK(differing == 0);
  }
  // A JPEG frame decodes to the same picture within JPEG's loss (quality 90: mean error < 2/255).
  const httplib::Result jpeg = client.Get(frame_query(view, "&format=jpg"));
  REQUIRE(jpeg);
  REQUIRE(jpeg->status == 200);
  CHECK(jpeg->get_header_value("Content-Type") == "image/jpeg");
  const Image lossy = decode_image(jpeg->body, "the JPEG frame");
  const Image exact = read_image((trained.renders / "r_0.png").string());
  REQUIRE(lossy.data.size() == exact.data.size());
  double error = 0;
  for (std::size_t i = 0; i < exact.data.size(); ++i) error += std::fabs(lossy.data[i] - exact.data[i]);
  CHECK(error / double(exact.data.size()) < 2.0 / 255.0);
  const ChildEnd end = viewer.stop();
  INFO("the viewer " << end);
  CHECK(end.exited_with(128 + SIGTERM));  // its handler stops serving and exits 143; no death by the signal
}

TEST_CASE("bad requests get a 4xx with a message and the viewer keeps answering", "[view][server]") {
  const ViewerModel& trained = trained_viewer_model();
  ViewerProcess viewer(trained.model);
  httplib::Client client("127.0.0.1", viewer.port());
  client.set_read_timeout(60);
  const nlohmann::json view = find_view(get_json(client, "/api/info"), "test/r_0");
  const std::string good = frame_query(view);
  const std::string pose = good.substr(good.find("pose=") + 5, good.find('&') - good.find("pose=") - 5);
  struct Case {
    std::string path;
    int status;
  };
  const std::vector<Case> cases = {
      {"/api/frame", 400},                                                              // no parameters
      {"/api/frame?pose=nan,0,0,0,0,1,0,0,0,0,1,0&width=10&height=10&fx=10", 400},      // NaN
      {"/api/frame?pose=inf,0,0,0,0,1,0,0,0,0,1,0&width=10&height=10&fx=10", 400},      // infinity
      {"/api/frame?pose=" + pose + "&width=100000&height=100000&fx=10", 400},           // absurd size
      {"/api/frame?pose=" + pose + "&width=0&height=10&fx=10", 400},                    // empty frame
      {"/api/frame?pose=" + pose + "&width=10&height=10&fx=-1", 400},                   // negative focal
      {"/api/frame?pose=" + pose + "&width=10&height=10&fx=10&mode=normals", 400},      // unknown mode
      {"/api/frame?pose=" + pose + "&width=10&height=10&fx=10&width=20", 400},          // repeated
      {"/api/frame?pose=" + pose + "&width=10&height=10&fx=10&file=/etc/passwd", 400},  // unknown
      {"/api/frame?pose=2,0,0,0,0,1,0,0,0,0,1,0&width=10&height=10&fx=10", 400},        // not a rotation
      {"/config.json", 404},                                                            // the model folder
      {"/checkpoint.bin", 404},                                                         // is not served,
      {"/../config.json", 404},                                                         // by no path
      {"/%2e%2e/%2e%2e/etc/passwd", 404},
      {"/api/frame/../../config.json", 404},
      {"/viewer.js/../../config.json", 404},
      {"/" + std::string(9000, 'a'), 414},  // request line beyond cpp-httplib's 8 KiB limit
  };
  for (const Case& c : cases) {
    INFO("GET " << c.path.substr(0, 120));
    const httplib::Result result = client.Get(c.path);
    REQUIRE(result);
    CHECK(result->status == c.status);
    CHECK_FALSE(result->body.empty());  // every refusal says why
    CHECK(client.Get("/api/info")->status == 200);
  }
  // Route patterns are regular expressions in cpp-httplib: paths that match "/index.html" or
  // "/viewer.js" only through an unescaped dot must not reach the page's handlers.
  for (const char* path : {"/indexXhtml", "/viewer_js", "/index.htm", "/viewer.jsx"}) {
    INFO("GET " << path);
    const httplib::Result result = client.Get(path);
    REQUIRE(result);
    CHECK(result->status == 404);
  }
  // A request naming another host (DNS rebinding: a web page's own domain resolved to 127.0.0.1) or
  // sent cross-site is refused.
  const httplib::Result rebound = client.Get("/api/info", httplib::Headers{{"Host", "attacker.example"}});
  REQUIRE(rebound);
  CHECK(rebound->status == 403);
  const httplib::Result cross = client.Get("/api/info", httplib::Headers{{"Sec-Fetch-Site", "cross-site"}});
  REQUIRE(cross);
  CHECK(cross->status == 403);
  // A client that hangs up while its frame renders (a tab closed mid-request): the server's writes to it
  // fail and it must go on serving. (`nerfcl view` also ignores SIGPIPE, which Debian's cpp-httplib does
  // not suppress; this sequence did not raise one here, so the test checks survival, not that line.)
  {
    const int socket_fd = ::socket(AF_INET, SOCK_STREAM, 0);
    REQUIRE(socket_fd >= 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<std::uint16_t>(viewer.port()));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    REQUIRE(::connect(socket_fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0);
    const std::string request = "GET " + sized_query(view, 512, "") +
                                " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(viewer.port()) + "\r\n\r\n";
    REQUIRE(::send(socket_fd, request.data(), request.size(), 0) == ssize_t(request.size()));
    ::close(socket_fd);
  }
  // A frame waits for the device, so the 512^2 frame has rendered by then; its write follows the handler.
  CHECK(client.Get(good)->status == 200);
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  CHECK(viewer.running());
  CHECK(client.Get("/api/info")->status == 200);
  // Methods other than GET, and a body where none is taken.
  const httplib::Result post = client.Post("/api/frame", "x=1", "application/x-www-form-urlencoded");
  REQUIRE(post);
  CHECK(post->status == 405);
  const httplib::Result big = client.Post("/api/info", std::string(1 << 20, 'x'), "text/plain");
  REQUIRE((!big || (big->status >= 400 && big->status < 500)));
  // Bytes that are not HTTP at all, on a raw connection.
  {
    httplib::Client raw("127.0.0.1", viewer.port());
    (void)raw.Get("/\x01\x02 HTTP/9.9\r\n\r\n");
  }
  const nlohmann::json stats = get_json(client, "/api/stats");
  CHECK(stats.at("bad").get<int>() >= 9);
  CHECK(stats.at("frames") == 2);  // only the hung-up client's frame and one good frame reached the device
  const httplib::Result frame = client.Get(good);
  REQUIRE(frame);
  CHECK(frame->status == 200);
  CHECK(viewer.running());
}

TEST_CASE("one frame renders at a time; a client's stale request is dropped, not queued", "[view][server]") {
  const ViewerModel& trained = trained_viewer_model();
  ViewerProcess viewer(trained.model, "--threads 12");
  httplib::Client info_client("127.0.0.1", viewer.port());
  const nlohmann::json view = find_view(get_json(info_client, "/api/info"), "test/r_0");
  const auto get = [&](const std::string& path) {
    httplib::Client client("127.0.0.1", viewer.port());
    client.set_read_timeout(300);
    const httplib::Result result = client.Get(path);
    return result ? result->status : -1;
  };
  // A long frame keeps the device busy while the rest arrive (~1.3 s later): 1024^2 pixels take ~8 s on
  // this CPU; a GPU gets the largest frame the viewer takes, 2048^2 (4M rays).
  const int slow_side = testing::test_context().info().is_cpu() ? 1024 : 2048;
  auto slow = std::async(std::launch::async, get, sized_query(view, slow_side, "&client=a&seq=1"));
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  // Client a moves twice: request 2 waits for the device, request 3 supersedes it.
  auto stale = std::async(std::launch::async, get, sized_query(view, 64, "&client=a&seq=2"));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto newest = std::async(std::launch::async, get, sized_query(view, 64, "&client=a&seq=3"));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  // An older request of a client that already asked for a newer one is refused at once.
  CHECK(get(sized_query(view, 64, "&client=a&seq=1")) == 409);
  // Three other clients at once: two more may wait (4 waiters at most), the third is refused busy.
  std::vector<std::future<int>> others;
  for (const char* client : {"b", "c", "d"})
    others.push_back(
        std::async(std::launch::async, get, sized_query(view, 64, std::string("&client=") + client + "&seq=1")));
  CHECK(slow.get() == 200);
  CHECK(stale.get() == 409);
  CHECK(newest.get() == 200);
  int ok = 0, busy = 0;
  for (auto& other : others) {
    const int status = other.get();
    ok += status == 200;
    busy += status == 503;
  }
  CHECK(ok == 2);
  CHECK(busy == 1);
  const nlohmann::json stats = get_json(info_client, "/api/stats");
  CHECK(stats.at("frames") == 1 + 1 + 2);
  CHECK(stats.at("superseded") == 2);
  CHECK(stats.at("busy") == 1);
  CHECK(stats.at("most_concurrent_renders") == 1);
}

TEST_CASE("the viewer follows a run in progress and never loads a torn checkpoint", "[view][server][live]") {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_test_viewer_live_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  // Started on an empty folder: nothing to render until the run writes its config and a checkpoint.
  ViewerProcess viewer(dir);
  httplib::Client client("127.0.0.1", viewer.port());
  client.set_read_timeout(120);
  nlohmann::json info = get_json(client, "/api/info");
  CHECK(info.at("model").at("ready") == false);
  CHECK_THAT(info.at("model").at("status").get<std::string>(), Catch::Contains("waiting for config.json"));
  const std::string pose = "1,0,0,0,0,0,-1,-4,0,1,0,0";
  const std::string query = "/api/frame?pose=" + pose + "&width=50&height=50&fx=69.4444427";
  const httplib::Result early = client.Get(query);
  REQUIRE(early);
  CHECK(early->status == 503);
  CHECK_THAT(early->body, Catch::Contains("no model to render yet"));

  const std::string train = "train --data " + std::string(NERFCL_SOURCE_DIR) +
                            "/data/lego_100 --downscale 2 --time-budget 0 --eval-every 0 --eval-every-seconds 0 "
                            "--max-test-views 1 --checkpoint-every 20 --out " +
                            dir.string();
  const auto wait_for_step = [&](int step) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (std::chrono::steady_clock::now() < deadline) {
      info = get_json(client, "/api/info");
      if (info.at("model").at("step") == step) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  };
  CommandResult run = run_nerfcl(train + " --steps 40");
  INFO(run.output);
  REQUIRE(run.exit_code == 0);
  REQUIRE(wait_for_step(40));
  const httplib::Result first = client.Get(query);
  REQUIRE(first);
  REQUIRE(first->status == 200);
  CHECK(first->get_header_value("X-Nerfcl-Step") == "40");

  // The run goes on (a resume to step 80): the viewer, never restarted, shows the new weights.
  run = run_nerfcl(train + " --steps 80 --resume");
  INFO(run.output);
  REQUIRE(run.exit_code == 0);
  REQUIRE(wait_for_step(80));
  const std::uint64_t reloads = info.at("model").at("reloads").get<std::uint64_t>();
  CHECK(reloads >= 2);
  const httplib::Result second = client.Get(query);
  REQUIRE(second);
  REQUIRE(second->status == 200);
  CHECK(second->get_header_value("X-Nerfcl-Step") == "80");
  CHECK(second->body != first->body);

  // A trainer killed halfway through writing its next checkpoint leaves a torn temporary file: the
  // viewer keeps step 80 (it never opens the temporary) and goes on serving it.
  run = run_command("NERFCL_FAULT_INJECT=mid-write:1 " + std::string(NERFCL_BINARY) + " " + train +
                    " --steps 120 --resume");
  CHECK(run.exit_code != 0);
  bool torn = false;
  for (const auto& entry : fs::directory_iterator(dir))
    torn = torn || entry.path().filename().string().find(".tmp.") != std::string::npos;
  CHECK(torn);
  info = get_json(client, "/api/info");
  CHECK(info.at("model").at("step") == 80);
  CHECK(info.at("model").at("reloads").get<std::uint64_t>() == reloads);
  const httplib::Result third = client.Get(query);
  REQUIRE(third);
  CHECK(third->status == 200);
  CHECK(third->body == second->body);
  viewer.stop();
  fs::remove_all(dir);
}
