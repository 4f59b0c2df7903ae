#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <thread>

#include "core/error.h"
#include "implicit/block_table.h"
#include "implicit/chunk_mesh.h"
#include "implicit/dab_kernels.h"
#include "implicit/sculpt.h"
#include "implicit/sculpt_session.h"
#include "implicit/superquadric.h"
#include "implicit/union_query.h"

using namespace leman;
using namespace leman::implicit;

namespace {

LevelSet ball(double r = 0.03, double dx = 0.002) {
  const Superquadric s{Vec3(r, r, r), 1, 1};
  Box3 b;
  b.extend(-s.axes);
  b.extend(s.axes);
  return LevelSet::from_field([s](const Vec3& p) { return radial_distance(s, p); }, b,
                              {dx, 4 * dx});
}

}  // namespace

TEST(Sculpt, AddGrowsAndSubtractShrinks) {
  const LevelSet base = ball();
  const double v0 = base.volume();
  const LevelSet added = sculpt(base, {Brush::add, Vec3(0.03, 0, 0), 0.012, 1.0});
  const LevelSet cut = sculpt(base, {Brush::subtract, Vec3(0.03, 0, 0), 0.012, 1.0});
  EXPECT_GT(added.volume(), v0 * 1.01);
  EXPECT_LT(cut.volume(), v0 * 0.99);
  // Where the brush went: outside became inside, inside became outside; far away nothing moved.
  EXPECT_GT(base.value(Vec3(0.036, 0, 0)), 0);
  EXPECT_LT(added.value(Vec3(0.036, 0, 0)), 0);
  EXPECT_LT(base.value(Vec3(0.025, 0, 0)), 0);
  EXPECT_GT(cut.value(Vec3(0.025, 0, 0)), 0);
  EXPECT_NEAR(added.value(Vec3(-0.03, 0, 0)), base.value(Vec3(-0.03, 0, 0)), 1e-4);
  // The result is a true signed distance with a filled interior, like the original.
  EXPECT_NEAR(added.value(Vec3(0.042, 0, 0)), 0.0, 0.002);
  EXPECT_NEAR(added.value(Vec3::Zero()), -0.03, 0.002);
  EXPECT_EQ(added.exterior_width(), base.exterior_width());
  // Strength scales the brush sphere.
  EXPECT_LT(sculpt(base, {Brush::add, Vec3(0.03, 0, 0), 0.012, 0.5}).volume(), added.volume());
}

TEST(Sculpt, SmoothLowersMeanCurvature) {
  const LevelSet bumpy = sculpt(ball(), {Brush::add, Vec3(0.032, 0, 0), 0.008, 1.0});
  const LevelSet smooth = sculpt(bumpy, {Brush::smooth, Vec3(0.034, 0, 0), 0.02, 1.0});
  EXPECT_LT(mean_abs_curvature(smooth), mean_abs_curvature(bumpy));
  // The untouched side keeps its shape.
  EXPECT_NEAR(smooth.value(Vec3(-0.03, 0, 0)), bumpy.value(Vec3(-0.03, 0, 0)), 5e-4);
}

TEST(Sculpt, StrokesAreChecked) {
  const LevelSet base = ball();
  EXPECT_THROW(sculpt(base, {Brush::add, Vec3::Zero(), -1, 1}), Error);
  EXPECT_THROW(sculpt(base, {Brush::add, Vec3::Zero(), 0.01, 0}), Error);
  EXPECT_THROW(sculpt(base, {Brush::add, Vec3::Zero(), 0.01, 1.5}), Error);
  EXPECT_THROW(sculpt(base, {Brush::subtract, Vec3::Zero(), 0.1, 1}), Error);  // removes it all
  EXPECT_THROW(parse_brush("wobble"), Error);
  EXPECT_EQ(parse_brush("smooth"), Brush::smooth);
  EXPECT_EQ(parse_brush("pinch"), Brush::pinch);
}

TEST(Sculpt, VdbRoundTripIsExact) {
  const LevelSet a = sculpt(ball(), {Brush::add, Vec3(0.03, 0.01, 0), 0.01, 1.0});
  const LevelSet b = ball(0.02);
  const std::string path = "/tmp/leman_test_sculpt.vdb";
  write_vdb(path, {{"biceps", a}, {"triceps", b}});
  const auto back = read_vdb(path);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_TRUE(identical(back.at("biceps"), a));
  EXPECT_TRUE(identical(back.at("triceps"), b));
  EXPECT_FALSE(identical(back.at("triceps"), a));
  EXPECT_EQ(back.at("biceps").value(Vec3(0.01, 0.02, 0.003)), a.value(Vec3(0.01, 0.02, 0.003)));
}

