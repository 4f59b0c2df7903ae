// The modeler under Xvfb: a character built from an empty scene through the window's input path
// (commands, keys, clicks on the panels), saved, and pictured.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include <stb/stb_image.h>

#include "../run_process.h"
#include "core/files.h"

using namespace leman;
namespace fs = std::filesystem;

namespace {

using ViewRun = test::ProcessRun;

// The modeler in `dir` (its own HOME and state folder, so recent files and a new scene's
// recovery file stay there) on a private Xvfb server.
ViewRun run_in(const std::string& dir, const std::string& args) {
  return test::run_shell("cd " + dir + " && HOME=" + dir + " XDG_STATE_HOME=" + dir + "/.state " +
                         test::headless(std::string(LEMAN_BINARY) + " view " + args));
}

std::string fresh(const std::string& name) { return test::fresh_folder("leman_view_", name); }

// Pixels of a PNG inside [x0, x1) x [y0, y1) in muscle colours: red well above green, unlike the
// blue-grey background and grid, the cream bones and the gold joints.
int warm_pixels(const std::string& png, int x0, int y0, int x1, int y1) {
  int w = 0, h = 0, n = 0;
  unsigned char* px = stbi_load(png.c_str(), &w, &h, &n, 3);
  if (!px) return -1;
  int count = 0;
  for (int y = std::max(y0, 0); y < std::min(y1, h); ++y)
    for (int x = std::max(x0, 0); x < std::min(x1, w); ++x) {
      const unsigned char* p = px + 3 * (size_t(y) * size_t(w) + size_t(x));
      if (p[0] > 80 && p[0] > p[1] + 50) ++count;
    }
  stbi_image_free(px);
  return count;
}

const char* kBuild = R"({"event": "command", "command": {"cmd": "add_joint", "name": "shoulder", "parent": "root", "offset": [0, 1.0, 0], "dofs": [{"axis": "z", "min": -90, "max": 90}]}}
{"event": "command", "command": {"cmd": "add_joint", "name": "elbow", "parent": "shoulder", "offset": [0.3, 0, 0], "dofs": [{"axis": "z", "min": 0, "max": 140}]}}
{"event": "command", "command": {"cmd": "add_joint", "name": "wrist", "parent": "elbow", "offset": [0.25, 0, 0]}}
{"event": "command", "command": {"cmd": "add_muscle", "name": "upper", "link": "shoulder", "axes": [0.16, 0.045, 0.045], "position": [0.15, 0, 0]}}
{"event": "command", "command": {"cmd": "add_muscle", "name": "fore", "link": "elbow", "axes": [0.14, 0.04, 0.04], "position": [0.13, 0, 0]}}
{"event": "command", "command": {"cmd": "add_muscle", "name": "extra", "link": "elbow", "axes": [0.05, 0.02, 0.02]}}
{"event": "key_down", "key": "Z", "ctrl": true}
{"event": "key_up", "key": "Z", "ctrl": true}
{"event": "command", "command": {"cmd": "add_pin", "joint": "shoulder", "radius": 0.03}}
{"event": "key_down", "key": "K"}
{"event": "key_up", "key": "K"}
{"event": "command", "command": {"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 90}}
{"event": "command", "command": {"cmd": "add_key", "time": 1}}
{"event": "key_down", "key": "space"}
{"event": "key_up", "key": "space"}
{"event": "wait", "frames": 15}
{"event": "mouse_move", "x": 140, "y": 147}
{"event": "mouse_down", "button": "left"}
{"event": "mouse_up", "button": "left"}
{"event": "mouse_move", "x": 700, "y": 400}
{"event": "key_down", "key": "delete"}
{"event": "key_up", "key": "delete"}
{"event": "mouse_move", "x": 640, "y": 300}
{"event": "mouse_down", "button": "left"}
{"event": "mouse_move", "x": 690, "y": 320}
{"event": "mouse_up", "button": "left"}
{"event": "key_down", "key": "F"}
{"event": "key_up", "key": "F"}
{"event": "key_down", "key": "S", "ctrl": true}
{"event": "key_up", "key": "S", "ctrl": true}
{"event": "wait", "frames": 3}
)";

}  // namespace

TEST(Viewer, BuildsACharacterFromAnEmptySceneThroughTheUi) {
  const std::string d = fresh("build");
  write_file_atomic(d + "/build.events", kBuild);
  const ViewRun r = run_in(d, "--script build.events --screenshot shot.png --exit --record session.events");
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_TRUE(fs::exists(d + "/untitled.json")) << r.out;
  const auto doc = nlohmann::json::parse(read_file(d + "/untitled.json"));
  // wrist was selected in the outliner and deleted with the Delete key; "extra" was undone.
  std::vector<std::string> joints, muscles;
  for (const auto& j : doc["skeleton"]["joints"]) joints.push_back(j["name"]);
  for (const auto& m : doc["muscles"]) muscles.push_back(m["name"]);
  EXPECT_EQ(joints, (std::vector<std::string>{"root", "shoulder", "elbow"})) << r.out;
  EXPECT_EQ(muscles, (std::vector<std::string>{"upper", "fore"}));
  ASSERT_EQ(doc["animation"]["keys"].size(), 2u);
  EXPECT_EQ(doc["animation"]["keys"][1]["joints"]["elbow"][0].get<double>(), 90.0);
  ASSERT_EQ(doc["pins"].size(), 1u);
  EXPECT_EQ(doc["pins"][0]["joint"], "shoulder");
  // The picture is a real frame, and the session was recorded as a replayable event file.
  ASSERT_TRUE(fs::exists(d + "/shot.png"));
  EXPECT_GT(fs::file_size(d + "/shot.png"), 20000u);
  // F framed the character: the middle of the viewport (between the panels) shows the muscles
  // under the translucent skin (about 4 300 such pixels; a view of a bone and a joint has none).
  EXPECT_GT(warm_pixels(d + "/shot.png", 320, 30, 960, 600), 1500) << r.out;
  const std::string rec = read_file(d + "/session.events");
  EXPECT_NE(rec.find("\"key_down\""), std::string::npos);
  EXPECT_NE(rec.find("\"delete\""), std::string::npos);
}

TEST(Viewer, BadEventFilesAndCommandsAreReported) {
  const std::string d = fresh("bad");
  write_file_atomic(d + "/bad.events", "{\"event\": \"teleport\"}\n");
  ViewRun r = run_in(d, "--script bad.events --exit");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("bad.events:1: unknown event 'teleport'"), std::string::npos) << r.out;
  // A failing command is shown in the messages, changes nothing, and fails the scripted run.
  write_file_atomic(d + "/cmd.events",
                    "{\"event\": \"command\", \"command\": {\"cmd\": \"add_joint\", \"name\": \"x\", \"parent\": \"nowhere\"}}\n"
                    "{\"event\": \"key_down\", \"key\": \"S\", \"ctrl\": true}\n{\"event\": \"key_up\", \"key\": \"S\", \"ctrl\": true}\n");
  r = run_in(d, "--script cmd.events --exit");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("joint 'nowhere' does not exist"), std::string::npos) << r.out;
  const auto doc = nlohmann::json::parse(read_file(d + "/untitled.json"));
  EXPECT_EQ(doc["skeleton"]["joints"].size(), 1u);
  EXPECT_EQ(run_in(d, "/nonexistent/scene.json --script cmd.events --exit").code, 1);
}

