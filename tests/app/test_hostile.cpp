// Hostile input, as an attacker would try it on every input path: each class (deep nesting, bytes
// that are not UTF-8, absurd numbers, small files that would take gigabytes, files that are not
// regular files, quadratic inputs, paths out of the scene's folder, writes that cannot happen,
// and the smaller ones) gives exit 1 or 2 with a message naming the file and the place, within
// seconds, under a 1 GB address space, and writes nothing. The modeler survives every socket and
// event case: after each, {"query": "state"} still gets an answer.
#include <gtest/gtest.h>
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "core/files.h"
#include "limited_run.h"
#include "run_process.h"

using namespace leman;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

const std::string kData = std::string(LEMAN_SOURCE_DIR) + "/data/characters";
const std::string kLeman = LEMAN_BINARY;

std::string fresh(const std::string& name) { return test::fresh_folder("leman_hostile_", name); }

// Every path under `dir` with its size: what a run must leave as it was.
std::set<std::string> listing(const std::string& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const bool regular = fs::is_regular_file(fs::symlink_status(e.path()));
    out.insert(e.path().string() + (regular ? " " + std::to_string(fs::file_size(e.path())) : ""));
  }
  return out;
}

// `command` in `dir` under 1 GB and `seconds`: a clean refusal (exit 1 or 2) whose message holds
// every one of `words`, that wrote nothing in `dir`.
void expect_command_refused(const std::string& dir, const std::string& command, const std::string& args,
                            const std::vector<std::string>& words, double seconds) {
  const auto before = listing(dir);
  const test::LimitedRun r = test::run_limited(dir, command, seconds);
  EXPECT_FALSE(r.timed_out) << args << " ran past " << seconds << " s";
  EXPECT_EQ(r.signal, 0) << args << ": killed by signal " << r.signal << "\n" << r.out.substr(0, 2000);
  EXPECT_TRUE(r.code == 1 || r.code == 2) << args << ": exit " << r.code << "\n" << r.out.substr(0, 2000);
  for (const auto& w : words) EXPECT_NE(r.out.find(w), std::string::npos) << args << ": no '" << w << "' in\n" << r.out.substr(0, 2000);
  EXPECT_LT(r.out.size(), 4000u) << args << ": the message is " << r.out.size() << " bytes";
  EXPECT_EQ(r.out.find("internal error"), std::string::npos) << r.out.substr(0, 2000);
  EXPECT_EQ(listing(dir), before) << args << " wrote something";
}

void expect_refused(const std::string& dir, const std::string& args, const std::vector<std::string>& words,
                    double seconds = 30) {
  expect_command_refused(dir, kLeman + " " + args, args, words, seconds);
}

// The modeler under Xvfb, with its own HOME and state folder beside `dir` (its recent-files list
// is not the scene folder's business).
std::string view_command(const std::string& dir, const std::string& args) {
  const std::string home = dir + ".home";
  fs::create_directories(home);
  return "HOME=" + home + " XDG_STATE_HOME=" + home + "/.state " + test::headless(kLeman + " view " + args);
}

void expect_view_refused(const std::string& dir, const std::string& args, const std::vector<std::string>& words) {
  expect_command_refused(dir, view_command(dir, args), "view " + args, words, 60);
}

json arm() { return json::parse(read_file(kData + "/arm.json")); }

std::string deep(size_t n) { return std::string(n, '[') + std::string(n, ']'); }

// A .vdb sidecar for the arm's deltoid: a small ball, plus `extra` (a far voxel, a NaN...).
std::string sidecar(const std::function<void(openvdb::FloatGrid&)>& extra) {
  openvdb::initialize();
  auto g = openvdb::FloatGrid::create(0.03f);
  g->setTransform(openvdb::math::Transform::createLinearTransform(0.01));
  g->setGridClass(openvdb::GRID_LEVEL_SET);
  g->setName("deltoid");
  auto acc = g->getAccessor();
  for (int i = -6; i <= 6; ++i)
    for (int j = -6; j <= 6; ++j)
      for (int k = -6; k <= 6; ++k) {
        const float d = float((std::sqrt(double(i * i + j * j + k * k)) - 4) * 0.01);
        if (std::abs(d) < 0.03f) acc.setValue({i, j, k}, d);
      }
  extra(*g);
  std::ostringstream out;
  openvdb::io::Stream(out).write(openvdb::GridPtrVec{g});
  return out.str();
}