TEST(Sculpt, MissingOrCorruptVdbIsAClearError) {
  try {
    read_vdb("/tmp/no_such_leman.vdb");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/tmp/no_such_leman.vdb"), std::string::npos) << e.what();
  }
  const std::string bad = "/tmp/leman_test_corrupt.vdb";
  std::ofstream(bad) << "this is not a vdb file at all";
  EXPECT_THROW(read_vdb(bad), Error);
  // A truncated real file.
  write_vdb("/tmp/leman_test_whole.vdb", {{"m", ball()}});
  std::ifstream in("/tmp/leman_test_whole.vdb", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream("/tmp/leman_test_truncated.vdb", std::ios::binary)
      << bytes.substr(0, bytes.size() / 2);
  EXPECT_THROW(read_vdb("/tmp/leman_test_truncated.vdb"), Error);
}

TEST(Sculpt, WiderBand) {
  const LevelSet base = ball();
  const LevelSet wide = with_band(base, 0.02);
  EXPECT_GE(wide.exterior_width(), 0.0199);
  EXPECT_NEAR(wide.value(Vec3(0.045, 0, 0)), 0.015, 0.002);
  EXPECT_TRUE(identical(with_band(base, 0.001), base));
  // The grid keeps its band in single precision: a band asked for in double, a rounding wider
  // than the float, is the same band, not a rebuild (which moves the whole surface).
  Box3 box;
  box.extend(Vec3::Constant(-0.03));
  box.extend(Vec3::Constant(0.03));
  const LevelSet built =
      LevelSet::from_field([](const Vec3& p) { return p.norm() - 0.03; }, box, {0.003, 0.017});
  EXPECT_NE(built.exterior_width(), 0.017);
  EXPECT_TRUE(with_band(built, 0.017).shares(built));
  EXPECT_FALSE(with_band(built, 0.018).shares(built));
}

// --- The brush engine: brushes, strokes, symmetry, sessions and snapshots ---

namespace {

// A muscle-like superquadric: long along x, a round 3 cm cross-section.
const LevelSet& muscle() {
  static const LevelSet m = [] {
    const Superquadric s{Vec3(0.1, 0.03, 0.03), 1, 1};
    Box3 b;
    b.extend(-s.axes);
    b.extend(s.axes);
    return LevelSet::from_field([s](const Vec3& p) { return radial_distance(s, p); }, b,
                                {0.0025, 0.01});
  }();
  return m;
}

const LevelSet& sphere4() {
  static const LevelSet m = ball(0.04, 0.003);
  return m;
}

// Height of the surface above (x, z): the zero of the level set along +y, by bisection.
double height(const LevelSet& ls, double x, double z, double top = 0.07) {
  double lo = 0, hi = top;
  if (ls.value(Vec3(x, lo, z)) >= 0) return 0;
  for (int i = 0; i < 50; ++i) {
    const double mid = 0.5 * (lo + hi);
    (ls.value(Vec3(x, mid, z)) < 0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// Half-width of the surface at height y above the axis, along +z, by bisection.
double half_width(const LevelSet& ls, double x, double y) {
  double lo = 0, hi = 0.06;
  if (ls.value(Vec3(x, y, lo)) >= 0) return 0;
  for (int i = 0; i < 50; ++i) {
    const double mid = 0.5 * (lo + hi);
    (ls.value(Vec3(x, y, mid)) < 0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// A stroke of `brush` along a polyline, applied in a fresh session; the finished level set.
LevelSet stroke(const LevelSet& ls, const BrushSettings& b, const std::vector<Vec3>& path,
                const Symmetry& sym = {}) {
  SculptSession s(ls);
  s.begin_stroke(b, sym);
  s.dabs(lay_dabs(path, b.spacing * b.radius));
  s.end_stroke();
  return s.finish();
}

BrushSettings settings(Brush brush, double radius = 0.015, double strength = 0.5) {
  BrushSettings b;
  b.brush = brush;
  b.radius = radius;
  b.strength = strength;
  return b;
}

// The path along the top of muscle(), from x = -a to x = a.
std::vector<Vec3> top_path(double a = 0.03) { return {Vec3(-a, 0.03, 0), Vec3(a, 0.03, 0)}; }

// Voxel index box holding every stored voxel of both level sets.
void index_box(const LevelSet& a, const LevelSet& b, Eigen::Vector3i& lo, Eigen::Vector3i& hi) {
  Box3 box = a.bounds();
  box.extend(b.bounds());
  box = box.padded(2 * a.voxel_size());
  lo = (box.min / a.voxel_size()).array().floor().cast<int>();
  hi = (box.max / a.voxel_size()).array().ceil().cast<int>();
}

}  // namespace

TEST(Brush, FalloffCurvesAreBlenders) {
  for (Falloff f : {Falloff::smooth, Falloff::sphere, Falloff::sharp, Falloff::constant}) {
    EXPECT_EQ(falloff(f, 0), 1.0) << falloff_name(f);
    EXPECT_EQ(falloff(f, 1), 0.0) << falloff_name(f);
    EXPECT_EQ(falloff(f, 1.5), 0.0) << falloff_name(f);
    EXPECT_EQ(parse_falloff(falloff_name(f)), f);
    // The moment is the integral of f(q) q over [0, 1] (midpoint rule).
    double m = 0;
    const int n = 20000;
    for (int i = 0; i < n; ++i) m += falloff(f, (i + 0.5) / n) * (i + 0.5) / n / n;
    EXPECT_NEAR(falloff_moment(f), m, 1e-4) << falloff_name(f);
  }
  EXPECT_NEAR(falloff(Falloff::smooth, 0.5), 0.5, 1e-12);
  EXPECT_NEAR(falloff(Falloff::sphere, 0.5), std::sqrt(0.75), 1e-12);
  EXPECT_NEAR(falloff(Falloff::sharp, 0.5), 0.25, 1e-12);
  EXPECT_THROW(parse_falloff("soft"), Error);
}

TEST(Brush, SpacingAttenuationAndAmplitude) {
  // Constant falloff, dabs half a radius apart: a point of the line lies within one radius of
  // four dabs at most.
  EXPECT_NEAR(overlap(Falloff::constant, 0.5), 4.0, 1e-12);
  // The smooth curve's sum is close to its integral over the spacing: 2 * 0.5 / 0.15.
  EXPECT_NEAR(overlap(Falloff::smooth, 0.15), 1 / 0.15, 0.05);
  EXPECT_EQ(overlap(Falloff::smooth, 3.0), 1.0);  // dabs too far apart to overlap
  BrushSettings b = settings(Brush::draw, 0.02, 0.8);
  EXPECT_NEAR(dab_amplitude(b), kDisplacementScale * 0.8 * 0.02 / overlap(b.falloff, b.spacing),
              1e-15);
  EXPECT_NEAR(dab_amplitude(b, 0.5), 0.5 * dab_amplitude(b), 1e-15);
  b.brush = Brush::smooth;
  EXPECT_EQ(dab_amplitude(b), 0.0);
  EXPECT_EQ(dab_fraction(b), 0.8);
  // Swept volume: 2 pi A R^2 m1 per dab, signed.
  b.brush = Brush::carve;
  const std::vector<Dab> dabs(7);
  const double one = 2 * M_PI * dab_amplitude(b) * 0.02 * 0.02 * falloff_moment(b.falloff);
  EXPECT_NEAR(*swept_volume(b, dabs), -7 * one, 1e-18);
  b.brush = Brush::pinch;
  EXPECT_FALSE(swept_volume(b, dabs).has_value());
  b.strength = 0;
  EXPECT_THROW(check_settings(b), Error);
  b.strength = 1;
  b.radius = -0.01;
  EXPECT_THROW(check_settings(b), Error);
}

TEST(Brush, IncrementalPathGivesTheSameDabs) {
  const std::vector<Vec3> path{Vec3(0, 0, 0), Vec3(0.013, 0.002, 0), Vec3(0.02, 0.011, -0.004),
                               Vec3(0.021, 0.03, 0.001), Vec3(0.05, 0.031, 0.002)};
  const double spacing = 0.0031;
  const std::vector<Dab> whole = lay_dabs(path, spacing);
  // Frame by frame, each frame repeating the last point of the one before.
  DabSpacer spacer(spacing);
  std::vector<Dab> pieces;
  spacer.extend(std::vector<Vec3>{path[0], path[1]}, pieces);
  spacer.extend(std::vector<Vec3>{path[1], path[2], path[3]}, pieces);
  spacer.extend(path[3], pieces);
  spacer.extend(path[4], pieces);
  ASSERT_EQ(pieces.size(), whole.size());
  for (size_t i = 0; i < whole.size(); ++i) {
    EXPECT_EQ(pieces[i].centre, whole[i].centre) << i;  // bit for bit
    EXPECT_EQ(pieces[i].displacement, whole[i].centre - whole[0].centre) << i;
  }
  // Dabs lie `spacing` apart along the path's length.
  double length = 0;
  for (size_t i = 1; i < path.size(); ++i) length += (path[i] - path[i - 1]).norm();
  EXPECT_EQ(whole.size(), size_t(std::floor(length / spacing)) + 1);
  EXPECT_NEAR((whole[1].centre - whole[0].centre).norm(), spacing, 1e-15);
  EXPECT_THROW(DabSpacer(0.0), Error);
}

TEST(Brush, MirrorImagesInBlendersOrder) {
  Symmetry s;
  s.x = s.z = true;
  s.centre = Vec3(0.01, 0, 0);
  const Dab d{Vec3(0.03, 0.02, 0.005), Vec3(0.001, 0.002, 0.003), 0.7};
  const std::vector<Dab> m = mirrored(d, s);
  ASSERT_EQ(m.size(), 4u);  // itself, x, z, xz
  EXPECT_EQ(m[0].centre, d.centre);
  EXPECT_EQ(m[1].centre, Vec3(2 * 0.01 - 0.03, 0.02, 0.005));
  EXPECT_EQ(m[2].centre, Vec3(0.03, 0.02, -0.005));
  EXPECT_EQ(m[3].centre, Vec3(2 * 0.01 - 0.03, 0.02, -0.005));
  EXPECT_EQ(m[3].displacement, Vec3(-0.001, 0.002, -0.003));
  EXPECT_EQ(m[3].pressure, 0.7);
  EXPECT_EQ(mirror_masks(s), (std::vector<int>{0, 1, 4, 5}));
}

TEST(SculptBrush, DrawRaisesAndCarveLowersAlongTheNormal) {
  const LevelSet& m = muscle();
  const double h0 = height(m, 0, 0);
  const LevelSet up = stroke(m, settings(Brush::draw), top_path());
  const LevelSet down = stroke(m, settings(Brush::carve), top_path());
  // A long stroke raises about kDisplacementScale * strength * radius at its middle.
  const double ridge = kDisplacementScale * 0.5 * 0.015;
  EXPECT_GT(height(up, 0, 0) - h0, 0.6 * ridge);
  EXPECT_LT(height(up, 0, 0) - h0, 1.4 * ridge);
  EXPECT_LT(height(down, 0, 0) - h0, -0.6 * ridge);
  EXPECT_GT(height(down, 0, 0) - h0, -1.4 * ridge);
  // Beyond the brush nothing moves.
  EXPECT_EQ(height(up, 0.07, 0), height(m, 0.07, 0));
  EXPECT_EQ(up.value(Vec3(0, -0.03, 0)), m.value(Vec3(0, -0.03, 0)));
}

TEST(SculptBrush, InflateGrowsAndDeflateShrinks) {
  const LevelSet& m = muscle();
  const LevelSet fat = stroke(m, settings(Brush::inflate), top_path());
  const LevelSet thin = stroke(m, settings(Brush::deflate), top_path());
  EXPECT_GT(fat.volume(), m.volume());
  EXPECT_LT(thin.volume(), m.volume());
  EXPECT_GT(height(fat, 0, 0), height(m, 0, 0) + 0.001);
  EXPECT_LT(height(thin, 0, 0), height(m, 0, 0) - 0.001);
  // Inflate moves along the local normal: the flanks under the brush move out sideways too.
  EXPECT_GT(half_width(fat, 0, 0.028), half_width(m, 0, 0.028) + 0.0002);
}

TEST(SculptBrush, FlattenReducesTheHeightVarianceUnderTheBrush) {
  const LevelSet& m = muscle();
  const LevelSet flat = stroke(m, settings(Brush::flatten, 0.015, 1.0), top_path(0.01));
  const auto variance = [](const LevelSet& ls) {
    std::vector<double> h;
    for (double x = -0.008; x <= 0.008; x += 0.002)
      for (double z = -0.008; z <= 0.008; z += 0.002) h.push_back(height(ls, x, z));
    double mean = 0, var = 0;
    for (double v : h) mean += v / double(h.size());
    for (double v : h) var += (v - mean) * (v - mean) / double(h.size());
    return var;
  };
  EXPECT_LT(variance(flat), 0.7 * variance(m));
}

TEST(SculptBrush, PinchPullsTheSurfaceTowardsTheStrokeLine) {
  const LevelSet& m = muscle();
  const LevelSet pinched = stroke(m, settings(Brush::pinch, 0.015, 1.0), top_path());
  // The cross-section narrows below the stroke line: points on the flanks moved towards it.
  EXPECT_LT(half_width(pinched, 0, 0.028), half_width(m, 0, 0.028) - 0.0003);
  // Crease pinches and cuts in: the top goes down too.
  const LevelSet creased = stroke(m, settings(Brush::crease, 0.015, 1.0), top_path());
  EXPECT_LT(half_width(creased, 0, 0.028), half_width(m, 0, 0.028) - 0.0003);
  EXPECT_LT(height(creased, 0, 0), height(m, 0, 0) - 0.0005);
}

TEST(SculptBrush, GrabMovesTheRegionByThePointersDisplacement) {
  const LevelSet& m = muscle();
  BrushSettings b = settings(Brush::grab, 0.015, 1.0);
  const Vec3 start(0, 0.03, 0), lift(0, 0.004, 0.002);
  SculptSession s(m);
  s.begin_stroke(b);
  // The pointer moves in small steps; only the total displacement matters.
  for (int i = 1; i <= 8; ++i) s.dab({start + lift * (i / 8.0), lift * (i / 8.0), 1.0});
  s.end_stroke();
  const LevelSet grabbed = s.finish();
  // The top point at the grab's centre moved by the displacement (falloff 1 there).
  const double h0 = height(m, 0, 0), h1 = height(grabbed, 0, 0.002);
  EXPECT_NEAR(h1 - h0, 0.004, 0.0008);
  EXPECT_EQ(height(grabbed, 0.05, 0), height(m, 0.05, 0));
  // The same grab in one dab gives the same field.
  SculptSession once(m);
  once.begin_stroke(b);
  once.dab({start, Vec3::Zero(), 1.0});
  once.dab({start + lift, lift, 1.0});
  once.end_stroke();
  const LevelSet one = once.finish();
  EXPECT_NEAR(one.value(Vec3(0, 0.032, 0.001)), grabbed.value(Vec3(0, 0.032, 0.001)), 1e-4);
}

// The largest difference of two level sets' values over the voxels within `near` of either's
// surface, and the volume of each.
double near_surface_difference(const LevelSet& a, const LevelSet& b, double near) {
  const BlockTable &ta = block_table(a), &tb = block_table(b);
  Eigen::Vector3i lo, hi;
  index_box(a, b, lo, hi);
  double worst = 0;
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int k = lo.z(); k <= hi.z(); ++k) {
        const double va = ta.voxel(i, j, k), vb = tb.voxel(i, j, k);
        if (std::min(std::abs(va), std::abs(vb)) < near) worst = std::max(worst, std::abs(va - vb));
      }
  return worst;
}

TEST(SculptBrush, GrabDraggedInManyStepsEndsAsOneGrabAndReturnsToTheStart) {
  // A grab dragged as the modeler does it, a dab for every small motion of the pointer: out to a
  // lift and back to where it started. Each dab writes only what it moves (see GrabTrace), so
  // the field may depend a little on the path; it must stay that of the one-dab grab, and
  // coming back must give the start again.
  const LevelSet& m = muscle();
  const double dx = m.voxel_size();
  const BrushSettings b = settings(Brush::grab, 0.015, 1.0);
  const Vec3 start(0, 0.03, 0), lift(0.003, 0.006, 0.002);
  const auto grab = [&](const std::vector<double>& steps) {
    SculptSession s(m);
    s.begin_stroke(b);
    for (double f : steps) s.dab({start + lift * f, lift * f, 1.0});
    s.end_stroke();
    return s.finish();
  };
  std::vector<double> out, there_and_back;
  for (int i = 0; i <= 40; ++i) out.push_back(i / 40.0);
  there_and_back = out;
  for (int i = 39; i >= 0; --i) there_and_back.push_back(i / 40.0);
  const LevelSet dragged = grab(out), once = grab({0.0, 1.0}), back = grab(there_and_back);
  const double moved = near_surface_difference(m, once, 2 * dx);
  const double drift = near_surface_difference(dragged, once, 2 * dx);
  const double left = near_surface_difference(back, m, 2 * dx);
  EXPECT_GT(moved, 2 * dx);  // the grab did move the surface
  EXPECT_LT(drift, 0.05 * dx) << drift / dx << " voxels";
  EXPECT_LT(left, 0.05 * dx) << left / dx << " voxels";
  EXPECT_NEAR(dragged.volume() / once.volume(), 1.0, 1e-3);
  EXPECT_NEAR(back.volume() / m.volume(), 1.0, 1e-3);
}

TEST(SculptBrush, AGrabDraggedFarStaysABoundedField) {
  // Dragged four radii along the muscle and up, a dab a millimetre: the grabbed region is pulled
  // far beyond what the falloff's slope allows, and the field there is stretched thin and
  // renormalised by every dab (a slope divided again and again once drove values to -inf). It
  // must stay finite and within the band's values, as near a signed distance as the one-dab
  // grab, and its surface near that one's.
  const LevelSet& m = muscle();
  const double dx = m.voxel_size();
  const BrushSettings b = settings(Brush::grab, 0.015, 1.0);
  const Vec3 start(0, 0.03, 0), lift(0.06, 0.015, 0.005);
  const auto grab = [&](int steps) {
    SculptSession s(m);
    s.begin_stroke(b);
    for (int i = 0; i <= steps; ++i)
      s.dab({start + lift * (double(i) / steps), lift * (double(i) / steps), 1.0});
    s.end_stroke();
    return s.finish();
  };
  const LevelSet dragged = grab(64), once = grab(1);
  // Each against a fresh rebuild of itself (a true distance to its own zero level).
  const LevelSet fresh_dragged = with_band(dragged, dragged.exterior_width() + dx);
  const LevelSet fresh_once = with_band(once, once.exterior_width() + dx);
  const BlockTable &t = block_table(dragged), &to = block_table(once);
  const BlockTable &tf = block_table(fresh_dragged), &tfo = block_table(fresh_once);
  Eigen::Vector3i lo, hi;
  index_box(dragged, once, lo, hi);
  const double bg = dragged.exterior_width();
  long bad = 0;
  double error = 0, error_once = 0, apart = 0;
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int k = lo.z(); k <= hi.z(); ++k) {
        const double v = t.voxel(i, j, k), o = to.voxel(i, j, k);
        // Outside at most the band; inside at most the muscle's half thickness and the band.
        if (!std::isfinite(v) || v > bg * (1 + 1e-6) || v < -(0.03 + bg)) ++bad;
        if (std::abs(v) < 2 * dx) {
          error = std::max(error, std::abs(v - tf.voxel(i, j, k)));
          apart = std::max(apart, double(std::abs(tf.voxel(i, j, k) - tfo.voxel(i, j, k))));
        }
        if (std::abs(o) < 2 * dx) error_once = std::max(error_once, std::abs(o - tfo.voxel(i, j, k)));
      }
  EXPECT_EQ(bad, 0);
  // Measured: 1.47 and 1.34 voxels from a distance (the fold is ill-posed for any local
  // renormalisation), 0.96 voxels apart.
  EXPECT_LT(error, error_once + 0.5 * dx);
  EXPECT_LT(apart, 1.5 * dx);
  EXPECT_NEAR(dragged.volume() / once.volume(), 1.0, 0.01);
}

TEST(SculptBrush, SmoothReducesCurvature) {
  const LevelSet& m = muscle();
  // A narrow ridge, then smoothed.
  const LevelSet ridged = stroke(m, settings(Brush::draw, 0.006, 1.0), top_path(0.02));
  const LevelSet smoothed = stroke(ridged, settings(Brush::smooth, 0.015, 1.0), top_path(0.02));
  EXPECT_LT(mean_abs_curvature(smoothed), mean_abs_curvature(ridged));
  EXPECT_LT(height(smoothed, 0, 0), height(ridged, 0, 0));  // the ridge went down
}

TEST(SculptSession, ADabChangesOnlyVoxelsWithinItsReach) {
  const LevelSet& m = muscle();
  for (Brush brush :
       {Brush::draw, Brush::inflate, Brush::smooth, Brush::flatten, Brush::pinch, Brush::add}) {
    BrushSettings b = settings(brush, 0.01, 1.0);
    b.snap_to_surface = false;
    const Vec3 c(0.01, 0.03, 0.0);
    SculptSession s(m);
    s.begin_stroke(b);
    s.dab({c, Vec3::Zero(), 1.0});
    const LevelSet after = s.publish();
    const double dx = m.voxel_size();
    // Reach: the radius and a margin of a few voxels (the sphere brushes: their sphere and the
    // band).
    const double reach =
        (brush == Brush::add ? b.strength * b.radius + m.exterior_width() : b.radius) + 4 * dx;
    Eigen::Vector3i lo, hi;
    index_box(m, after, lo, hi);
    const BlockTable &ta = block_table(m), &tb = block_table(after);
    long changed = 0, far_changed = 0;
    for (int i = lo.x(); i <= hi.x(); ++i)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int k = lo.z(); k <= hi.z(); ++k) {
          if (ta.voxel(i, j, k) == tb.voxel(i, j, k)) continue;
          ++changed;
          if ((Vec3(i, j, k) * dx - c).norm() > reach) ++far_changed;
        }
    EXPECT_GT(changed, 0) << brush_name(brush);
    EXPECT_EQ(far_changed, 0) << brush_name(brush);
  }
}

TEST(SculptSession, AStrokeThatTouchesNothingChangesNothing) {
  const LevelSet& m = muscle();
  for (Brush brush : {Brush::draw, Brush::carve, Brush::inflate, Brush::smooth, Brush::flatten,
                      Brush::pinch, Brush::crease, Brush::grab}) {
    SculptSession s(m);
    s.begin_stroke(settings(brush, 0.01, 1.0));
    // Far above the muscle, beyond its band and the brush's radius.
    s.dabs(lay_dabs({Vec3(-0.02, 0.08, 0), Vec3(0.02, 0.08, 0.01)}, 0.0015));
    s.end_stroke();
    EXPECT_TRUE(s.publish().shares(m)) << brush_name(brush);  // no snapshot was even needed
    EXPECT_TRUE(s.take_change().empty());
    EXPECT_EQ(s.voxels_written(), 0);
    EXPECT_TRUE(identical(s.finish(), m)) << brush_name(brush);
  }
}

TEST(SculptSession, DrawVolumeIsTheSweptVolume) {
  const LevelSet& m = muscle();
  for (Falloff f : {Falloff::smooth, Falloff::sphere}) {
    BrushSettings b = settings(Brush::draw, 0.012, 0.6);
    b.falloff = f;
    const std::vector<Dab> dabs = lay_dabs(top_path(0.0135), b.spacing * b.radius);
    ASSERT_EQ(dabs.size(), 16u);
    SculptSession s(m);
    s.begin_stroke(b);
    s.dabs(dabs);
    s.end_stroke();
    const double change = s.finish().volume() - m.volume(), swept = *swept_volume(b, dabs);
    EXPECT_GT(swept, 0);
    EXPECT_NEAR(change / swept, 1.0, 0.1)
        << falloff_name(f) << ": volume " << change << " swept " << swept;
  }
  // 50 dabs, carving.
  BrushSettings b = settings(Brush::carve, 0.012, 0.5);
  const std::vector<Dab> dabs = lay_dabs(top_path(0.0448), b.spacing * b.radius);
  ASSERT_EQ(dabs.size(), 50u);
  SculptSession s(m);
  s.begin_stroke(b);
  s.dabs(dabs);
  s.end_stroke();
  const double change = s.finish().volume() - m.volume(), swept = *swept_volume(b, dabs);
  EXPECT_NEAR(change / swept, 1.0, 0.1) << "volume " << change << " swept " << swept;
}

TEST(SculptSession, SweptVolumeOverTheCurvedSurface) {
  // A brush half the muscle's radius: the surface curves away under it, which the integral
  // over the surface itself accounts for.
  const LevelSet& m = muscle();
  for (Brush brush : {Brush::draw, Brush::inflate}) {
    BrushSettings b = settings(brush, 0.015, 0.5);
    std::vector<Dab> dabs =
        lay_dabs({Vec3(-0.05, 0.03, 0), Vec3(0.05, 0.03, 0)}, b.spacing * b.radius);
    dabs.resize(30);
    SculptSession s(m);
    s.begin_stroke(b);
    s.dabs(dabs);
    s.end_stroke();
    const double change = s.finish().volume() - m.volume();
    const double flat = *swept_volume(b, dabs), curved = *swept_volume(b, dabs, m);
    EXPECT_LT(curved, flat) << brush_name(brush);  // a convex surface falls away under the brush
    EXPECT_NEAR(change / curved, 1.0, 0.1)
        << brush_name(brush) << ": volume " << change << " swept " << curved;
  }
  EXPECT_FALSE(swept_volume(settings(Brush::smooth), {Dab{}}, m).has_value());
}

TEST(SculptSession, HundredSmoothDabsKeepTheVolume) {
  const LevelSet& sp = sphere4();
  SculptSession s(sp);
  s.begin_stroke(settings(Brush::smooth, 0.02, 1.0));
  for (int i = 0; i < 100; ++i) {
    const double a = 0.2 * i;
    s.dab({0.04 * Vec3(std::cos(a) * 0.8, 0.6, std::sin(a) * 0.8), Vec3::Zero(), 1.0});
  }
  s.end_stroke();
  EXPECT_GT(s.voxels_written(), 0);
  const LevelSet out = s.finish();
  EXPECT_NEAR(out.volume() / sp.volume(), 1.0, 0.01);
}

TEST(SculptSession, FieldStaysASignedDistanceNearTheSurface) {
  const LevelSet& m = muscle();
  const double dx = m.voxel_size();
  for (Brush brush : {Brush::draw, Brush::inflate, Brush::pinch, Brush::add, Brush::grab}) {
    const LevelSet out =
        brush == Brush::grab
            ? [&] {
                SculptSession s(m);
                s.begin_stroke(settings(brush, 0.015, 1.0));
                s.dab({Vec3(0, 0.03, 0), Vec3::Zero(), 1.0});
                s.dab({Vec3(0, 0.036, 0), Vec3(0, 0.006, 0), 1.0});
                s.end_stroke();
                return s.finish();
              }()
            : stroke(m, settings(brush, 0.015, brush == Brush::add ? 0.4 : 1.0), top_path());
    // A fresh rebuild of the sculpted field (a true distance to its zero level).
    const LevelSet fresh = with_band(out, out.exterior_width() + dx);
    ASSERT_FALSE(fresh.shares(out));
    const BlockTable& t = block_table(out);
    double worst = 0, sum = 0, grad_sum = 0;
    long n = 0, grad_bad = 0;
    for (int i = int(-0.05 / dx); i <= int(0.05 / dx); ++i)
      for (int j = int(0.015 / dx); j <= int(0.05 / dx); ++j)
        for (int k = int(-0.025 / dx); k <= int(0.025 / dx); ++k) {
          const double v = t.voxel(i, j, k);
          if (std::abs(v) > 3 * dx) continue;
          if (std::abs(v) <= 2 * dx) {
            const double e = std::abs(v - fresh.value(Vec3(i, j, k) * dx));
            worst = std::max(worst, e);
            sum += e;
          }
          const Vec3 g((t.voxel(i + 1, j, k) - t.voxel(i - 1, j, k)) / (2 * dx),
                       (t.voxel(i, j + 1, k) - t.voxel(i, j - 1, k)) / (2 * dx),
                       (t.voxel(i, j, k + 1) - t.voxel(i, j, k - 1)) / (2 * dx));
          grad_sum += std::abs(g.norm() - 1);
          grad_bad += std::abs(g.norm() - 1) > 0.2;
          ++n;
        }
    ASSERT_GT(n, 1000);
    // Within two voxels of the surface the values agree with the rebuild's (which itself blunts
    // a crease's sharp edge by a fraction of a voxel, hence the worst case's allowance).
    EXPECT_LT(sum / double(n), 0.1 * dx) << brush_name(brush);
    EXPECT_LT(worst, 0.75 * dx) << brush_name(brush);
    EXPECT_LT(grad_sum / double(n), 0.05) << brush_name(brush);
    EXPECT_LT(double(grad_bad) / double(n), 0.05) << brush_name(brush);
  }
}

TEST(SculptSession, MirroredStrokesGiveMirroredVoxels) {
  // A capsule's exact distance, sampled as it is: its voxels mirror in z bit for bit.
  const auto capsule = [](const Vec3& p) {
    return (p - Vec3(std::clamp(p.x(), -0.07, 0.07), 0, 0)).norm() - 0.03;
  };
  Box3 box;
  box.extend(Vec3(-0.1, -0.03, -0.03));
  box.extend(Vec3(0.1, 0.03, 0.03));
  LevelSetOptions o{0.0025, 0.01};
  o.rebuild = false;
  const LevelSet m = LevelSet::from_field(capsule, box, o);
  Symmetry sym;
  sym.z = true;
  for (Brush brush : {Brush::draw, Brush::inflate, Brush::smooth, Brush::pinch, Brush::add}) {
    BrushSettings b = settings(brush, 0.008, 0.8);
    // On the capsule's surface, far enough from the plane z = 0 that a dab and its image do not
    // reach each other's voxels (else their order would show).
    const double z = 0.022, y = std::sqrt(0.03 * 0.03 - z * z);
    const std::vector<Vec3> path{Vec3(-0.02, y, z), Vec3(0.02, y, z)};
    const LevelSet out = stroke(m, b, path, sym);
    const double dx = m.voxel_size();
    Eigen::Vector3i lo, hi;
    index_box(m, out, lo, hi);
    const BlockTable &t0 = block_table(m), &t1 = block_table(out);
    double worst = 0, asym0 = 0;
    long moved = 0;
    for (int i = lo.x(); i <= hi.x(); ++i)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int k = 1; k <= hi.z(); ++k) {
          // The change at (i, j, k) and at its mirror (i, j, -k).
          const double a = t1.voxel(i, j, k) - t0.voxel(i, j, k),
                       c = t1.voxel(i, j, -k) - t0.voxel(i, j, -k);
          moved += a != 0;
          worst = std::max(worst, std::abs(a - c));
          asym0 = std::max(asym0, double(std::abs(t0.voxel(i, j, k) - t0.voxel(i, j, -k))));
        }
    EXPECT_GT(moved, 100) << brush_name(brush);
    EXPECT_EQ(asym0, 0.0);
    // Within float rounding (values of a few mm carry 1e-7 of relative rounding, and a stroke's
    // dabs pass it on): a thousandth of a voxel.
    EXPECT_LT(worst, 1e-3 * dx) << brush_name(brush);
  }
}

TEST(SculptSession, IncrementalFeedingEqualsTheWholeStroke) {
  const LevelSet& m = muscle();
  const BrushSettings b = settings(Brush::draw, 0.01, 0.7);
  const std::vector<Vec3> path{Vec3(-0.02, 0.03, 0), Vec3(-0.005, 0.031, 0.004),
                               Vec3(0.012, 0.03, -0.003), Vec3(0.02, 0.029, 0)};
  const LevelSet whole = stroke(m, b, path);
  SculptSession s(m);
  s.begin_stroke(b);
  DabSpacer spacer(b.spacing * b.radius);
  for (const Vec3& p : path) {  // one point a frame, a snapshot each frame
    std::vector<Dab> frame;
    spacer.extend(p, frame);
    s.dabs(frame);
    s.publish();
  }
  s.end_stroke();
  EXPECT_TRUE(identical(s.finish(), whole));
}

TEST(SculptSession, SnapshotsAreImmutableAndShareUntouchedBlocks) {
  const LevelSet& m = muscle();
  SculptSession s(m);
  s.begin_stroke(settings(Brush::draw, 0.01, 1.0));
  s.dabs(lay_dabs({Vec3(-0.05, 0.03, 0), Vec3(-0.04, 0.03, 0)}, 0.0015));
  const LevelSet first = s.publish();
  std::vector<Vec3> probes;
  std::vector<double> before;
  for (int i = 0; i < 200; ++i) {
    probes.push_back(Vec3(-0.06 + 0.0006 * i, 0.031 + 0.00003 * i, 0.001 * std::sin(i)));
    before.push_back(first.value(probes.back()));
  }
  // More dabs over the same place and elsewhere.
  s.dabs(lay_dabs({Vec3(-0.05, 0.033, 0), Vec3(0.05, 0.03, 0)}, 0.0015));
  const LevelSet second = s.publish();
  s.end_stroke();
  long differ = 0;
  for (size_t i = 0; i < probes.size(); ++i) {
    EXPECT_EQ(first.value(probes[i]), before[i]);
    differ += second.value(probes[i]) != before[i];
  }
  EXPECT_GT(differ, 50);
  // The first snapshot's grid, made only now, holds the values of its own time.
  const BlockTable& t = block_table(first);
  const LevelSet rebuilt = with_band(first, first.exterior_width());  // the same object: no rebuild
  EXPECT_TRUE(rebuilt.shares(first));
  EXPECT_TRUE(identical(first, first));
  const double v_first = first.volume(), v_second = second.volume();
  EXPECT_LT(v_first, v_second);
  // Every voxel of first's grid equals its table's.
  Positions pts(0, 3);
  const double dx = m.voxel_size();
  long checked = 0;
  for (int i = int(-0.06 / dx); i <= int(-0.03 / dx); ++i)
    for (int j = int(0.02 / dx); j <= int(0.045 / dx); ++j, ++checked)
      EXPECT_EQ(first.value(Vec3(i, j, 0) * dx), t.voxel(i, j, 0));
  EXPECT_GT(checked, 100);
  // The second snapshot re-read only the blocks the dabs touched.
  const BlockTable& t2 = block_table(second);
  EXPECT_TRUE(t2.shares_store(t));
  EXPECT_GT(t2.shared_blocks(t), t2.stored_blocks() / 2);
  EXPECT_LT(t2.shared_blocks(t), t2.stored_blocks());
}

TEST(SculptSession, SnapshotsRecycleTheBlocksNoOneUses) {
  const LevelSet& m = muscle();
  SculptSession s(m);
  s.begin_stroke(settings(Brush::draw, 0.012, 0.5));
  const std::vector<Dab> dabs = lay_dabs({Vec3(-0.06, 0.03, 0), Vec3(0.06, 0.03, 0)}, 0.0018);
  ASSERT_GT(dabs.size(), 60u);
  size_t most = 0;
  s.dab(dabs[0]);
  const LevelSet early =
      s.publish();  // the first snapshot copies the blocks into a store of its own
  LevelSet held;
  for (const Dab& d : dabs) {
    s.dab(d);
    held = s.publish();  // the previous snapshot is dropped here
    most = std::max(most, block_table(held).store_slots_used());
  }
  // The store was never outgrown (every snapshot shares it)...
  EXPECT_TRUE(block_table(held).shares_store(block_table(early)));
  // ...because the slots stay about two tables' worth (the early snapshot's and the live ones),
  // not one more table's dirty blocks per snapshot (some 30 here).
  EXPECT_LT(double(most), 2.2 * double(block_table(held).stored_blocks()) + 16);
}

TEST(SculptSession, ASnapshotReadOnAnotherThreadNeverChanges) {
  const LevelSet& m = muscle();
  SculptSession s(m);
  s.begin_stroke(settings(Brush::inflate, 0.012, 1.0));
  s.dab({Vec3(0, 0.03, 0), Vec3::Zero(), 1.0});
  const LevelSet first = s.publish();
  std::vector<Vec3> probes;
  std::vector<double> expect;
  for (int i = 0; i < 400; ++i) {
    probes.push_back(Vec3(-0.02 + 0.0001 * i, 0.025 + 0.00002 * i, 0.0005 * std::cos(i)));
    expect.push_back(first.value(probes.back()));
  }
  std::atomic<bool> stop{false};
  std::atomic<long> reads{0}, wrong{0};
  std::thread reader([&] {
    while (!stop.load()) {
      for (size_t i = 0; i < probes.size(); ++i) wrong += first.value(probes[i]) != expect[i];
      ++reads;
    }
  });
  for (const Dab& d : lay_dabs({Vec3(-0.02, 0.03, 0), Vec3(0.02, 0.03, 0)}, 0.001)) {
    s.dab(d);
    s.publish();  // each snapshot dropped at once: its blocks go back to the store
  }
  stop = true;
  reader.join();
  EXPECT_GT(reads.load(), 0);
  EXPECT_EQ(wrong.load(), 0);
}

TEST(SculptSession, SnapshotTableEqualsAFreshOneAndUnionQueriesAgree) {
  const LevelSet& m = muscle();
  SculptSession s(m);
  s.begin_stroke(settings(Brush::add, 0.012, 0.8));
  // A stroke running off the top of the muscle: the table must grow.
  s.dabs(lay_dabs({Vec3(0.08, 0.03, 0), Vec3(0.12, 0.045, 0)}, 0.0018));
  s.end_stroke();
  const LevelSet snap = s.publish();
  EXPECT_GT(snap.bounds().max.x(), m.bounds().max.x());
  const LevelSet done = s.finish();
  const UnionQuery u({{snap, Aff3::Identity()}});
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ux(0.05, 0.15), uy(-0.01, 0.07), uz(-0.03, 0.03);
  Positions p(2000, 3);
  for (long i = 0; i < p.rows(); ++i) p.row(i) = Vec3(ux(rng), uy(rng), uz(rng)).transpose();
  VecX d;
  Positions g;
  VecXi w;
  u.query(p, d, g, w);
  long inside = 0;
  for (long i = 0; i < p.rows(); ++i) {
    const Vec3 q = p.row(i);
    // The patched table and a table built afresh from the final grid read the same values.
    EXPECT_EQ(snap.value(q), done.value(q)) << i;
    // A union query of the snapshot agrees with its value (to the far distance outside the band).
    EXPECT_NEAR(d[i], std::min(snap.value(q), u.far_distance()), 1e-6) << i;
    inside += d[i] < 0;
  }
  EXPECT_GT(inside, 50);
  // A union query swaps in the newer snapshot of a member.
  UnionQuery v({{m, Aff3::Identity()}});
  v.set_level_set(0, snap);
  EXPECT_EQ(v.query(Vec3(0.1, 0.035, 0)).distance, u.query(Vec3(0.1, 0.035, 0)).distance);
}

namespace {

// The arm's biceps as the scene builds it: an ellipsoid of semi-axes 3.4 x 3 x 10 cm (long
// along z), 3 mm voxels, a band of 5 mm of fat and four voxels.
const LevelSet& biceps() {
  static const LevelSet m = [] {
    const Superquadric s{Vec3(0.034, 0.03, 0.1), 1, 1};
    Box3 b;
    b.extend(-s.axes);
    b.extend(s.axes);
    return LevelSet::from_field([s](const Vec3& p) { return radial_distance(s, p); }, b,
                                {0.003, 0.017});
  }();
  return m;
}

// 10 cm along the top of biceps(), on its surface.
std::vector<Vec3> biceps_top() {
  return {Vec3(0, 0.03 * std::sqrt(0.75), -0.05), Vec3(0, 0.03, 0),
          Vec3(0, 0.03 * std::sqrt(0.75), 0.05)};
}

}  // namespace

TEST(SculptSession, ALongStrokeOnTheBicepsRaisesItByWhatItSweeps) {
  // A brush as wide as the muscle is round, 7 to 200 dabs: the rise is the swept volume over the
  // muscle's surface whatever the spacing (the amplitude is divided by the dabs' overlap), and
  // every voxel beyond the brush's reach keeps its value.
  const LevelSet& m = biceps();
  const double dx = m.voxel_size();
  struct Case {
    double radius, spacing;
  };
  for (const Case& c : {Case{0.02, 0.05}, Case{0.02, 0.1}, Case{0.02, 0.4}, Case{0.02, 0.8},
                        Case{0.008, 0.1}, Case{0.03, 0.1}}) {
    BrushSettings b = settings(Brush::draw, c.radius, 0.5);
    b.spacing = c.spacing;
    const std::vector<Dab> dabs = lay_dabs(biceps_top(), b.spacing * b.radius);
    SculptSession s(m);
    s.begin_stroke(b);
    s.dabs(dabs);
    s.end_stroke();
    const LevelSet out = s.finish();
    const double rise = out.volume() - m.volume(), swept = *swept_volume(b, dabs, m);
    EXPECT_NEAR(rise / swept, 1.0, 0.1) << "radius " << c.radius << " spacing " << c.spacing
                                        << ": rose " << rise * 1e6 << " cm^3 of " << swept * 1e6;
    // Beyond the radius, the rise (a dab snaps onto the raised surface) and a margin.
    const double reach = c.radius + kDisplacementScale * b.strength * c.radius + 4 * dx;
    Eigen::Vector3i lo, hi;
    index_box(m, out, lo, hi);
    const BlockTable &ta = block_table(m), &tb = block_table(out);
    long far_changed = 0;
    for (int i = lo.x(); i <= hi.x(); ++i)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int k = lo.z(); k <= hi.z(); ++k) {
          if (ta.voxel(i, j, k) == tb.voxel(i, j, k)) continue;
          double near = std::numeric_limits<double>::infinity();
          for (const Dab& d : dabs) near = std::min(near, (Vec3(i, j, k) * dx - d.centre).norm());
          far_changed += near > reach;
        }
    EXPECT_EQ(far_changed, 0) << "radius " << c.radius << " spacing " << c.spacing;
  }
}

TEST(SculptSession, EveryDabOfADenseStrokeAddsWhatItSweeps) {
  // The volume a dab adds is its displacement over the surface as it is then: no dab loses any
  // of it, so the stroke's rise does not drift from the sum whatever the number of dabs.
  const LevelSet& m = biceps();
  BrushSettings b = settings(Brush::draw, 0.02, 0.5);
  b.spacing = 0.1;
  const std::vector<Dab> dabs = lay_dabs(biceps_top(), b.spacing * b.radius);
  ASSERT_EQ(dabs.size(), 51u);
  SculptSession s(m);
  s.begin_stroke(b);
  LevelSet now = s.publish();
  double swept = 0, worst = 0;
  for (size_t i = 0; i < dabs.size(); ++i) {
    const double sweeps = *swept_volume(b, {dabs[i]}, now);
    s.dab(dabs[i]);
    const LevelSet next = s.publish();
    swept += sweeps;
    worst = std::max(worst, std::abs((next.volume() - now.volume()) / sweeps - 1));
    now = next;
  }
  s.end_stroke();
  EXPECT_NEAR((now.volume() - m.volume()) / swept, 1.0, 0.02);
  EXPECT_LT(worst, 0.1);
}

TEST(SculptSession, RenormalisingADistanceLeavesItsSurface) {
  // The renormalisation of a dab's box, redone over a field that is already a distance, keeps
  // the voxels next to the surface bit for bit and the volume to a thousandth of a voxel layer.
  const LevelSet& m = biceps();
  const double dx = m.voxel_size();
  Region field;
  const Vec3i lo(-20, -4, -20), hi(20, 20, 20);
  field.reset(lo, hi);
  for (int i = lo.x(); i <= hi.x(); ++i)
    for (int j = lo.y(); j <= hi.y(); ++j)
      for (int k = lo.z(); k <= hi.z(); ++k) field.at(i, j, k) = float(m.value(Vec3(i, j, k) * dx));
  const auto volume = [&](const Region& r) {
    double v = 0;
    for (float x : r.v) v += std::clamp(0.5 - x / dx, 0.0, 1.0);
    return v * dx * dx * dx;
  };
  DabKernel k;
  k.dx = dx;
  k.background = float(m.exterior_width());
  k.band = m.exterior_width() / dx;
  const Vec3i blo(-12, 0, -12), bhi(12, 16, 12);
  const double before = volume(field);
  Region result;
  RenormaliseScratch scratch;
  for (int n = 0; n < 50; ++n) {
    std::vector<uint8_t> mask(field.v.size(), 0);
    for (int i = blo.x(); i <= bhi.x(); ++i)
      for (int j = blo.y(); j <= bhi.y(); ++j)
        for (int l = blo.z(); l <= bhi.z(); ++l) mask[size_t(field.index(i, j, l))] = 1;
    renormalise(k, field, mask, blo, bhi, result, scratch);
    for (int i = blo.x(); i <= bhi.x(); ++i)
      for (int j = blo.y(); j <= bhi.y(); ++j)
        for (int l = blo.z(); l <= bhi.z(); ++l) {
          const float v = field.at(i, j, l);
          bool next_to_surface = false;
          for (const Vec3i& o : {Vec3i(1, 0, 0), Vec3i(0, 1, 0), Vec3i(0, 0, 1)})
            next_to_surface = next_to_surface || (field.at(i + o.x(), j + o.y(), l + o.z()) < 0) != (v < 0) ||
                              (field.at(i - o.x(), j - o.y(), l - o.z()) < 0) != (v < 0);
          if (next_to_surface) {
            ASSERT_EQ(result.at(i, j, l), v) << i << " " << j << " " << l;
          }
        }
    field = result;
  }
  const double area = 4 * M_PI * 0.03 * 0.03 / 4;  // a bound on the surface in the box
  EXPECT_NEAR(volume(field), before, 1e-3 * dx * area);
}

TEST(SculptSession, OversizedDabsAreRefusedBeforeAnythingChanges) {
  const LevelSet& m = muscle();
  SculptSession s(m);
  BrushSettings huge = settings(Brush::draw, 1001 * m.voxel_size(), 0.5);
  EXPECT_THROW(s.begin_stroke(huge), Error);
  SculptLimits tight;
  tight.max_region_voxels = 20000;
  SculptSession t(m, tight);
  t.begin_stroke(settings(Brush::draw, 0.02, 0.5));  // 8 voxels of radius: ~ 40^3 voxels to read
  try {
    t.dab({Vec3(0, 0.03, 0), Vec3::Zero(), 1.0});
    FAIL() << "a dab over the region limit was applied";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("limit 20000"), std::string::npos) << e.what();
  }
  t.end_stroke();
  EXPECT_TRUE(identical(t.finish(), m));
  EXPECT_THROW(s.dab({Vec3::Zero(), Vec3::Zero(), 1.0}), Error);  // outside a stroke
  s.begin_stroke(settings(Brush::draw));
  EXPECT_THROW(s.dab({Vec3::Zero(), Vec3::Zero(), 0.0}), Error);  // no pressure
  EXPECT_THROW(s.begin_stroke(settings(Brush::draw)), Error);     // one stroke at a time
}

TEST(ChunkedMesh, UpdatedMeshEqualsAFreshOneAndIsClosed) {
  const LevelSet& m = muscle();
  ChunkedMesh mesh(m);
  SculptSession s(m);
  s.begin_stroke(settings(Brush::draw, 0.012, 1.0));
  for (const Dab& d : lay_dabs(top_path(), 0.0018)) {
    s.dab(d);
    mesh.update(s.publish(), s.take_change());
    EXPECT_LT(mesh.last_meshed(), mesh.blocks() / 2);
  }
  s.end_stroke();
  const LevelSet out = s.publish();
  Positions v1, v2;
  Triangles t1, t2;
  mesh.assemble(v1, t1);
  ChunkedMesh(out).assemble(v2, t2);
  ASSERT_EQ(v1.rows(), v2.rows());
  ASSERT_EQ(t1.rows(), t2.rows());
  EXPECT_EQ((v1 - v2).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((t1 - t2).cwiseAbs().maxCoeff(), 0);
  // Closed: every edge in exactly two triangles, once each way; outward: its volume is positive.
  std::map<std::pair<int, int>, int> edges;
  double volume = 0;
  for (long f = 0; f < t1.rows(); ++f) {
    for (int e = 0; e < 3; ++e) ++edges[{t1(f, e), t1(f, (e + 1) % 3)}];
    const Vec3 a = v1.row(t1(f, 0)), b = v1.row(t1(f, 1)), c = v1.row(t1(f, 2));
    volume += a.dot(b.cross(c)) / 6;
  }
  for (const auto& [e, n] : edges) {
    EXPECT_EQ(n, 1);
    EXPECT_EQ(edges.count({e.second, e.first}), 1u);
  }
  EXPECT_NEAR(volume / out.volume(), 1.0, 0.02);
  // Its vertices lie on the surface.
  double worst = 0;
  for (long i = 0; i < v1.rows(); i += 7)
    worst = std::max(worst, std::abs(out.value(v1.row(i).transpose())));
  EXPECT_LT(worst, 0.3 * m.voxel_size());
}