// The Refine button runs in the background with a progress bar; the script waits for it, and the
// saved scene carries the refined skin with its layers.
TEST(Viewer, RefineFromThePanelAndSave) {
  const std::string d = fresh("refine");
  auto scene = nlohmann::json::parse(read_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json"));
  scene["skin"]["edge_length"] = 0.016;
  write_file_atomic(d + "/arm.json", scene.dump());
  write_file_atomic(d + "/refine.events",
                    "{\"event\": \"mouse_move\", \"x\": 1132, \"y\": 218}\n"
                    "{\"event\": \"mouse_down\"}\n{\"event\": \"mouse_up\"}\n"
                    "{\"event\": \"wait\", \"frames\": 2}\n"
                    "{\"event\": \"mouse_move\", \"x\": 700, \"y\": 450}\n"
                    "{\"event\": \"key_down\", \"key\": \"S\", \"ctrl\": true}\n"
                    "{\"event\": \"key_up\", \"key\": \"S\", \"ctrl\": true}\n{\"event\": \"wait\", \"frames\": 2}\n");
  const ViewRun r = run_in(d, "arm.json --script refine.events --exit");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("refining the skin: done"), std::string::npos) << r.out;
  const auto saved = nlohmann::json::parse(read_file(d + "/arm.json"));
  EXPECT_EQ(saved["skin"]["source"], "layers") << r.out;
  EXPECT_TRUE(fs::exists(d + "/arm.skin.ply"));
}

// File > Open (Ctrl+O, type a path, Enter) replaces the document and joins the recent files;
// Ctrl+E bakes and exports the animation to glTF in the background.
TEST(Viewer, OpenAndExportThroughTheKeyboard) {
  const std::string d = fresh("open");
  auto scene = nlohmann::json::parse(read_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json"));
  scene["skin"]["edge_length"] = 0.016;
  scene["animation"]["keys"].erase(2);  // a shorter bake
  scene["animation"]["keys"].erase(2);
  write_file_atomic(d + "/arm.json", scene.dump());
  write_file_atomic(d + "/open.events",
                    "{\"event\": \"key_down\", \"key\": \"O\", \"ctrl\": true}\n{\"event\": \"key_up\", \"key\": \"O\", \"ctrl\": true}\n"
                    "{\"event\": \"wait\", \"frames\": 2}\n{\"event\": \"text\", \"text\": \"arm.json\"}\n"
                    "{\"event\": \"key_down\", \"key\": \"enter\"}\n{\"event\": \"key_up\", \"key\": \"enter\"}\n"
                    "{\"event\": \"wait\", \"frames\": 3}\n"
                    "{\"event\": \"key_down\", \"key\": \"E\", \"ctrl\": true}\n{\"event\": \"key_up\", \"key\": \"E\", \"ctrl\": true}\n"
                    "{\"event\": \"wait\", \"frames\": 2}\n{\"event\": \"text\", \"text\": \"out\"}\n"
                    "{\"event\": \"key_down\", \"key\": \"enter\"}\n{\"event\": \"key_up\", \"key\": \"enter\"}\n"
                    "{\"event\": \"wait\", \"frames\": 2}\n");
  const ViewRun r = run_in(d, "--script open.events --exit");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("opened arm.json"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("skin.glb: done"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(d + "/out/skin.glb"));
  EXPECT_TRUE(fs::exists(d + "/out/bake.json"));
  EXPECT_NE(read_file(d + "/.config/leman/recent").find("arm.json"), std::string::npos);
}

// kill -9 while editing: the autosaved recovery file holds the document as it was, the scene file
// is untouched, and the next start recovers it (Enter in the recovery prompt) and saves it.
TEST(Viewer, RecoversTheDocumentAfterKill9) {
  const std::string d = fresh("kill9");
  const std::string original = read_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json");
  write_file_atomic(d + "/arm.json", original);
  const char* commands[] = {
      R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 90})",
      R"({"cmd": "add_key", "time": 3.5, "ease_in": 0.5})",
      R"({"cmd": "set_sim", "friction": 0.123})"};
  std::string events, script;
  for (const char* c : commands) {
    events += std::string(R"({"event": "command", "command": )") + c + "}\n";
    script += std::string(c) + "\n";
  }
  events += R"({"event": "wait", "frames": 1000000})" "\n";
  write_file_atomic(d + "/edits.events", events);
  write_file_atomic(d + "/edits.txt", script);
  // The same edits through the command line give the document the modeler held.
  const auto run = test::run_shell("cd " + d + " && " + LEMAN_BINARY + " run arm.json --script edits.txt --save expected.json");
  ASSERT_EQ(run.code, 0) << run.out;

  const std::string kill = "cd " + d + " && HOME=" + d + " " + test::headless("sh -c '") +
                           LEMAN_BINARY + " view arm.json --autosave 0.2 --script edits.events & v=$!; i=0; "
                           "while [ $i -lt 600 ]; do grep -qs 0.123 arm.json.recovery.json && break; "
                           "sleep 0.1; i=$((i+1)); done; kill -9 $v; wait $v; echo exit=$?'";
  const auto killed = test::run_shell(kill);
  ASSERT_NE(killed.out.find("exit=137"), std::string::npos) << killed.out;
  EXPECT_EQ(read_file(d + "/arm.json"), original);
  ASSERT_TRUE(fs::exists(d + "/arm.json.recovery.json")) << killed.out;
  const std::string expected = read_file(d + "/expected.json");
  EXPECT_EQ(read_file(d + "/arm.json.recovery.json"), expected);

  write_file_atomic(d + "/recover.events", R"({"event": "wait", "frames": 3}
{"event": "key_down", "key": "enter"}
{"event": "key_up", "key": "enter"}
{"event": "wait", "frames": 3}
{"event": "key_down", "key": "S", "ctrl": true}
{"event": "key_up", "key": "S", "ctrl": true}
{"event": "wait", "frames": 3}
)");
  const ViewRun r = run_in(d, "arm.json --script recover.events --exit");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("recovered"), std::string::npos) << r.out;
  EXPECT_EQ(read_file(d + "/arm.json"), expected);
  EXPECT_FALSE(fs::exists(d + "/arm.json.recovery.json"));
}

