#include "app/args.h"

#include <pthread.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "core/files.h"
#include "core/numbers.h"

namespace leman::app {

std::string Args::get(const std::string& k) const {
  auto it = opt.find(k);
  if (it == opt.end()) throw Usage("missing required option --" + k);
  return it->second;
}

Args parse(int argc, char** argv, int first, const std::set<std::string>& valued,
           const std::set<std::string>& flags) {
  Args a;
  for (int i = first; i < argc; ++i) {
    std::string s = argv[i];
    if (s.rfind("--", 0) == 0) {
      const std::string k = s.substr(2);
      if (flags.count(k)) {
        a.opt[k] = "";
      } else if (valued.count(k)) {
        if (i + 1 >= argc) throw Usage("option --" + k + " needs a value");
        a.opt[k] = argv[++i];
      } else {
        throw Usage("unknown option " + excerpt(s));
      }
    } else {
      a.pos.push_back(s);
    }
  }
  return a;
}

double parse_number(const std::string& s, const std::string& what) {
  double v = 0;
  if (!parse_decimal(s, v))
    throw Usage(what + " must be a decimal number, got '" + excerpt(s) + "'");
  return v;
}

int parse_int(const std::string& s, const std::string& what, int lo, int hi) {
  int64_t v = 0;
  if (!parse_integer(s, lo, hi, v))
    throw Usage(what + " must be a decimal integer within [" + std::to_string(lo) + ", " +
                std::to_string(hi) + "], got '" + excerpt(s) + "'");
  return int(v);
}

void parse_size(const Args& a, int& width, int& height, int lo_w, int lo_h, const char* example) {
  if (!a.has("size")) return;
  const std::string sz = a.get("size");
  const auto x = sz.find('x');
  if (x == std::string::npos) throw Usage(std::string("--size must look like ") + example);
  width = parse_int(sz.substr(0, x), "--size width", lo_w, 8192);
  height = parse_int(sz.substr(x + 1), "--size height", lo_h, 8192);
}

std::string output_path(const Args& a, const std::string& key,
                        const std::vector<std::string>& inputs) {
  const std::string out = a.get(key);
  if (out.empty()) throw Usage("--" + key + " must name a file or folder, got \"\"");
  for (const auto& in : inputs)
    if (!in.empty() && same_file(out, in))
      throw Usage("--" + key + " " + excerpt(out) + " is the input " + excerpt(in) +
                  "; refusing to write over it");
  return out;
}

std::string one_scene(const Args& a, const char* cmd) {
  if (a.pos.size() != 1) throw Usage(std::string(cmd) + " takes exactly one SCENE file");
  return a.pos[0];
}

std::string shell_words(const std::vector<std::string>& words) {
  std::string out;
  for (const auto& w : words) {
    if (!out.empty()) out += ' ';
    const bool plain = !w.empty() && w.find_first_not_of(
                                         "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                         "0123456789_./:,=+-@%") == std::string::npos;
    if (plain) {
      out += w;
      continue;
    }
    out += '\'';
    for (char c : w) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
    out += '\'';
  }
  return out;
}

std::string data_dir() {
  // Installed: <prefix>/bin/leman beside <prefix>/share/leman/characters.
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const std::filesystem::path installed = exe.parent_path().parent_path() / "share" / "leman";
    if (std::filesystem::is_directory(installed / "characters", ec)) return installed.string();
  }
  return LEMAN_DATA_DIR;
}

namespace {

// Ctrl-C (SIGINT) or SIGTERM asks long work to stop cleanly through its progress callback; the
// signal is kept for the exit status.
std::atomic<int> g_stop_signal{0};
extern "C" void on_interrupt(int sig) { g_stop_signal = sig; }

bool g_line_open = false;  // a live progress line on a terminal is waiting for its end

}  // namespace

void stop_on_signals() {
  // Interrupted system calls restart: only the flag changes, the work decides when to stop.
  struct sigaction sa {};
  sa.sa_handler = on_interrupt;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
}

int stop_signal() { return g_stop_signal; }

std::string signal_name(int sig) {
  if (sig == SIGINT) return "Ctrl-C (SIGINT)";
  if (sig == SIGTERM) return "SIGTERM";
  return "signal " + std::to_string(sig);
}

void end_by_signal(int sig) {
  std::cout.flush();
  std::fflush(nullptr);
  std::signal(sig, SIG_DFL);
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, sig);
  ::pthread_sigmask(SIG_UNBLOCK, &set, nullptr);
  std::raise(sig);
  ::_exit(128 + sig);  // only if the signal did not end the process
}

void end_progress_line() {
  if (!g_line_open) return;
  std::fprintf(stderr, "\n");
  g_line_open = false;
}

bool stderr_progress(double f, const std::string& stage) {
  if (g_stop_signal) return false;
  static const bool tty = ::isatty(2);
  static int last_decile = -1;
  if (tty) {
    std::fprintf(stderr, "\r%5.1f%%  %-40s", 100.0 * f, stage.c_str());
    g_line_open = f < 1.0;
    if (f >= 1.0) std::fprintf(stderr, "\n");
  } else {
    const int decile = int(f * 10 + 1e-9);
    if (decile != last_decile || f >= 1.0) {
      if (decile != last_decile) std::fprintf(stderr, "%5.1f%%  %s\n", 100.0 * f, stage.c_str());
      last_decile = f >= 1.0 ? -1 : decile;
    }
  }
  std::fflush(stderr);
  return true;
}

void warn_about_skin(const model::Rig& rig) {
  if (rig.skin_clean.components_dropped > 0)
    std::fprintf(stderr,
                 "leman: warning: the muscles form %d separate pieces; the skin covers only the "
                 "largest (move the muscles so they overlap, or raise fat.thickness)\n",
                 rig.skin_clean.components_dropped + 1);
}

}  // namespace leman::app