// The arm with its deltoid sculpted from `bytes`, recorded with their digest (as LEMAN saves).
void write_sculpted_arm(const std::string& dir, const std::string& bytes) {
  write_file_atomic(dir + "/arm.sculpt.vdb", bytes);
  json j = arm();
  j["muscles"][0]["sculpt"] = "arm.sculpt.vdb";
  j["muscles"][0]["sculpt_digest"] = content_digest(bytes);
  write_file_atomic(dir + "/arm.json", j.dump(1));
}

}  // namespace

// 1. Deep nesting: 100 000 levels used to overflow the stack in the scene reader, the command
// layer and the event files. Each is refused at the first bracket too deep, with its place.
TEST(Hostile, DeepNestingInEveryJsonInput) {
  const std::string d = fresh("deep");
  json j = arm();
  std::string scene = j.dump();
  scene.insert(scene.rfind('}'), ",\n\"name\": " + deep(100000));
  write_file_atomic(d + "/deep.json", scene);
  expect_refused(d, "info deep.json", {"deep.json:2:72: malformed JSON (nested more than 64 levels deep"});
  write_file_atomic(d + "/arm.json", j.dump());
  write_file_atomic(d + "/deep.txt", "{\"cmd\": \"set_muscle\", \"muscle\": \"biceps\", \"axes\": " + deep(100000) + "}\n");
  expect_refused(d, "run arm.json --script deep.txt", {"deep.txt:1: malformed JSON command (column 114: nested more than 64"});
  fs::create_directories(d + "/bake");
  write_file_atomic(d + "/bake/bake.json", "{\"fps\": 24, \"frames\": " + deep(100000) + "}");
  expect_refused(d, "render arm.json --bake bake --time 0 --out x.png", {"bake/bake.json:1:", "nested more than 64"});
  write_file_atomic(d + "/deep.events", "{\"event\": \"command\", \"command\": " + std::string(100000, '{') + "}\n");
  expect_view_refused(d, "arm.json --script deep.events --exit", {"deep.events:1: malformed JSON (column", "nested"});
}

// 2. Bytes that are not UTF-8: an error with the byte offset, from every JSON input.
TEST(Hostile, BytesThatAreNotUtf8) {
  const std::string d = fresh("utf8");
  json j = arm();
  std::string scene = j.dump();
  scene.insert(scene.find("\"name\":\"arm\"") + 9, "\xc3\x28");
  write_file_atomic(d + "/bad.json", scene);
  expect_refused(d, "info bad.json", {"bad.json:1:", "malformed JSON (invalid UTF-8 at byte"});
  write_file_atomic(d + "/arm.json", j.dump());
  write_file_atomic(d + "/bad.txt", "{\"cmd\": \"set_dof\", \"joint\": \"el\xff\xfe\", \"axis\": \"z\", \"value\": 1}\n");
  expect_refused(d, "run arm.json --script bad.txt", {"bad.txt:1: malformed JSON command (column 32: invalid UTF-8 at byte 31)"});
}

