#include "app/viewer/listen.h"

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace leman::app {
namespace {

// Writes all of `data`; false when the peer has gone.
bool send_all(int fd, const std::string& data) {
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::send(fd, data.data() + done, data.size() - done, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += size_t(n);
  }
  return true;
}

// Valid UTF-8 whatever `what` quotes (a path, a client's bytes): never throws.
std::string error_reply(const std::string& what) {
  return nlohmann::json{{"ok", false}, {"error", what}}.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// True when a process accepts connections at `path` (a live socket, not one left behind).
bool served(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  const bool live = ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0;
  ::close(fd);
  return live;
}

}  // namespace

Listener::Listener(const std::string& path, const ListenLimits& limits) : path_(path), limits_(limits) {
  sockaddr_un addr{};
  check(!path.empty() && path.size() < sizeof(addr.sun_path),
        "--listen: the socket path must be 1 to " + std::to_string(sizeof(addr.sun_path) - 1) + " bytes long");
  struct stat st;
  if (::lstat(path.c_str(), &st) == 0) {
    check(S_ISSOCK(st.st_mode), path + ": exists and is not a socket; refusing to replace it");
    check(!served(path), path + ": another process is listening there; refusing to take its socket");
    ::unlink(path.c_str());  // a socket left by a session that ended
  }
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  check(listen_fd_ >= 0, path + ": cannot create a socket (" + std::strerror(errno) + ")");
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 || ::listen(listen_fd_, 16) != 0) {
    const std::string why = std::strerror(errno);
    ::close(listen_fd_);
    throw Error(path + ": cannot listen (" + why + ")");
  }
  acceptor_ = std::thread([this] { accept_loop(); });
}

Listener::~Listener() {
  {
    std::lock_guard<std::mutex> lock(mutex_);  // no request is queued after this
    stop_ = true;
  }
  if (acceptor_.joinable()) acceptor_.join();
  // Connections waiting for an answer get one, then every client thread sees stop_ and ends.
  for (auto& r : take()) r->reply.set_value(error_reply("the modeler is closing"));
  for (auto& c : clients_) c.thread.join();
  ::close(listen_fd_);
  ::unlink(path_.c_str());
}

std::vector<std::unique_ptr<Listener::Request>> Listener::take() {
  std::lock_guard<std::mutex> lock(mutex_);
  return std::move(pending_);
}

void Listener::accept_loop() {
  int next_client = 0;
  while (!stop_) {
    pollfd p{listen_fd_, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd < 0) continue;
    for (auto it = clients_.begin(); it != clients_.end();) {
      if (it->done) {
        it->thread.join();
        it = clients_.erase(it);
      } else {
        ++it;
      }
    }
    if (clients_.size() >= size_t(limits_.max_clients)) {
      // Refused at once, with a reason: the clients already connected are not slowed down, and
      // idle ones are closed in time (limits_.idle_seconds), freeing their places.
      timeval tv{1, 0};
      ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
      send_all(fd, error_reply(path_ + ": too many connections (at most " + std::to_string(limits_.max_clients) +
                               "); try again later") + "\n");
      ::close(fd);
      continue;
    }
    // A client that stops reading its replies cannot hold its thread (and the modeler's exit)
    // forever: a send that waits this long fails and ends the connection.
    timeval tv{long(limits_.send_seconds), long((limits_.send_seconds - std::floor(limits_.send_seconds)) * 1e6)};
    ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
    const int client = ++next_client;
    Client& c = clients_.emplace_back();
    c.thread = std::thread([this, fd, client, &c] { serve(fd, client, c.done); });
  }
}

void Listener::serve(int fd, int client, std::atomic<bool>& done) {
  const std::string who = path_ + ":client " + std::to_string(client);
  std::string buffer;
  int lineno = 0;
  char chunk[65536];
  bool open = true;
  double last = now_seconds(), window = last;
  int in_window = 0;
  while (open && !stop_) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) {
      if (now_seconds() - last > limits_.idle_seconds) {
        send_all(fd, error_reply(who + ": no message for " + std::to_string(long(limits_.idle_seconds)) +
                                 " s; closing the connection") + "\n");
        break;
      }
      continue;
    }
    const ssize_t n = ::recv(fd, chunk, sizeof(chunk), 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    last = now_seconds();
    buffer.append(chunk, size_t(n));
    size_t start = 0, nl;
    while (open && (nl = buffer.find('\n', start)) != std::string::npos) {
      std::string line = buffer.substr(start, nl - start);
      start = nl + 1;
      ++lineno;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (line.find_first_not_of(" \t") == std::string::npos) continue;
      const std::string origin = who + ":" + std::to_string(lineno);
      if (line.size() > limits_.max_line) {
        send_all(fd, error_reply(origin + ": a message longer than " + std::to_string(limits_.max_line) +
                                 " bytes; closing the connection") + "\n");
        open = false;
        break;
      }
      // At most max_rate messages a second reach the window's thread from one connection.
      const double t = now_seconds();
      if (t - window >= 1.0) {
        window = t;
        in_window = 0;
      }
      if (++in_window > limits_.max_rate) {
        open = send_all(fd, error_reply(origin + ": more than " + std::to_string(limits_.max_rate) +
                                        " messages a second; this one was not handled") + "\n");
        continue;
      }
      auto req = std::make_unique<Request>();
      req->line = std::move(line);
      req->origin = origin;
      std::future<std::string> answer = req->reply.get_future();
      bool queued = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (!stop_) {
          pending_.push_back(std::move(req));
          queued = true;
        }
      }
      // The window's thread answers between frames (or the destructor, when closing).
      std::string reply;
      try {
        reply = queued ? answer.get() : error_reply("the modeler is closing");
      } catch (const std::future_error&) {  // a request dropped unanswered: still one line back
        reply = error_reply(origin + ": the message was not answered");
      }
      open = send_all(fd, reply + "\n");
      last = now_seconds();
    }
    buffer.erase(0, start);
    if (open && buffer.size() > limits_.max_line) {
      send_all(fd, error_reply(who + ": a message longer than " + std::to_string(limits_.max_line) +
                               " bytes; closing the connection") + "\n");
      break;
    }
  }
  ::close(fd);
  done = true;
}

}  // namespace leman::app
