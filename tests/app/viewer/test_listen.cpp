// The modeler's socket without a window: the Listener's limits (a client cap that refuses at once,
// an idle timeout, a rate limit, a line limit) and its replies, with requests answered at once.
#include "app/viewer/listen.h"

#include <gtest/gtest.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "core/error.h"

using namespace leman;
using namespace leman::app;

namespace {

int connect_to(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path.c_str());
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

void send_all(int fd, const std::string& s) {
  size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::send(fd, s.data() + done, s.size() - done, MSG_NOSIGNAL);
    if (n <= 0) return;
    done += size_t(n);
  }
}

// The next line from fd within `seconds` ("" on timeout or close); `buffer` keeps the rest.
std::string read_line(int fd, std::string& buffer, double seconds = 5) {
  const auto t0 = std::chrono::steady_clock::now();
  while (buffer.find('\n') == std::string::npos) {
    const double left = seconds - std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    pollfd p{fd, POLLIN, 0};
    if (left <= 0 || ::poll(&p, 1, int(left * 1000) + 1) <= 0) return "";
    char chunk[4096];
    const ssize_t n = ::recv(fd, chunk, sizeof chunk, 0);
    if (n <= 0) return "";
    buffer.append(chunk, size_t(n));
  }
  const size_t nl = buffer.find('\n');
  const std::string l = buffer.substr(0, nl);
  buffer.erase(0, nl + 1);
  return l;
}

// A listener whose requests a thread answers at once with {"ok": true, "echo": <line>}.
struct Served {
  std::string path;
  std::unique_ptr<Listener> listener;
  std::atomic<bool> stop{false};
  std::thread answering;
  explicit Served(const ListenLimits& limits, const std::string& name) {
    path = "/tmp/leman_test_listen_" + name + ".sock";
    std::filesystem::remove(path);
    listener = std::make_unique<Listener>(path, limits);
    answering = std::thread([this] {
      while (!stop) {
        for (auto& r : listener->take())
          r->reply.set_value(nlohmann::json{{"ok", true}, {"echo", r->line}}.dump(-1, ' ', false,
                                                                                  nlohmann::json::error_handler_t::replace));
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    });
  }
  ~Served() {
    stop = true;
    answering.join();
    listener.reset();
  }
};

}  // namespace

TEST(Listen, ExtraClientsAreRefusedAtOnceAndIdleOnesClosedInTime) {
  ListenLimits limits;
  limits.max_clients = 4;
  limits.idle_seconds = 1;
  Served s(limits, "cap");
  std::vector<int> fds;
  std::vector<std::string> buffers(4);
  for (int i = 0; i < 4; ++i) {
    fds.push_back(connect_to(s.path));
    ASSERT_GE(fds.back(), 0);
    send_all(fds.back(), "{\"hello\": " + std::to_string(i) + "}\n");  // each is served
    EXPECT_NE(read_line(fds.back(), buffers[size_t(i)]).find("\"ok\":true"), std::string::npos);
  }
  const auto t0 = std::chrono::steady_clock::now();
  const int extra = connect_to(s.path);
  std::string b;
  const std::string refused = read_line(extra, b, 3);
  EXPECT_NE(refused.find("too many connections (at most 4)"), std::string::npos) << refused;
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);  // not after the idle ones
  ::close(extra);
  // Silent for a second: every one is told and closed, and a new client is served.
  for (size_t i = 0; i < fds.size(); ++i) {
    EXPECT_NE(read_line(fds[i], buffers[i], 4).find("no message for 1 s; closing the connection"), std::string::npos);
    EXPECT_EQ(read_line(fds[i], buffers[i], 2), "");
    ::close(fds[i]);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const int again = connect_to(s.path);
  send_all(again, "{\"again\": true}\n");
  std::string ab;
  EXPECT_NE(read_line(again, ab).find("\"ok\":true"), std::string::npos);
  ::close(again);
}

TEST(Listen, ABurstPastTheRateLimitIsAnsweredWithoutReachingTheWindow) {
  ListenLimits limits;
  limits.max_rate = 50;
  Served s(limits, "rate");
  const int fd = connect_to(s.path);
  std::string burst;
  for (int i = 0; i < 200; ++i) burst += "{\"n\": " + std::to_string(i) + "}\n";
  send_all(fd, burst);
  std::string b;
  int served = 0, limited = 0;
  for (int i = 0; i < 200; ++i) {
    const std::string l = read_line(fd, b);
    ASSERT_FALSE(l.empty()) << "reply " << i;
    const auto j = nlohmann::json::parse(l);
    if (j["ok"] == true) ++served;
    else if (j["error"].get<std::string>().find("more than 50 messages a second") != std::string::npos) ++limited;
  }
  EXPECT_GT(limited, 0);
  EXPECT_GE(served, 50);
  EXPECT_EQ(served + limited, 200);
  ::close(fd);
}

TEST(Listen, RepliesAreValidUtf8AndLongLinesCloseOnlyTheirConnection) {
  Served s({}, "lines");
  const int fd = connect_to(s.path);
  send_all(fd, "{\"bad\": \"\xff\xfe\"}\n");
  std::string b;
  const std::string reply = read_line(fd, b);
  EXPECT_NO_THROW(nlohmann::json::parse(reply)) << reply;  // the echo's bad bytes were replaced
  const int other = connect_to(s.path);
  send_all(fd, std::string((1 << 20) + 100, 'x') + "\n");
  EXPECT_NE(read_line(fd, b).find("longer than 1048576 bytes"), std::string::npos);
  EXPECT_EQ(read_line(fd, b), "");
  ::close(fd);
  send_all(other, "{\"still\": true}\n");
  std::string ob;
  EXPECT_NE(read_line(other, ob).find("\"ok\":true"), std::string::npos);
  ::close(other);
}

TEST(Listen, ASocketAnotherProcessServesIsNotTakenOver) {
  Served s({}, "taken");
  EXPECT_THROW(Listener(s.path), Error);
  try {
    Listener second(s.path);
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("another process is listening there"), std::string::npos) << e.what();
  }
  const int fd = connect_to(s.path);  // the first one still serves
  send_all(fd, "{}\n");
  std::string b;
  EXPECT_NE(read_line(fd, b).find("\"ok\":true"), std::string::npos);
  ::close(fd);
}