// 3. Non-finite or absurd numbers where they enter: a mesh vertex at 1e308 (the pick ray Embree
// asserted on), a render time of 1e300 (it drew t = 1 and exited 0), a refine edge of 1e-300, a
// frame count written in hexadecimal.
TEST(Hostile, NonFiniteAndAbsurdNumbers) {
  const std::string d = fresh("numbers");
  json j = arm();
  write_file_atomic(d + "/arm.json", j.dump());
  std::string obj;
  for (int i = 0; i < 4; ++i) obj += i == 2 ? "v 1e308 0 0\n" : "v " + std::to_string(i) + " 0 " + std::to_string(i % 2) + "\n";
  obj += "f 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n";
  write_file_atomic(d + "/skin.obj", obj);
  j["skin"] = {{"source", "mesh"}, {"mesh", "skin.obj"}};
  write_file_atomic(d + "/far.json", j.dump());
  expect_refused(d, "info far.json", {"skin.obj:3: vertex coordinate 1e308 is more than 1e9 m from the origin"});
  expect_refused(d, "render arm.json --time 1e300 --out t.png", {"--time must be within [0, 10000000] s"});
  expect_refused(d, "refine arm.json --edge-length 1e-300 --out fine.json", {"refine: an edge length of 1e-300 m would give about"});
  expect_refused(d, "bake arm.json --out out --frames 0x10", {"--frames must be a decimal integer", "'0x10'"});
  expect_refused(d, "bake arm.json --out out --fps inf", {"--fps must be a decimal number", "'inf'"});
  write_file_atomic(d + "/far.events", "{\"event\": \"mouse_move\", \"x\": 1e308, \"y\": 10}\n");
  expect_view_refused(d, "arm.json --script far.events --exit", {"far.events:1: mouse_move: 'x' must be within"});
}

// 4. Small files that would take gigabytes: a valid 20 KB sidecar whose two voxels lie 9 000
// voxels apart, a 210 MB JSON file (it reached 7 GB before it was refused).
TEST(Hostile, SmallFilesThatWouldTakeGigabytes) {
  const std::string d = fresh("memory");
  write_sculpted_arm(d, sidecar([](openvdb::FloatGrid& g) { g.tree().setValue({9000, 9000, 9000}, -0.001f); }));
  EXPECT_LT(fs::file_size(d + "/arm.sculpt.vdb"), 100000u);  // a few tens of KB
  expect_refused(d, "info arm.json", {"arm.json: muscles[0].sculpt:", "grid 'deltoid': level set: a block table over",
                                      "more than the memory budget"});
  fs::remove(d + "/arm.sculpt.vdb");
  fs::remove(d + "/arm.json");
  json j = arm();
  std::string big = j.dump();
  std::string zeros;
  zeros.reserve(size_t(210) << 20);
  zeros += ",\n\"pins\": [";
  while (zeros.size() < (size_t(210) << 20)) zeros += "0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,";
  zeros += "0]";
  big.insert(big.rfind('}'), zeros);
  zeros.clear();
  zeros.shrink_to_fit();
  write_file_atomic(d + "/big.json", big);
  big.clear();
  big.shrink_to_fit();
  expect_refused(d, "info big.json", {"big.json: its JSON document would need", "more than the memory budget"});
}

// 5. Files that are not regular files: /dev/zero (read without end), a FIFO (blocked forever),
// a folder (`run --script DIR` ran an empty script and exited 0).
TEST(Hostile, FilesThatAreNotRegularFiles) {
  const std::string d = fresh("special");
  write_file_atomic(d + "/arm.json", arm().dump());
  ASSERT_EQ(::mkfifo((d + "/fifo.json").c_str(), 0600), 0);
  fs::create_directories(d + "/folder");
  expect_refused(d, "info /dev/zero", {"/dev/zero: is a character device, not a regular file"}, 10);
  expect_refused(d, "info fifo.json", {"fifo.json: is a FIFO (named pipe), not a regular file"}, 10);
  expect_refused(d, "run arm.json --script fifo.json", {"fifo.json: is a FIFO"}, 10);
  expect_refused(d, "run arm.json --script folder", {"folder: is a folder, not a regular file"}, 10);
  expect_refused(d, "run arm.json --script /dev/zero", {"/dev/zero: is a character device"}, 10);
  expect_view_refused(d, "arm.json --script folder --exit", {"folder: is a folder"});
}

