// `nerfcl view` under load, over real HTTP on 127.0.0.1: sixteen clients sending good frame requests
// mixed with malformed and oversized ones get the right frame or a 4xx for each, the server's memory
// stays bounded and it still answers afterwards; and a checkpoint replaced 20 times while frames render
// never shows a torn model. No check depends on timing: a valid request refused as busy (503, more than
// four waiting for the device) is asked again, and the replacements wait for requests, not clocks.
#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <csignal>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "support/test_context.h"
#include "view/viewer_fixture.h"

using namespace nerfcl;
using namespace nerfcl::testing;
namespace fs = std::filesystem;

namespace {
// A /proc/PID/status field in KiB (VmHWM: the peak resident set; VmRSS: the current one).
std::size_t status_kib(pid_t pid, const std::string& field) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind(field + ":", 0) == 0) return std::stoul(line.substr(field.size() + 1));
  FAIL("no " << field << " in /proc/" << pid << "/status");
  return 0;
}

// The status code of a raw request (bytes that need not be HTTP) on a fresh connection; -1 for none.
int raw_status(int port, const std::string& bytes) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval timeout{30, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  int status = -1;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL) == ssize_t(bytes.size())) {
    char reply[64] = {};
    const ssize_t got = ::recv(fd, reply, sizeof(reply) - 1, 0);
    if (got >= 12 && std::string(reply, 5) == "HTTP/") status = std::atoi(reply + 9);
  }
  ::close(fd);
  return status;
}

// GET path until it is not refused as busy (503 while four requests wait for the device); the last answer.
httplib::Result get_past_busy(httplib::Client& client, const std::string& path, std::atomic<int>& busy) {
  for (;;) {
    httplib::Result result = client.Get(path);
    if (!result || result->status != 503 || result->body.rfind("busy", 0) != 0) return result;
    ++busy;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

// Failures seen by client threads (Catch2's assertions are not thread-safe): checked by the test's thread.
class Failures {
 public:
  void add(const std::string& what) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (list_.size() < 20) list_.push_back(what);
    ++count_;
  }
  std::size_t count() const { return count_; }
  std::string text() const {
    std::string all;
    for (const std::string& f : list_) all += f + "\n";
    return all;
  }

 private:
  std::mutex mutex_;
  std::vector<std::string> list_;
  std::atomic<std::size_t> count_{0};
};
}  // namespace

