// `leman view --listen PATH`: the modeler takes messages from other processes over a Unix domain
// socket, one JSON object per line, and answers each with one JSON line. The socket is served on
// its own threads; the messages are handled on the window's thread between frames (take()).
#pragma once
#include <atomic>
#include <future>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace leman::app {

/// What one connection may do. A client past a limit gets an error line; the others never wait
/// for it.
struct ListenLimits {
  size_t max_line = size_t(1) << 20;  ///< longest message (bytes); a longer one closes its connection
  int max_clients = 16;               ///< connections at once; one more is refused with a reply
  double idle_seconds = 300;          ///< a connection silent this long is closed, with a reply
  int max_rate = 200;                 ///< messages a second per connection; the rest get an error
  double send_seconds = 10;           ///< a reply the client does not read within this ends it
};

class Listener {
 public:
  /// Listens at `path`. A stale socket there is replaced; a socket another process still serves,
  /// or any other file, is refused (Error).
  explicit Listener(const std::string& path, const ListenLimits& limits = {});
  ~Listener();  ///< answers what is pending, closes the connections and removes the socket
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;

  struct Request {
    std::string line;                ///< the message, without its newline
    std::string origin;              ///< "PATH:client N:line M", for messages
    std::promise<std::string> reply; ///< one JSON line to send back (without newline)
  };
  /// The messages received since the last call, in order of arrival.
  std::vector<std::unique_ptr<Request>> take();

  const std::string& path() const { return path_; }
  const ListenLimits& limits() const { return limits_; }

 private:
  struct Client {
    std::thread thread;
    std::atomic<bool> done{false};
  };
  void accept_loop();
  void serve(int fd, int client, std::atomic<bool>& done);

  std::string path_;
  ListenLimits limits_;
  int listen_fd_ = -1;
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  std::vector<std::unique_ptr<Request>> pending_;
  std::list<Client> clients_;  // the acceptor's; finished ones are joined as it goes
  std::thread acceptor_;
};

}  // namespace leman::app
