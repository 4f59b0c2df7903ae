#include "app/plot.h"
#include "app/args.h"
#include "app/subcommands.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/error.h"
#include "core/files.h"
#include "document/json_node.h"
#include "ui/png.h"

#define STB_EASY_FONT_IMPLEMENTATION
#include <stb_easy_font.h>

namespace leman::app {
namespace {

struct Rgb {
  unsigned char r, g, b;
};

// A top-down RGB canvas with lines, rectangles and stb_easy_font text.
class Canvas {
 public:
  Canvas(int w, int h) : w_(w), h_(h), px_(size_t(w) * size_t(h), Rgb{255, 255, 255}) {}
  void dot(int x, int y, Rgb c) {
    if (x >= 0 && y >= 0 && x < w_ && y < h_) px_[size_t(y) * size_t(w_) + size_t(x)] = c;
  }
  void rect(int x0, int y0, int x1, int y1, Rgb c) {
    for (int y = std::max(0, y0); y < std::min(h_, y1); ++y)
      for (int x = std::max(0, x0); x < std::min(w_, x1); ++x) dot(x, y, c);
  }
  void line(double x0, double y0, double x1, double y1, Rgb c, int thick = 1) {
    const int n = int(std::max(std::abs(x1 - x0), std::abs(y1 - y0))) + 1;
    for (int i = 0; i <= n; ++i) {
      const double t = double(i) / n;
      const int x = int(std::lround(x0 + t * (x1 - x0))), y = int(std::lround(y0 + t * (y1 - y0)));
      rect(x - thick / 2, y - thick / 2, x - thick / 2 + thick, y - thick / 2 + thick, c);
    }
  }
  void text(int x, int y, const std::string& s, Rgb c, int scale = 2) {
    static char buf[60000];
    const int quads = stb_easy_font_print(0, 0, const_cast<char*>(s.c_str()), nullptr, buf, sizeof buf);
    const float* v = reinterpret_cast<const float*>(buf);
    for (int q = 0; q < quads; ++q) {
      const float* a = v + q * 16;  // 4 vertices of x, y, z, colour
      const float x0 = a[0], y0 = a[1], x1 = a[8], y1 = a[9];
      rect(x + int(x0 * scale), y + int(y0 * scale), x + int(x1 * scale), y + int(y1 * scale), c);
    }
  }
  std::vector<unsigned char> rgba_bottom_up() const {
    std::vector<unsigned char> out(size_t(w_) * size_t(h_) * 4);
    for (int y = 0; y < h_; ++y)
      for (int x = 0; x < w_; ++x) {
        const Rgb& p = px_[size_t(h_ - 1 - y) * size_t(w_) + size_t(x)];
        unsigned char* o = &out[(size_t(y) * size_t(w_) + size_t(x)) * 4];
        o[0] = p.r;
        o[1] = p.g;
        o[2] = p.b;
        o[3] = 255;
      }
    return out;
  }

 private:
  int w_, h_;
  std::vector<Rgb> px_;
};

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}

}  // namespace