TEST_CASE("16 clients with good, malformed and oversized requests: a frame or a 4xx each, bounded memory",
          "[view][server][load]") {
  const ViewerModel& trained = trained_viewer_model();
  ViewerProcess viewer(trained.model);
  httplib::Client client("127.0.0.1", viewer.port());
  client.set_read_timeout(120);
  const nlohmann::json view = find_view(get_json(client, "/api/info"), "test/r_0");
  // Every good request asks for test/r_0 at 16 x 16: 640 of them take seconds, and each must come back
  // as this very PNG (the same model and pose render the same bytes).
  const std::string good = sized_query(view, 16, "");
  const httplib::Result first = client.Get(good);
  REQUIRE(first);
  REQUIRE(first->status == 200);
  const std::string expected = first->body;
  // Memory once the first frame has built the programs and buffers a frame needs.
  const std::size_t rss_before = status_kib(viewer.pid(), "VmRSS");

  const std::string pose = good.substr(good.find("pose=") + 5, good.find('&') - good.find("pose=") - 5);
  const std::string host = "Host: 127.0.0.1:" + std::to_string(viewer.port()) + "\r\n";
  struct Bad {
    const char* what;
    std::function<int(httplib::Client&)> send;  // the status it got (-1: no answer)
    int status;
  };
  const auto get = [](const std::string& path) {
    return [path](httplib::Client& c) {
      const httplib::Result r = c.Get(path);
      return r ? r->status : -1;
    };
  };
  const std::vector<Bad> bad = {
      {"NaN in the pose", get("/api/frame?pose=nan,0,0,0,0,1,0,0,0,0,1,0&width=10&height=10&fx=10"), 400},
      {"an empty frame", get("/api/frame?pose=" + pose + "&width=0&height=10&fx=10"), 400},
      {"an absurd size", get("/api/frame?pose=" + pose + "&width=100000&height=100000&fx=10"), 400},
      {"an unknown mode", get("/api/frame?pose=" + pose + "&width=10&height=10&fx=10&mode=normals"), 400},
      {"a repeated parameter", get("/api/frame?pose=" + pose + "&width=10&height=10&fx=10&width=20"), 400},
      {"a path out of the page", get("/%2e%2e/%2e%2e/etc/passwd"), 404},
      {"a request line over 8 KiB", get("/api/frame?pose=" + std::string(9000, '1')), 414},
      {"a POST",
       [](httplib::Client& c) {
         const httplib::Result r = c.Post("/api/frame", "x=1", "application/x-www-form-urlencoded");
         return r ? r->status : -1;
       },
       405},
      {"a body over 4 KiB",
       [&](httplib::Client&) {
         return raw_status(viewer.port(), "POST /api/info HTTP/1.1\r\n" + host +
                                              "Content-Length: 65536\r\nContent-Type: text/plain\r\n\r\n" +
                                              std::string(65536, 'x'));
       },
       413},
      {"bytes that are not HTTP",
       [&](httplib::Client&) { return raw_status(viewer.port(), "\x01\x02\x03 garbage\r\n\r\n"); }, 400},
  };

  // 16 clients x 50 requests; every fifth is a bad one (10 per client: each kind once, in turn).
  constexpr int kClients = 16, kRequests = 50;
  std::atomic<int> frames{0}, refused{0}, busy{0};
  Failures failures;
  std::vector<std::thread> clients;
  const auto start = std::chrono::steady_clock::now();
  for (int c = 0; c < kClients; ++c)
    clients.emplace_back([&, c] {
      httplib::Client mine("127.0.0.1", viewer.port());
      mine.set_read_timeout(120);
      for (int r = 0; r < kRequests; ++r) {
        const std::string label = "client " + std::to_string(c) + " request " + std::to_string(r);
        if (r % 5 == 4) {
          const Bad& b = bad[static_cast<std::size_t>(c + r / 5) % bad.size()];
          const int status = b.send(mine);
          if (status == b.status)
            ++refused;
          else
            failures.add(label + " (" + b.what + "): status " + std::to_string(status) + ", expected " +
                         std::to_string(b.status));
          continue;
        }
        const httplib::Result result = get_past_busy(mine, good, busy);
        if (result && result->status == 200 && result->body == expected)
          ++frames;
        else
          failures.add(label + ": " +
                       (result ? "status " + std::to_string(result->status) + " " + result->body.substr(0, 80) +
                                     " (or another picture)"
                               : std::string("no answer")));
      }
    });
  for (std::thread& t : clients) t.join();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::size_t peak = status_kib(viewer.pid(), "VmHWM");
  WARN("load: " << frames << " frames, " << refused << " refusals, " << busy << " busy answers asked again, in "
                << seconds << " s; viewer memory " << rss_before / 1024 << " MiB before, peak " << peak / 1024
                << " MiB");
  INFO(failures.text());
  CHECK(failures.count() == 0);
  CHECK(frames == kClients * kRequests * 4 / 5);
  CHECK(refused == kClients * kRequests / 5);
  // Bounded memory: at most 16 connections are served or queued at once (--threads 8, a queue of 16),
  // each holding a 16 x 16 frame and a request of at most 8 KiB + 4 KiB; the 64 KiB body is refused
  // unread. Measured: the peak stayed within ~10 MiB of the resident set before the load (allocator
  // arenas of the server's threads); 64 MiB is room for that and catches a leak per request (800
  // requests leaking a 16 x 16 frame and its PNG each would add ~2 MiB; the queue unbounded would hold
  // every pending connection).
  CHECK(peak < rss_before + 64 * 1024);

  // Still serving: the description, the same frame, the counters.
  REQUIRE(viewer.running());
  CHECK(get_json(client, "/api/info").at("model").at("step") == 60);
  const httplib::Result after = client.Get(good);
  REQUIRE(after);
  CHECK(after->status == 200);
  CHECK(after->body == expected);
  const nlohmann::json stats = get_json(client, "/api/stats");
  CHECK(stats.at("frames") == 1 + frames + 1);
  // Each client sent each bad kind once; the frame service itself refused the first four kinds (the
  // repeated parameter is refused before it, the rest by HTTP).
  CHECK(stats.at("bad") == kClients * 4);
  CHECK(stats.at("most_concurrent_renders") == 1);
  const ChildEnd end = viewer.stop();
  INFO("the viewer " << end);
  CHECK(end.exited_with(128 + SIGTERM));
}