// 6. Quadratic time: a 30 000-joint chain took 80 s to load. It now loads at once (the rig build
// then says what is missing).
TEST(Hostile, ALongChainLoadsInSeconds) {
  const std::string d = fresh("chain");
  json j = arm();
  json joints = json::array();
  for (int i = 29999; i >= 0; --i)
    joints.push_back({{"name", "j" + std::to_string(i)}, {"parent", i ? json("j" + std::to_string(i - 1)) : json(nullptr)},
                      {"offset", {0, 0.001, 0}}, {"dofs", {{{"axis", "z"}}}}});
  j["skeleton"]["joints"] = joints;
  j["muscles"] = json::array();
  j["pins"] = json::array();
  j["animation"] = {{"keys", json::array({{{"time", 0}, {"joints", {{"j29999", {10}}}}}})}};
  j.erase("pose");
  write_file_atomic(d + "/chain.json", j.dump());
  expect_refused(d, "info chain.json", {"chain.json: skin: there are no muscles yet"}, 20);
}

// 8. Paths and writes: a link out of the scene's folder is refused without quoting what it
// leads to; a bake into "", a save over a folder, a refine over its own input are refused, and
// nothing is left behind (no 0-byte .bak, no stray .skin.ply).
TEST(Hostile, PathsOutOfTheSceneAndWritesThatCannotHappen) {
  const std::string d = fresh("paths");
  fs::create_directories(d + "/outside");
  fs::create_directories(d + "/scene");
  write_file_atomic(d + "/outside/secret.obj", "root:x:0:0:the-secret\n");
  ASSERT_EQ(::symlink((d + "/outside/secret.obj").c_str(), (d + "/scene/skin.obj").c_str()), 0);
  json j = arm();
  j["skin"] = {{"source", "mesh"}, {"mesh", "skin.obj"}};
  write_file_atomic(d + "/scene/linked.json", j.dump());
  const test::LimitedRun r = test::run_limited(d, kLeman + " info scene/linked.json");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("scene/skin.obj: leads outside the scene's folder"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("the-secret"), std::string::npos) << r.out;
  write_file_atomic(d + "/arm.json", arm().dump());
  write_file_atomic(d + "/edit.txt", "{\"cmd\": \"set_dof\", \"joint\": \"elbow\", \"axis\": \"z\", \"value\": 20}\n");
  fs::create_directories(d + "/target.json");
  expect_refused(d, "bake arm.json --out ''", {"--out must name a file or folder"});
  expect_refused(d, "run arm.json --script edit.txt --save target.json", {"target.json: is a folder; refusing to write over it"});
  expect_refused(d, "refine arm.json --factor 2 --out arm.json", {"--out arm.json is the input arm.json"});
  expect_refused(d, "render arm.json --time 0 --out arm.json", {"--out arm.json is the input arm.json"});
  expect_refused(d, "run arm.json --script edit.txt --save edit.txt", {"--save edit.txt is the input edit.txt"});
}

// 9. The smaller ones: a NaN in a sidecar (it reached OpenVDB, "internal error: ValueError",
// naming no file); set_skin {"source": "layers"} (accepted, then every save failed); a 10 MB
// token (echoed whole); a rig-build error (naming neither file nor muscle).
TEST(Hostile, TheSmallerOnes) {
  const std::string d = fresh("smaller");
  write_sculpted_arm(d, sidecar([](openvdb::FloatGrid& g) { g.tree().setValue({1, 1, 1}, std::nanf("")); }));
  expect_refused(d, "info arm.json", {"arm.json: muscles[0].sculpt:", "arm.sculpt.vdb: grid 'deltoid': the value at voxel (1, 1, 1) is not finite"});
  fs::remove(d + "/arm.sculpt.vdb");
  write_file_atomic(d + "/arm.json", arm().dump());
  write_file_atomic(d + "/layers.txt", "{\"cmd\": \"set_skin\", \"source\": \"layers\"}\n");
  expect_refused(d, "run arm.json --script layers.txt --save out.json", {"layers.txt:1: set_skin: skin.source: \"layers\" needs the skin's own layers"});
  write_file_atomic(d + "/token.txt", "{\"cmd\": \"remove_muscle\", \"name\": \"" + std::string(10'000'000, 'm') + "\"}\n");
  expect_refused(d, "run arm.json --script token.txt", {"token.txt:1: remove_muscle: muscle 'mmm", "(10000000 bytes)' does not exist"});
  json fine = arm();
  fine["implicit"]["voxel_size"] = 0.0001;
  write_file_atomic(d + "/fine.json", fine.dump());
  expect_refused(d, "info fine.json", {"fine.json: muscles[0] 'deltoid': level set: a grid of", "increase the voxel size"});
}