void plot_bake(const std::string& dir, const std::string& png, int width, int height) {
  const std::string path = join_path(dir, "bake.json");
  const nlohmann::json meta = model::read_json_file(path);
  if (!meta.contains("frames") || !meta["frames"].is_array() || meta["frames"].empty())
    throw Error(path + ": no frames to plot");
  // Each series with its bar (0: none); the joint checks only where bake.json records them.
  struct Series {
    const char* key;
    const char* title;
    double scale;
    Rgb colour;
    double bar;
    const char* bar_label;
  };
  const double half_voxel =
      0.5 * (meta.contains("voxel_size") && meta["voxel_size"].is_number() ? meta["voxel_size"].get<double>() : 0.0) * 1e3;
  const auto& frames = meta["frames"];
  const size_t n = frames.size();
  std::vector<Series> series = {{"max_penetration", "max vertex penetration (mm)", 1e3, {200, 40, 40}, half_voxel, "half a voxel"}};
  if (frames[0].contains("surface_penetration"))
    series.push_back({"surface_penetration", "deepest skin triangle point inside a muscle (mm)", 1e3, {170, 30, 110},
                      half_voxel, "half a voxel"});
  if (frames[0].contains("self_intersections"))
    series.push_back({"self_intersections", "self-intersecting triangle pairs", 1.0, {120, 40, 170}, 0, ""});
  if (frames[0].contains("rest_motion"))
    series.push_back({"rest_motion", "largest vertex motion per frame while the posture is still (mm)", 1e3,
                      {20, 140, 120}, 1.0, "1 mm"});
  if (frames[0].contains("stretch"))
    series.push_back({"stretch", "largest skin triangle area over its rest area", 1.0, {90, 110, 30}, 0, ""});
  series.push_back({"max_fat_violation", "max fat violation (mm)", 1e3, {200, 120, 20}, 0, ""});
  series.push_back({"ms", "frame simulation time (ms)", 1.0, {30, 90, 190}, 0, ""});
  std::vector<double> times(n);
  for (size_t f = 0; f < n; ++f) {
    if (!frames[f].contains("time") || !frames[f]["time"].is_number())
      throw Error(path + ": frames[" + std::to_string(f) + "]: missing time");
    times[f] = frames[f]["time"];
  }
  const double t_end = std::max(times.back(), 1e-9);
  Canvas c(width, height);
  const std::string scene = meta.contains("scene") && meta["scene"].is_string() ? meta["scene"].get<std::string>() : "";
  const long vertices = meta.contains("vertices") && meta["vertices"].is_number() ? meta["vertices"].get<long>() : 0;
  const std::string title = "LEMAN bake " + scene + ": " + std::to_string(n) + " frames, " +
                            std::to_string(vertices) + " skin vertices";
  c.text(16, 10, title, {20, 20, 20});
  const int panels = int(series.size());
  const int top = 40, left = 90, right = width - 20;
  const int panel_h = (height - top - 30) / panels;
  for (int k = 0; k < panels; ++k) {
    const Series& s = series[size_t(k)];
    // A missing value (null: no rest motion while the posture moves) leaves a gap.
    std::vector<double> y(n, std::nan(""));
    for (size_t f = 0; f < n; ++f) {
      if (!frames[f].contains(s.key))
        throw Error(path + ": frames[" + std::to_string(f) + "]: missing " + s.key);
      if (frames[f][s.key].is_null()) continue;
      if (!frames[f][s.key].is_number())
        throw Error(path + ": frames[" + std::to_string(f) + "]: " + s.key + " is not a number");
      y[f] = frames[f][s.key].get<double>() * s.scale;
    }
    double y_max = s.bar * 1.25;  // the bar is always in view
    for (double v : y)
      if (std::isfinite(v)) y_max = std::max(y_max, v);
    if (!(y_max > 0)) y_max = 1;
    y_max *= 1.1;
    const int y0 = top + k * panel_h + 18, y1 = top + (k + 1) * panel_h - 8;
    c.text(left, y0 - 16, s.title, {20, 20, 20});
    c.rect(left, y0, right, y1, {246, 246, 246});
    for (int g = 0; g <= 4; ++g) {
      const int gy = y1 - (y1 - y0) * g / 4;
      c.line(left, gy, right, gy, {215, 215, 215});
      c.text(8, gy - 6, fmt(y_max * g / 4), {90, 90, 90}, 1);
    }
    auto px = [&](double t) { return left + (right - left) * t / t_end; };
    auto py = [&](double v) { return y1 - (y1 - y0) * std::clamp(v / y_max, 0.0, 1.0); };
    if (s.bar > 0) {
      for (double x = left; x < right; x += 12) c.line(x, py(s.bar), std::min<double>(x + 6, right), py(s.bar), {230, 60, 60});
      c.text(right - 150, int(py(s.bar)) - 14, s.bar_label, {200, 40, 40}, 1);
    }
    for (size_t f = 1; f < n; ++f)
      if (std::isfinite(y[f - 1]) && std::isfinite(y[f])) c.line(px(times[f - 1]), py(y[f - 1]), px(times[f]), py(y[f]), s.colour, 2);
    for (size_t f = 0; f < n; ++f)  // lone values (after a gap) as dots
      if (std::isfinite(y[f]) && (f == 0 || !std::isfinite(y[f - 1])) && (f + 1 == n || !std::isfinite(y[f + 1])))
        c.rect(int(px(times[f])) - 2, int(py(y[f])) - 2, int(px(times[f])) + 3, int(py(y[f])) + 3, s.colour);
    c.line(left, y1, right, y1, {60, 60, 60});
    c.line(left, y0, left, y1, {60, 60, 60});
  }
  c.text(left, height - 22, "time (s): 0 to " + fmt(t_end), {60, 60, 60});
  ui::write_png(png, width, height, c.rgba_bottom_up());
}

int cmd_plot(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"out", "size"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman plot BAKE_DIR --out PNG [--size WxH]\n"
                 "  Plots the bake's per-frame statistics from BAKE_DIR/bake.json: max vertex\n"
                 "  penetration and the deepest skin triangle point inside a muscle (with the\n"
                 "  half-voxel bar), self-intersecting triangle pairs, the skin's motion while the\n"
                 "  posture is still (with the 1 mm bar), max fat violation and simulation time.\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("plot takes exactly one BAKE_DIR");
  int w = 960, h = 960;
  parse_size(a, w, h, 200, 200, "960x960");
  plot_bake(a.pos[0], output_path(a, "out", {}), w, h);
  std::fprintf(stderr, "plotted %s\n", a.get("out").c_str());
  return 0;
}

}  // namespace leman::app