TEST_CASE("a checkpoint replaced 20 times while frames render: each frame is one whole model's",
          "[view][server][live]") {
  const ViewerModel& trained = trained_viewer_model();
  const fs::path root = fs::temp_directory_path() / ("nerfcl_test_viewer_swap_" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  // Two checkpoints of one run: the fixture's (step 60) and 10 steps on (a resumed copy, step 70).
  const fs::path later = root / "later";
  fs::copy(trained.model, later, fs::copy_options::recursive);
  const CommandResult resumed =
      run_nerfcl("train --out " + later.string() + " --resume --steps 70 --eval-every 0 --no-progress");
  INFO(resumed.output);
  REQUIRE(resumed.exit_code == 0);
  const std::map<int, Checkpoint> models = {{60, load_checkpoint((trained.model / kCheckpointFile).string())},
                                            {70, load_checkpoint((later / kCheckpointFile).string())}};
  REQUIRE(models.at(70).meta.at("step") == 70);

  // The live folder: the run's config and cameras, and checkpoints written as the trainer writes them
  // (save_checkpoint: a durable temporary, the current file to the previous copy, the rename).
  const fs::path live = root / "live";
  fs::create_directories(live);
  for (const char* file : {kConfigFile, "cameras.json"}) fs::copy_file(trained.model / file, live / file);
  const std::string checkpoint = (live / kCheckpointFile).string();
  save_checkpoint(checkpoint, models.at(60));
  ViewerProcess viewer(live);
  httplib::Client client("127.0.0.1", viewer.port());
  client.set_read_timeout(120);
  const std::string query = sized_query(find_view(get_json(client, "/api/info"), "test/r_0"), 24, "");
  // Each model's frame (a frame request reloads a changed checkpoint before it renders).
  std::map<int, std::string> frame_of;
  for (const int step : {60, 70}) {
    if (step == 70) save_checkpoint(checkpoint, models.at(70));
    const httplib::Result frame = client.Get(query);
    REQUIRE(frame);
    REQUIRE(frame->status == 200);
    REQUIRE(frame->get_header_value("X-Nerfcl-Step") == std::to_string(step));
    frame_of[step] = frame->body;
  }
  REQUIRE(frame_of.at(60) != frame_of.at(70));

  // Replacement k (1..20) writes step 60's checkpoint for odd k, 70's for even k. epoch is 2k - 1 while
  // replacement k is written and 2k once it is. Any frame must be one of the two whole models (a torn or
  // mixed one is a third picture); one whose request was sent and answered within one even epoch must
  // be that replacement's model. The next replacement waits until a request sent after the last one
  // was answered.
  constexpr int kReplacements = 20;
  std::atomic<int> epoch{0}, answered{-1}, busy{0};
  std::atomic<bool> done{false};
  std::atomic<int> seen60{0}, seen70{0};
  Failures failures;
  const auto model_of = [](int replacement) { return replacement % 2 == 1 ? 60 : 70; };  // 0: the step-70 frame
  std::vector<std::thread> clients;
  for (int c = 0; c < 4; ++c)
    clients.emplace_back([&] {
      httplib::Client mine("127.0.0.1", viewer.port());
      mine.set_read_timeout(120);
      while (!done) {
        const int sent = epoch.load();
        const httplib::Result frame = get_past_busy(mine, query, busy);
        const int now = epoch.load();
        if (!frame || frame->status != 200) {
          failures.add("epoch " + std::to_string(sent) + ": " +
                       (frame ? "status " + std::to_string(frame->status) : "no answer"));
          continue;
        }
        const std::string step = frame->get_header_value("X-Nerfcl-Step");
        const int shown = step == "60" ? 60 : step == "70" ? 70 : -1;
        if (shown < 0 || frame->body != frame_of.at(shown))
          failures.add("epoch " + std::to_string(sent) + ": step '" + step + "' with another picture (a torn model)");
        else if (sent == now && now % 2 == 0 && shown != model_of(now / 2))
          failures.add("epoch " + std::to_string(now) + ": step " + step + " shown, the folder holds step " +
                       std::to_string(model_of(now / 2)));
        (shown == 60 ? seen60 : seen70) += 1;
        int before = answered.load();
        while (sent > before && !answered.compare_exchange_weak(before, sent)) {
        }
      }
    });
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(300);
  bool waited_out = false;
  for (int k = 1; k <= kReplacements && !waited_out; ++k) {
    epoch = 2 * k - 1;
    save_checkpoint(checkpoint, models.at(model_of(k)));
    epoch = 2 * k;
    while (answered.load() < 2 * k && !waited_out) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      waited_out = std::chrono::steady_clock::now() > deadline;
    }
  }
  done = true;
  for (std::thread& t : clients) t.join();
  INFO(failures.text());
  CHECK_FALSE(waited_out);
  CHECK(failures.count() == 0);
  CHECK(seen60 > 0);
  CHECK(seen70 > 0);
  // Every replacement was loaded: the first model, the second, then one reload per replacement.
  const nlohmann::json info = get_json(client, "/api/info");
  CHECK(info.at("model").at("step") == model_of(kReplacements));
  CHECK(info.at("model").at("reloads").get<int>() >= 2 + kReplacements);
  viewer.stop();
  fs::remove_all(root);
}