namespace {

// A client of the modeler's socket, with time bounds on every read.
class Client {
 public:
  explicit Client(const std::string& path, int attempts = 600) {
    for (int i = 0; i < attempts && fd_ < 0; ++i) {
      const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
      sockaddr_un addr{};
      addr.sun_family = AF_UNIX;
      std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path.c_str());
      if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
        fd_ = fd;
      } else {
        ::close(fd);
        ::usleep(100000);
      }
    }
  }
  ~Client() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool connected() const { return fd_ >= 0; }
  void send(const std::string& data) {
    size_t done = 0;
    while (done < data.size()) {
      const ssize_t n = ::send(fd_, data.data() + done, data.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return;
      done += size_t(n);
    }
  }
  /// The next line, "" when the connection closed or `seconds` passed.
  std::string line(double seconds = 20) {
    const auto t0 = std::chrono::steady_clock::now();
    while (buffer_.find('\n') == std::string::npos) {
      const double left = seconds - std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      pollfd p{fd_, POLLIN, 0};
      if (left <= 0 || ::poll(&p, 1, int(left * 1000) + 1) <= 0) return "";
      char chunk[65536];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n <= 0) return "";
      buffer_.append(chunk, size_t(n));
    }
    const size_t nl = buffer_.find('\n');
    const std::string l = buffer_.substr(0, nl);
    buffer_.erase(0, nl + 1);
    return l;
  }
  json ask(const std::string& message) {
    send(message + "\n");
    const std::string l = line();
    if (l.empty()) return json();
    return json::parse(l);  // every reply is valid JSON (and so valid UTF-8)
  }

 private:
  int fd_ = -1;
  std::string buffer_;
};

// The modeler still answers: the one check after every hostile message.
void expect_alive(Client& c, const std::string& after) {
  const json s = c.ask(R"({"query": "state"})");
  EXPECT_EQ(s.value("ok", false), true) << "no state after " << after << ": " << s.dump();
}

void expect_error(Client& c, const std::string& message, const std::string& words, const std::string& what) {
  const json r = c.ask(message);
  EXPECT_EQ(r.value("ok", true), false) << what << ": " << r.dump().substr(0, 500);
  EXPECT_NE(r.value("error", std::string()).find(words), std::string::npos) << what << ": " << r.dump().substr(0, 500);
  EXPECT_LT(r.dump().size(), 2000u) << what;
  expect_alive(c, what);
}

}  // namespace

