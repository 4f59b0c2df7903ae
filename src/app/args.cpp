#include "app/args.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>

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
  if (!parse_decimal(s, v)) throw Usage(what + " must be a decimal number, got '" + excerpt(s) + "'");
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

std::string output_path(const Args& a, const std::string& key, const std::vector<std::string>& inputs) {
  const std::string out = a.get(key);
  if (out.empty()) throw Usage("--" + key + " must name a file or folder, got \"\"");
  for (const auto& in : inputs)
    if (!in.empty() && same_file(out, in))
      throw Usage("--" + key + " " + excerpt(out) + " is the input " + excerpt(in) + "; refusing to write over it");
  return out;
}

std::string one_scene(const Args& a, const char* cmd) {
  if (a.pos.size() != 1) throw Usage(std::string(cmd) + " takes exactly one SCENE file");
  return a.pos[0];
}

namespace {

// Ctrl-C (SIGINT) or SIGTERM asks long work to stop cleanly through its progress callback.
std::atomic<bool> g_interrupted{false};
extern "C" void on_interrupt(int) { g_interrupted = true; }

}  // namespace

void stop_on_signals() {
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
}

bool stderr_progress(double f, const std::string& stage) {
  if (g_interrupted) return false;
  static const bool tty = ::isatty(2);
  static int last_decile = -1;
  if (tty) {
    std::fprintf(stderr, "\r%5.1f%%  %-40s", 100.0 * f, stage.c_str());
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