namespace {

// A client of `leman view --listen`: one JSON line out, one JSON line back.
class SocketClient {
 public:
  explicit SocketClient(const std::string& path) {
    for (int i = 0; i < 600 && fd_ < 0; ++i) {  // the modeler needs a moment to open its window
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
  ~SocketClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool connected() const { return fd_ >= 0; }
  void send_raw(const std::string& data) {
    size_t done = 0;
    while (done < data.size()) {
      const ssize_t n = ::send(fd_, data.data() + done, data.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return;
      done += size_t(n);
    }
  }
  /// The next reply line ("" when the connection closed).
  std::string read_line() {
    while (buffer_.find('\n') == std::string::npos) {
      char chunk[4096];
      const ssize_t n = ::recv(fd_, chunk, sizeof(chunk), 0);
      if (n <= 0) return "";
      buffer_.append(chunk, size_t(n));
    }
    const size_t nl = buffer_.find('\n');
    const std::string line = buffer_.substr(0, nl);
    buffer_.erase(0, nl + 1);
    return line;
  }
  nlohmann::json ask(const std::string& message) {
    send_raw(message + "\n");
    const std::string line = read_line();
    return line.empty() ? nlohmann::json() : nlohmann::json::parse(line);
  }

 private:
  int fd_ = -1;
  std::string buffer_;
};

}  // namespace

// Another process drives a live session over the socket: commands, input events, queries, a
// save; malformed messages get an error reply and the session goes on.
TEST(Viewer, ListensForCommandsFromAnotherProcess) {
  const std::string d = fresh("listen");
  const std::string sock = d + "/leman.sock";
  ViewRun viewer{-1, ""};
  std::thread session([&] { viewer = run_in(d, "--listen " + sock); });
  {
    SocketClient c(sock);
    ASSERT_TRUE(c.connected()) << "no socket at " << sock;
    auto r = c.ask(R"({"cmd": "add_joint", "name": "shoulder", "parent": "root", "offset": [0, 1, 0], "dofs": [{"axis": "z", "min": -90, "max": 90}]})");
    EXPECT_EQ(r["ok"], true) << r.dump();
    r = c.ask("this is not json");
    EXPECT_EQ(r["ok"], false);
    EXPECT_NE(r["error"].get<std::string>().find("malformed JSON"), std::string::npos) << r.dump();
    r = c.ask(R"({"cmd": "fly"})");
    EXPECT_EQ(r["ok"], false);
    EXPECT_NE(r["error"].get<std::string>().find("unknown command 'fly'"), std::string::npos) << r.dump();
    r = c.ask(R"({"query": "weather"})");
    EXPECT_EQ(r["ok"], false);
    r = c.ask("[1, 2]");
    EXPECT_EQ(r["ok"], false);
    r = c.ask(R"({"query": "state"})");
    EXPECT_EQ(r["ok"], true);
    EXPECT_EQ(r["unsaved"], true);
    EXPECT_EQ(r["can_undo"], true);
    r = c.ask(R"({"query": "scene"})");
    ASSERT_EQ(r["scene"]["skeleton"]["joints"].size(), 2u) << r.dump();
    EXPECT_EQ(r["scene"]["skeleton"]["joints"][1]["name"], "shoulder");
    // Ctrl+Z through the window's input path undoes it.
    EXPECT_EQ(c.ask(R"({"event": "key_down", "key": "Z", "ctrl": true})")["ok"], true);
    EXPECT_EQ(c.ask(R"({"event": "key_up", "key": "Z", "ctrl": true})")["ok"], true);
    r = c.ask(R"({"query": "scene"})");
    EXPECT_EQ(r["scene"]["skeleton"]["joints"].size(), 1u) << r.dump();
    EXPECT_EQ(c.ask(R"({"event": "fly"})")["ok"], false);
    EXPECT_EQ(c.ask(R"({"cmd": "redo"})")["ok"], true);
    r = c.ask(R"({"save": "saved.json"})");
    EXPECT_EQ(r["ok"], true) << r.dump();
    EXPECT_EQ(c.ask(R"({"save": "/nonexistent/folder/x.json"})")["ok"], false);
    // A second client is served too.
    {
      SocketClient c2(sock);
      ASSERT_TRUE(c2.connected());
      EXPECT_EQ(c2.ask(R"({"query": "state"})")["unsaved"], false);
    }
    // An endless line is refused and its connection closed; others carry on.
    {
      SocketClient c3(sock);
      c3.send_raw(std::string((1 << 20) + 4096, 'x'));
      const std::string line = c3.read_line();
      EXPECT_NE(line.find("longer than"), std::string::npos) << line;
      EXPECT_EQ(c3.read_line(), "");
    }
    EXPECT_EQ(c.ask(R"({"quit": true})")["ok"], true);
  }
  session.join();
  EXPECT_EQ(viewer.code, 0) << viewer.out;
  EXPECT_FALSE(fs::exists(sock));
  const auto saved = nlohmann::json::parse(read_file(d + "/saved.json"));
  EXPECT_EQ(saved["skeleton"]["joints"].size(), 2u);
}

// Direct manipulation: the wrist, selected in the outliner, Shift-dragged in the view, moves on its
// parent (one set_joint on release, undoable).
TEST(Viewer, ShiftDragMovesTheSelectedJoint) {
  const std::string d = fresh("drag");
  std::string events = kBuild;
  events = events.substr(0, events.find(R"({"event": "mouse_move", "x": 700, "y": 400})"));
  // No playback, so the elbow (the wrist's parent) holds still between the drags.
  const std::string play = "{\"event\": \"key_down\", \"key\": \"space\"}\n{\"event\": \"key_up\", \"key\": \"space\"}\n";
  ASSERT_NE(events.find(play), std::string::npos);
  events.erase(events.find(play), play.size());
  events += R"({"event": "mouse_move", "x": 640, "y": 300}
{"event": "wait", "frames": 1}
{"event": "mouse_down", "button": "left", "shift": true}
{"event": "mouse_move", "x": 660, "y": 290}
{"event": "mouse_move", "x": 700, "y": 280}
{"event": "mouse_up", "button": "left", "shift": true}
{"event": "wait", "frames": 2}
{"event": "key_down", "key": "S", "ctrl": true}
{"event": "key_up", "key": "S", "ctrl": true}
{"event": "wait", "frames": 2}
{"event": "mouse_down", "button": "left", "shift": true}
{"event": "mouse_move", "x": 640, "y": 300}
{"event": "mouse_up", "button": "left", "shift": true}
{"event": "wait", "frames": 2}
{"event": "key_down", "key": "S", "ctrl": true}
{"event": "key_up", "key": "S", "ctrl": true}
{"event": "wait", "frames": 2}
)";
  write_file_atomic(d + "/drag.events", events);
  const ViewRun r = run_in(d, "--script drag.events --exit");
  ASSERT_EQ(r.code, 0) << r.out;
  // The first save (kept as .bak by the second) has the wrist moved; dragging back restores it.
  const auto moved_doc = nlohmann::json::parse(read_file(d + "/untitled.json.bak"));
  const auto& joints = moved_doc["skeleton"]["joints"];
  ASSERT_EQ(joints.size(), 4u) << r.out;
  ASSERT_EQ(joints[3]["name"], "wrist");
  const double dx = joints[3]["offset"][0].get<double>() - 0.25, dy = joints[3]["offset"][1], dz = joints[3]["offset"][2];
  EXPECT_GT(std::sqrt(dx * dx + dy * dy + dz * dz), 0.001) << r.out;
  EXPECT_LT(std::sqrt(dx * dx + dy * dy + dz * dz), 1.0);
  EXPECT_EQ(joints[2]["offset"][0].get<double>(), 0.3);  // its parent stays
  const auto back = nlohmann::json::parse(read_file(d + "/untitled.json"))["skeleton"]["joints"][3]["offset"];
  EXPECT_NEAR(back[0].get<double>(), 0.25, 1e-9) << r.out;
  EXPECT_NEAR(back[1].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(back[2].get<double>(), 0.0, 1e-9);
}

namespace {

// Waits (a frame at a time) until the modeler reports a selection equal to `want`.
nlohmann::json selection_after(SocketClient& c, const nlohmann::json& want) {
  nlohmann::json sel;
  for (int i = 0; i < 50; ++i) {
    sel = c.ask(R"({"query": "state"})")["selection"];
    if (sel == want) break;
    ::usleep(20000);
  }
  return sel;
}

// Waits until the modeler has no background job (a rig rebuild after an edit).
void wait_idle(SocketClient& c) {
  for (int i = 0; i < 600 && c.ask(R"({"query": "state"})")["busy"] != false; ++i) ::usleep(50000);
}

void click(SocketClient& c, double x, double y) {
  const std::string at = "\"x\": " + std::to_string(x) + ", \"y\": " + std::to_string(y);
  c.ask("{\"event\": \"mouse_move\", " + at + "}");
  c.ask(R"({"event": "mouse_down", "button": "left"})");
  c.ask(R"({"event": "mouse_up", "button": "left"})");
}

void drag(SocketClient& c, const std::vector<std::array<double, 2>>& path) {
  auto move = [&](const std::array<double, 2>& p) {
    c.ask("{\"event\": \"mouse_move\", \"x\": " + std::to_string(p[0]) + ", \"y\": " + std::to_string(p[1]) + "}");
  };
  move(path.front());
  c.ask(R"({"event": "mouse_down", "button": "left"})");
  for (size_t i = 1; i < path.size(); ++i) move(path[i]);
  c.ask(R"({"event": "mouse_up", "button": "left"})");
}

std::array<double, 2> pixel_of(const nlohmann::json& reply) {
  return {reply["pixel"][0].get<double>(), reply["pixel"][1].get<double>()};
}

Eigen::Matrix3d euler_xyz(nlohmann::json deg) {
  if (deg.is_null()) deg = {0, 0, 0};
  const double k = M_PI / 180;
  return (Eigen::AngleAxisd(deg[0].get<double>() * k, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(deg[1].get<double>() * k, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(deg[2].get<double>() * k, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

nlohmann::json muscle_named(const nlohmann::json& scene, const std::string& name) {
  for (const auto& m : scene["muscles"])
    if (m["name"] == name) return m;
  return nullptr;
}

// The muscle as the document holds it once it differs from `old` (or equals it, with `same`):
// input events are handled a frame at a time, after the messages that sent them are answered.
nlohmann::json muscle_when(SocketClient& c, const std::string& name, const nlohmann::json& old, bool same) {
  nlohmann::json m;
  for (int i = 0; i < 100; ++i) {
    m = muscle_named(c.ask(R"({"query": "scene"})")["scene"], name);
    if ((m == old) == same) break;
    ::usleep(20000);
  }
  wait_idle(c);
  return m;
}

// The arm's modeler in fresh(name), serving a socket there, on its own thread; asked to quit and
// waited for however the test ends.
struct ArmModeler {
  std::string dir, sock;
  ViewRun run{-1, ""};
  std::thread session;
  explicit ArmModeler(const std::string& name) : dir(fresh(name)), sock(dir + "/leman.sock") {
    fs::copy_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json", dir + "/arm.json");
    session = std::thread([this] { run = run_in(dir, "arm.json --listen " + sock); });
  }
  ~ArmModeler() {
    if (!session.joinable()) return;
    SocketClient(sock).ask(R"({"quit": true})");
    session.join();
  }
  /// Waits for the modeler to end (after a quit) and gives its exit and output.
  ViewRun finish() {
    session.join();
    return run;
  }
};

// The modeler's state once its skin is built and no job runs (or after a minute).
nlohmann::json state_when_ready(SocketClient& c) {
  nlohmann::json st;
  for (int i = 0; i < 600; ++i) {
    st = c.ask(R"({"query": "state"})");
    if (st["skin_vertices"].get<long>() > 0 && st["busy"] == false) break;
    ::usleep(100000);
  }
  return st;
}

}  // namespace

// Picking through the window: a click at the pixel of a known joint, bone, skin vertex and
// muscle selects it (hidden layers let the ray through). Then the selected muscle's handles:
// a scale tip dragged to 1.5 times its distance scales that semi-axis by 1.5, a ring dragged a
// quarter turn around the centre turns the muscle by 90 degrees, and both undo.
TEST(Viewer, PicksByPixelAndManipulatesWithHandles) {
  const std::string d = fresh("handles");
  fs::copy_file(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json", d + "/arm.json");
  const std::string sock = d + "/leman.sock";
  ViewRun viewer{-1, ""};
  std::thread session([&] { viewer = run_in(d, "arm.json --listen " + sock); });
  {
    SocketClient c(sock);
    ASSERT_TRUE(c.connected()) << "no socket at " << sock;
    nlohmann::json st;
    for (int i = 0; i < 600; ++i) {  // the rig (muscles, skin) builds in the background
      st = c.ask(R"({"query": "state"})");
      if (st["skin_vertices"].get<long>() > 0 && st["busy"] == false) break;
      ::usleep(100000);
    }
    ASSERT_GT(st["skin_vertices"].get<long>(), 0) << st.dump();
    c.ask(R"({"event": "key_down", "key": "P"})");  // pause the simulation: the skin holds still
    c.ask(R"({"event": "key_up", "key": "P"})");

    // A joint, and a bone (which selects the joint whose link it is).
    EXPECT_EQ(c.ask(R"({"cmd": "set_dof", "joint": "elbow", "axis": "z", "value": 70})")["ok"], true);
    const auto elbow = pixel_of(c.ask(R"({"query": "project", "joint": "elbow"})"));
    const auto shoulder = pixel_of(c.ask(R"({"query": "project", "joint": "shoulder"})"));
    click(c, elbow[0], elbow[1]);
    EXPECT_EQ(selection_after(c, {{"joint", "elbow"}}), nlohmann::json({{"joint", "elbow"}}));

    // The elbow's first DOF ring (z): a 30 degree sweep around the joint poses it by 30 degrees (one
    // set_pose, undoable).
    {
      const auto jh = c.ask(R"({"query": "handles"})");
      ASSERT_TRUE(jh["handles"]["rotate_x"].is_array()) << jh.dump();
      EXPECT_TRUE(jh["handles"]["rotate_y"].is_array());  // a ring per DOF: z, then x
      EXPECT_TRUE(jh["handles"]["rotate_z"].is_null());
      EXPECT_TRUE(jh["handles"]["scale_x"].is_null());
      const std::array<double, 2> jc = {jh["center"][0], jh["center"][1]};
      const double rx = jh["handles"]["rotate_x"][0].get<double>() - jc[0], ry = jh["handles"]["rotate_x"][1].get<double>() - jc[1];
      auto turned = [&](double deg) {
        const double a = deg * M_PI / 180;
        return std::array<double, 2>{jc[0] + std::cos(a) * rx - std::sin(a) * ry, jc[1] + std::sin(a) * rx + std::cos(a) * ry};
      };
      EXPECT_EQ(c.ask(R"({"event": "screenshot", "path": "joint.png"})")["ok"], true);
      drag(c, {turned(0), turned(15), turned(30)});
      double value = 70;
      for (int i = 0; i < 50 && value == 70; ++i)
        value = c.ask(R"({"query": "scene"})")["scene"]["pose"]["joints"]["elbow"][0].get<double>();
      EXPECT_NEAR(std::abs(value - 70), 30.0, 0.5);
      c.ask(R"({"event": "key_down", "key": "Z", "ctrl": true})");
      c.ask(R"({"event": "key_up", "key": "Z", "ctrl": true})");
      for (int i = 0; i < 50 && value != 70; ++i)
        value = c.ask(R"({"query": "scene"})")["scene"]["pose"]["joints"]["elbow"][0].get<double>();
      EXPECT_EQ(value, 70);
    }
    click(c, 0.5 * (elbow[0] + shoulder[0]), 0.5 * (elbow[1] + shoulder[1]));
    EXPECT_EQ(selection_after(c, {{"joint", "shoulder"}}), nlohmann::json({{"joint", "shoulder"}}));

    // A skin vertex: the one nearest the eye is in front of everything else on its ray.
    EXPECT_EQ(c.ask(R"({"show": {"bones": false}})")["ok"], true);
    EXPECT_EQ(c.ask(R"({"show": {"bones": "no"}})")["ok"], false);
    EXPECT_EQ(c.ask(R"({"show": {"hair": false}})")["ok"], false);
    const auto eye = c.ask(R"({"query": "state"})")["camera"]["eye"];
    const auto skin = c.ask(R"({"query": "skin", "positions": true})")["positions"];
    long nearest = -1;
    double best = 1e300;
    for (size_t i = 0; i < skin.size(); ++i) {
      double dd = 0;
      for (int k = 0; k < 3; ++k) dd += std::pow(skin[i][k].get<double>() - eye[k].get<double>(), 2);
      if (dd < best) {
        best = dd;
        nearest = long(i);
      }
    }
    const auto vp = pixel_of(c.ask("{\"query\": \"project\", \"point\": " + skin[size_t(nearest)].dump() + "}"));
    click(c, vp[0], vp[1]);
    EXPECT_EQ(selection_after(c, {{"vertex", nearest}}), nlohmann::json({{"vertex", nearest}}));

    // A muscle behind the hidden skin: the hand, at the end of the arm.
    EXPECT_EQ(c.ask(R"({"show": {"skin": false}})")["ok"], true);
    const auto hand = pixel_of(c.ask(R"({"query": "project", "muscle": "hand"})"));
    click(c, hand[0], hand[1]);
    ASSERT_EQ(selection_after(c, {{"muscle", "hand"}}), nlohmann::json({{"muscle", "hand"}}));
    EXPECT_EQ(c.ask(R"({"show": {"skin": true}})")["ok"], true);  // the handles are on top anyway

    // Scale along x with the tip.
    auto h = c.ask(R"({"query": "handles"})");
    ASSERT_EQ(h["ok"], true) << h.dump();
    const std::array<double, 2> cp = {h["center"][0], h["center"][1]};
    ASSERT_TRUE(h["handles"]["scale_x"].is_array()) << h.dump();
    const std::array<double, 2> tip = {h["handles"]["scale_x"][0], h["handles"]["scale_x"][1]};
    const nlohmann::json before = muscle_named(c.ask(R"({"query": "scene"})")["scene"], "hand");
    drag(c, {tip, {cp[0] + 1.25 * (tip[0] - cp[0]), cp[1] + 1.25 * (tip[1] - cp[1])},
             {cp[0] + 1.5 * (tip[0] - cp[0]), cp[1] + 1.5 * (tip[1] - cp[1])}});
    nlohmann::json after = muscle_when(c, "hand", before, false);
    EXPECT_NEAR(after["axes"][0].get<double>(), 1.5 * before["axes"][0].get<double>(), 1e-6) << after.dump();
    EXPECT_EQ(after["axes"][1], before["axes"][1]);
    EXPECT_EQ(after["axes"][2], before["axes"][2]);

    // A quarter turn on the y ring.
    h = c.ask(R"({"query": "handles"})");
    ASSERT_TRUE(h["handles"]["rotate_y"].is_array()) << h.dump();
    const std::array<double, 2> ring = {h["handles"]["rotate_y"][0], h["handles"]["rotate_y"][1]};
    const double vx = ring[0] - cp[0], vy = ring[1] - cp[1];
    const double s = std::sqrt(0.5);
    drag(c, {ring, {cp[0] + s * (vx - vy), cp[1] + s * (vy + vx)}, {cp[0] - vy, cp[1] + vx}});
    after = muscle_when(c, "hand", after, false);
    const Eigen::Matrix3d turn = euler_xyz(after["rotation"]) * euler_xyz(before["rotation"]).transpose();
    EXPECT_NEAR(Eigen::AngleAxisd(turn).angle() * 180 / M_PI, 90.0, 0.5) << after.dump();
    EXPECT_NEAR(after["axes"][0].get<double>(), 1.5 * before["axes"][0].get<double>(), 1e-6);

    // Both were one command each.
    for (int i = 0; i < 2; ++i) {
      c.ask(R"({"event": "key_down", "key": "Z", "ctrl": true})");
      c.ask(R"({"event": "key_up", "key": "Z", "ctrl": true})");
    }
    EXPECT_EQ(muscle_when(c, "hand", before, true), before);
    // F frames the selection: the camera turns about the hand now.
    const auto hand_world = c.ask(R"({"query": "project", "muscle": "hand"})")["world"];
    c.ask(R"({"event": "key_down", "key": "F"})");
    c.ask(R"({"event": "key_up", "key": "F"})");
    double off = 1e9;
    for (int i = 0; i < 50 && off > 0.002; ++i) {
      const auto target = c.ask(R"({"query": "state"})")["camera"]["target"];
      off = 0;
      for (int k = 0; k < 3; ++k) off += std::pow(target[k].get<double>() - hand_world[k].get<double>(), 2);
      off = std::sqrt(off);
    }
    EXPECT_LT(off, 0.002);
    // The tissue anchors and the fat as overlays, in the picture with the handles.
    EXPECT_EQ(c.ask(R"({"show": {"anchors": true, "fat": true}})")["ok"], true);
    EXPECT_EQ(c.ask(R"({"event": "screenshot", "path": "handles.png"})")["ok"], true);
    c.ask(R"({"query": "state"})");
    EXPECT_EQ(c.ask(R"({"quit": true})")["ok"], true);
  }
  session.join();
  EXPECT_EQ(viewer.code, 0) << viewer.out;
  EXPECT_TRUE(fs::exists(d + "/handles.png")) << viewer.out;
  EXPECT_TRUE(fs::exists(d + "/joint.png")) << viewer.out;
}

// Sculpt mode: S, then a left drag across the selected biceps is one stroke (one sculpt command
// with its path), drawn live while the skin simulates; a click elsewhere selects nothing else;
// Ctrl+Z takes the whole stroke back.
TEST(Viewer, SculptModeStrokesTheSelectedMuscle) {
  ArmModeler m("sculpt");
  auto biceps_in_file = [&] {
    return muscle_named(nlohmann::json::parse(read_file(m.dir + "/arm.json")), "biceps");
  };
  {
    SocketClient c(m.sock);
    ASSERT_TRUE(c.connected()) << "no socket at " << m.sock;
    const nlohmann::json st = state_when_ready(c);
    ASSERT_GT(st["skin_vertices"].get<long>(), 0) << st.dump();
    // Select the biceps with the skin hidden, then show the skin again: the stroke's ray ignores it.
    EXPECT_EQ(c.ask(R"({"show": {"skin": false}})")["ok"], true);
    const auto at = pixel_of(c.ask(R"({"query": "project", "muscle": "biceps"})"));
    click(c, at[0], at[1]);
    ASSERT_EQ(selection_after(c, {{"muscle", "biceps"}}), nlohmann::json({{"muscle", "biceps"}}));
    EXPECT_EQ(c.ask(R"({"show": {"skin": true}})")["ok"], true);
    c.ask(R"({"event": "key_down", "key": "S"})");
    c.ask(R"({"event": "key_up", "key": "S"})");
    c.ask(R"({"event": "key_down", "key": "right_bracket"})");  // a larger brush
    c.ask(R"({"event": "key_up", "key": "right_bracket"})");
    const nlohmann::json before = muscle_named(c.ask(R"({"query": "scene"})")["scene"], "biceps");
    std::vector<std::array<double, 2>> path;
    for (int k = -4; k <= 4; ++k) path.push_back({at[0] + 6.0 * k, at[1] + 1.0 * k});
    c.ask("{\"event\": \"mouse_move\", \"x\": " + std::to_string(at[0]) + ", \"y\": " + std::to_string(at[1]) + "}");
    EXPECT_EQ(c.ask(R"({"event": "screenshot", "path": "cursor.png"})")["ok"], true);
    drag(c, path);
    muscle_when(c, "biceps", before, false);
    EXPECT_EQ(c.ask(R"({"event": "screenshot", "path": "sculpted.png"})")["ok"], true);
    // A click off the biceps in sculpt mode keeps the selection.
    const auto hand = pixel_of(c.ask(R"({"query": "project", "muscle": "hand"})"));
    click(c, hand[0], hand[1]);
    EXPECT_EQ(selection_after(c, {{"muscle", "hand"}}), nlohmann::json({{"muscle", "biceps"}}));
    // Saved: the biceps is a level set now, in the sidecar.
    c.ask(R"({"event": "key_down", "key": "S", "ctrl": true})");
    c.ask(R"({"event": "key_up", "key": "S", "ctrl": true})");
    for (int i = 0; i < 100 && !biceps_in_file().contains("sculpt"); ++i) ::usleep(50000);
    EXPECT_TRUE(biceps_in_file().contains("sculpt")) << biceps_in_file().dump();
    EXPECT_TRUE(fs::exists(m.dir + "/arm.sculpt.vdb"));
    // One undo takes the whole stroke back.
    c.ask(R"({"event": "key_down", "key": "Z", "ctrl": true})");
    c.ask(R"({"event": "key_up", "key": "Z", "ctrl": true})");
    c.ask(R"({"event": "key_down", "key": "S", "ctrl": true})");
    c.ask(R"({"event": "key_up", "key": "S", "ctrl": true})");
    for (int i = 0; i < 100 && biceps_in_file().contains("sculpt"); ++i) ::usleep(50000);
    EXPECT_FALSE(biceps_in_file().contains("sculpt")) << biceps_in_file().dump();
    EXPECT_EQ(c.ask(R"({"quit": true})")["ok"], true);
  }
  const ViewRun viewer = m.finish();
  EXPECT_EQ(viewer.code, 0) << viewer.out;
  EXPECT_TRUE(fs::exists(m.dir + "/cursor.png")) << viewer.out;
  EXPECT_GT(warm_pixels(m.dir + "/sculpted.png", 0, 0, 1280, 720), 0);
}

// Skin paint mode: B, then a left drag across the upper arm is one paint_fat stroke whose path
// runs along the skin at rest; ] widens this brush (not the sculpt brush); Shift subtracts; a
// press off the skin paints and selects nothing; Ctrl+Z takes a whole stroke back; B again gives
// the click back to picking.
TEST(Viewer, PaintModeStrokesTheSkin) {
  ArmModeler m("paint");
  {
    SocketClient c(m.sock);
    ASSERT_TRUE(c.connected()) << "no socket at " << m.sock;
    const nlohmann::json st = state_when_ready(c);
    ASSERT_GT(st["skin_vertices"].get<long>(), 0) << st.dump();
    const nlohmann::json rest = c.ask(R"({"query": "skin", "positions": true})")["positions"];
    ASSERT_GT(rest.size(), 1000u);
    auto strokes = [&] {
      nlohmann::json s;
      for (int i = 0; i < 50; ++i) {
        s = c.ask(R"({"query": "scene"})")["scene"]["fat_paint"];
        ::usleep(20000);
      }
      return s;
    };
    c.ask(R"({"event": "key_down", "key": "B"})");
    c.ask(R"({"event": "key_up", "key": "B"})");
    c.ask(R"({"event": "key_down", "key": "right_bracket"})");
    c.ask(R"({"event": "key_up", "key": "right_bracket"})");
    const auto at = pixel_of(c.ask(R"({"query": "project", "muscle": "biceps"})"));
    std::vector<std::array<double, 2>> path;
    for (int k = -8; k <= 8; ++k) path.push_back({at[0] + 5.0 * k, at[1]});
    drag(c, path);
    nlohmann::json s = strokes();
    ASSERT_EQ(s.size(), 1u) << s.dump();
    EXPECT_EQ(s[0]["mode"], "add");
    EXPECT_NEAR(s[0]["radius"].get<double>(), 0.036, 1e-9);  // 0.03 widened by ] (20 %)
    EXPECT_NEAR(s[0]["amount"].get<double>(), 0.003, 1e-12);
    const nlohmann::json& p = s[0]["path"];
    ASSERT_GE(p.size(), 5u) << s.dump();
    EXPECT_LT(p.front()[0].get<double>(), p.back()[0].get<double>() - 0.02) << "the path runs along the arm";
    // Every point lies on the skin at rest: within an edge of one of its vertices.
    for (const auto& q : p) {
      double best = 1e9;
      for (const auto& v : rest)
        best = std::min(best, std::hypot(v[0].get<double>() - q[0].get<double>(), v[1].get<double>() - q[1].get<double>(),
                                         v[2].get<double>() - q[2].get<double>()));
      EXPECT_LT(best, 0.012) << q.dump();
    }
    // Shift subtracts.
    c.ask("{\"event\": \"mouse_move\", \"x\": " + std::to_string(path.front()[0]) + ", \"y\": " + std::to_string(at[1]) + "}");
    c.ask(R"({"event": "mouse_down", "button": "left", "shift": true})");
    c.ask("{\"event\": \"mouse_move\", \"x\": " + std::to_string(path.back()[0]) + ", \"y\": " + std::to_string(at[1]) + "}");
    c.ask(R"({"event": "mouse_up", "button": "left", "shift": true})");
    s = strokes();
    ASSERT_EQ(s.size(), 2u) << s.dump();
    EXPECT_EQ(s[1]["mode"], "subtract");
    // Off the skin: nothing painted, nothing selected.
    const auto empty = pixel_of(c.ask(R"({"query": "project", "point": [0.3, 0.6, 0]})"));
    drag(c, {{empty[0], empty[1]}, {empty[0] + 30, empty[1]}});
    EXPECT_EQ(strokes().size(), 2u);
    EXPECT_EQ(c.ask(R"({"query": "state"})")["selection"], nullptr);
    // One undo takes the whole last stroke back.
    c.ask(R"({"event": "key_down", "key": "Z", "ctrl": true})");
    c.ask(R"({"event": "key_up", "key": "Z", "ctrl": true})");
    s = strokes();
    ASSERT_EQ(s.size(), 1u) << s.dump();
    EXPECT_EQ(s[0]["mode"], "add");
    // Out of paint mode a click on the skin picks it again.
    c.ask(R"({"event": "key_down", "key": "B"})");
    c.ask(R"({"event": "key_up", "key": "B"})");
    click(c, at[0], at[1]);
    nlohmann::json sel;
    for (int i = 0; i < 50 && sel.is_null(); ++i, ::usleep(20000)) sel = c.ask(R"({"query": "state"})")["selection"];
    EXPECT_TRUE(sel.is_object() && sel.contains("vertex")) << sel.dump();
    EXPECT_EQ(strokes().size(), 1u);
    wait_idle(c);  // the undo's rebuild is done before the modeler quits
    EXPECT_EQ(c.ask(R"({"quit": true})")["ok"], true);
  }
  const ViewRun viewer = m.finish();
  EXPECT_EQ(viewer.code, 0) << viewer.out;
}

// While a sculpt stroke is drawn (the button still held), the skin already slides over the new
// shape: a still arm's skin, which moves well under a millimetre by itself, is pushed out by
// millimetres over the biceps before the release commits the stroke to the document.
TEST(Viewer, TheSkinSimulatesOverAStrokeWhileItIsDrawn) {
  ArmModeler m("sculpt_live");
  {
    SocketClient c(m.sock);
    ASSERT_TRUE(c.connected()) << "no socket at " << m.sock;
    const nlohmann::json st = state_when_ready(c);
    ASSERT_GT(st["skin_vertices"].get<long>(), 0) << st.dump();
    EXPECT_EQ(c.ask(R"({"show": {"skin": false}})")["ok"], true);
    const auto at = pixel_of(c.ask(R"({"query": "project", "muscle": "biceps"})"));
    click(c, at[0], at[1]);
    ASSERT_EQ(selection_after(c, {{"muscle", "biceps"}}), nlohmann::json({{"muscle", "biceps"}}));
    EXPECT_EQ(c.ask(R"({"show": {"skin": true}})")["ok"], true);
    c.ask(R"({"event": "key_down", "key": "S"})");
    c.ask(R"({"event": "key_up", "key": "S"})");
    for (int k = 0; k < 3; ++k) {
      c.ask(R"({"event": "key_down", "key": "right_bracket"})");
      c.ask(R"({"event": "key_up", "key": "right_bracket"})");
    }
    auto skin = [&] { return c.ask(R"({"query": "skin", "positions": true})")["positions"]; };
    auto largest_motion = [](const nlohmann::json& a, const nlohmann::json& b) {
      double m = 0;
      for (size_t i = 0; i < a.size() && i < b.size(); ++i)
        m = std::max(m, std::hypot(a[i][0].get<double>() - b[i][0].get<double>(), a[i][1].get<double>() - b[i][1].get<double>(),
                                   a[i][2].get<double>() - b[i][2].get<double>()));
      return m;
    };
    ::usleep(2000000);  // settled
    const nlohmann::json a = skin();
    ::usleep(1000000);
    const nlohmann::json b = skin();
    const double still = largest_motion(a, b);
    EXPECT_LT(still, 5e-4) << "the still arm's skin moved " << still << " m in a second";
    auto move = [&](double x, double y) {
      c.ask("{\"event\": \"mouse_move\", \"x\": " + std::to_string(x) + ", \"y\": " + std::to_string(y) + "}");
      c.ask(R"({"event": "wait", "frames": 1})");
    };
    move(at[0] - 15, at[1]);
    c.ask(R"({"event": "mouse_down", "button": "left"})");
    for (int pass = 0; pass < 4; ++pass)
      for (int k = 0; k <= 25; ++k) move(at[0] + (pass % 2 ? 15 - 1.2 * k : -15 + 1.2 * k), at[1] - 0.1 * k);
    ::usleep(1500000);
    const double pushed = largest_motion(b, skin());
    EXPECT_GT(pushed, 2e-3) << "during the stroke the skin moved only " << pushed << " m";
    EXPECT_EQ(c.ask(R"({"query": "state"})")["can_undo"], false) << "committed before the release";
    c.ask(R"({"event": "mouse_up", "button": "left"})");
    bool committed = false;
    for (int i = 0; i < 100 && !committed; ++i, ::usleep(20000)) committed = c.ask(R"({"query": "state"})")["can_undo"] == true;
    EXPECT_TRUE(committed) << "the release committed no command";
    wait_idle(c);  // the stroke's rebuild is done before the modeler quits
    EXPECT_EQ(c.ask(R"({"quit": true})")["ok"], true);
  }
  const ViewRun viewer = m.finish();
  EXPECT_EQ(viewer.code, 0) << viewer.out;
}