TEST(Hostile, TheModelerSurvivesEverySocketCase) {
  const std::string d = fresh("socket");
  write_file_atomic(d + "/arm.json", arm().dump());
  const std::string sock = d + "/leman.sock";
  test::LimitedRun viewer;
  // The live modeler maps more address space than it uses (the GL driver's and the thread pool's
  // reservations: under 1 GB it cannot start its threads), so it runs under 3 GB.
  std::thread session([&] {
    viewer = test::run_limited(d, view_command(d, "arm.json --listen " + sock + " --listen-idle 3"), 240, uint64_t(3) << 30);
  });
  struct Join {  // the modeler is waited for however the test ends
    std::thread& t;
    std::string sock;
    ~Join() {
      if (!t.joinable()) return;
      Client(sock, 1).ask(R"({"quit": true})");
      t.join();
    }
  } join{session, sock};
  {
    Client c(sock);
    ASSERT_TRUE(c.connected()) << "no socket at " << sock;
    const json first = c.ask(R"({"query": "state"})");
    ASSERT_EQ(first.value("ok", false), true) << first.dump();
    expect_error(c, "{\"cmd\": \"set_muscle\", \"muscle\": \"biceps\", \"axes\": " + deep(100000) + "}",
                 "nested more than 64", "deep nesting");
    expect_error(c, "{\"event\": \"command\", \"command\": " + std::string(100000, '{') + "}", "nested", "a deep event");
    expect_error(c, "{\"cmd\": \"set_dof\", \"joint\": \"\xff\xfe\", \"axis\": \"z\", \"value\": 1}", "invalid UTF-8 at byte",
                 "bytes that are not UTF-8");
    expect_error(c, "{\"query\": \"\xc0\xaf\"}", "invalid UTF-8", "an overlong form");
    expect_error(c, R"({"event": "mouse_move", "x": 1e308, "y": 5})", "must be within", "a pointer at 1e308");
    expect_error(c, R"({"event": "scroll", "dy": -1e9})", "must be within", "a scroll of 1e9");
    expect_error(c, R"({"query": "project", "point": [1e308, 0, 0]})", "within 1e9 m", "a point at 1e308");
    expect_error(c, R"({"cmd": "add_key", "time": 1e300})", "time", "a key at 1e300 s");
    expect_error(c, "{\"save\": \"" + sock + "\"}", "is a socket", "a save over the socket");
    struct stat st {};
    EXPECT_TRUE(::lstat(sock.c_str(), &st) == 0 && S_ISSOCK(st.st_mode));
    expect_error(c, R"({"save": ""})", "empty file name", "a save to \"\"");
    expect_error(c, "{\"cmd\": \"remove_joint\", \"name\": \"" + std::string(900000, 'j') + "\"}", "does not exist",
                 "a 900 KB token");
    // A click where the arm is, then one far outside: picking works, nothing aborts.
    EXPECT_EQ(c.ask(R"({"event": "mouse_move", "x": 640, "y": 360})").value("ok", false), true);
    EXPECT_EQ(c.ask(R"({"event": "mouse_down", "button": "left"})").value("ok", false), true);
    EXPECT_EQ(c.ask(R"({"event": "mouse_up", "button": "left"})").value("ok", false), true);
    for (int i = 0; i < 40; ++i) c.ask(R"({"event": "scroll", "dy": 100})");
    EXPECT_EQ(c.ask(R"({"event": "mouse_down", "button": "left"})").value("ok", false), true);
    EXPECT_EQ(c.ask(R"({"event": "mouse_up", "button": "left"})").value("ok", false), true);
    expect_alive(c, "clicks after zooming all the way in");
    // Fifteen more idle clients take every place (c is the sixteenth): the next is refused at
    // once, with a reason; after the idle time (3 s) the idle ones are closed, and a new client is
    // served. (The rate and line limits: tests/app/viewer/test_listen.cpp.)
    {
      std::vector<std::unique_ptr<Client>> idle;
      for (int i = 0; i < 15; ++i) {
        idle.push_back(std::make_unique<Client>(sock, 10));
        ASSERT_TRUE(idle.back()->connected());
      }
      ::usleep(500000);
      Client refused(sock, 10);
      const std::string l = refused.line(5);
      EXPECT_NE(l.find("too many connections"), std::string::npos) << l;
      for (auto& i : idle) EXPECT_NE(i->line(10).find("no message for 3 s"), std::string::npos);
    }
    EXPECT_NE(c.line(10).find("no message for 3 s"), std::string::npos);
    Client again(sock, 20);
    ASSERT_TRUE(again.connected());
    expect_alive(again, "the idle clients were closed");
    EXPECT_EQ(again.ask(R"({"quit": true})").value("ok", false), true);
  }
  session.join();
  EXPECT_FALSE(viewer.timed_out);
  EXPECT_EQ(viewer.signal, 0) << viewer.out.substr(0, 3000);
  EXPECT_EQ(viewer.code, 0) << viewer.out.substr(0, 3000);
  EXPECT_EQ(viewer.out.find("Broken promise"), std::string::npos);
  EXPECT_FALSE(fs::exists(sock));
  EXPECT_EQ(read_file(d + "/arm.json"), arm().dump());  // the scene is untouched
}
