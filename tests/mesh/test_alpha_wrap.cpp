#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/error.h"
#include "mesh/alpha_wrap.h"
#include "mesh/closest.h"
#include "mesh/self_intersections.h"
#include "tests/mesh/shapes.h"

using namespace leman;
using namespace leman::mesh;

namespace {

WrapOptions wrap_at(double alpha, double offset) {
  WrapOptions o;
  o.alpha = alpha;
  o.offset = offset;
  return o;
}

// Closed, consistently oriented outward, free of self-intersections.
void expect_watertight(const TriMesh& w) {
  EXPECT_FALSE(closed_manifold_problem(w.vertices, w.triangles).has_value());
  EXPECT_GT(enclosed_volume(w.vertices, w.triangles), 0.0);
  const SelfIntersections si = find_self_intersections(w.vertices, w.triangles);
  EXPECT_EQ(si.count(), 0u);
  EXPECT_TRUE(si.degenerate.empty());
}

// Points of a mesh: its vertices and the centroids of its triangles.
Positions samples(const TriMesh& m) {
  Positions p(m.vertices.rows() + m.triangles.rows(), 3);
  p.topRows(m.vertices.rows()) = m.vertices;
  for (long t = 0; t < m.triangles.rows(); ++t)
    p.row(m.vertices.rows() + t) =
        (m.vertices.row(m.triangles(t, 0)) + m.vertices.row(m.triangles(t, 1)) +
         m.vertices.row(m.triangles(t, 2))) /
        3;
  return p;
}

double mean_edge(const TriMesh& m) {
  double sum = 0;
  const auto edges = unique_edges(m.triangles);
  for (auto [a, b] : edges) sum += (m.vertices.row(a) - m.vertices.row(b)).norm();
  return sum / double(edges.size());
}

TriMesh open_box(double size) {
  return shapes::without(shapes::cube(size), [](long t) { return t == 2 || t == 3; });  // no lid
}

}  // namespace

TEST(AlphaWrap, OpenBoxWrapsToAClosedShellAtTheOffset) {
  // alpha well under the 20 cm opening: the wrap goes in and encloses the walls from both sides.
  const TriMesh box = open_box(0.2);
  const double alpha = 0.02, offset = 0.004;
  const TriMesh w = alpha_wrap(box.vertices, box.triangles, wrap_at(alpha, offset));
  expect_watertight(w);
  // Every vertex lies on the offset surface (CGAL places them within 1 % of it). Triangles cut
  // inside it over convex parts and bridge concave creases (the box's inner corners) farther out,
  // by up to about alpha.
  const ClosestPoint input(box.vertices, box.triangles);
  for (long i = 0; i < w.vertices.rows(); ++i)
    EXPECT_NEAR(input.closest(w.vertices.row(i).transpose()).distance, offset, 0.01 * offset) << i;
  const SurfaceDistance out_to_in = distance_to_surface(samples(w), input);
  std::printf("[ wrap     ] wrap to input: mean %.2f, max %.2f x offset\n", out_to_in.mean / offset,
              out_to_in.max / offset);
  EXPECT_LT(out_to_in.mean, 1.2 * offset);
  EXPECT_LT(out_to_in.max, offset + alpha);
  // The other way (the input to the wrap): no part of the input is left far from the wrap.
  const SurfaceDistance in_to_out =
      distance_to_surface(samples(box), ClosestPoint(w.vertices, w.triangles));
  std::printf("[ wrap     ] input to wrap: mean %.2f, max %.2f x offset\n", in_to_out.mean / offset,
              in_to_out.max / offset);
  EXPECT_LE(in_to_out.max, 1.5 * offset);
  // A shell about 2 x offset thick around 5 walls, not a filled box.
  const double volume = enclosed_volume(w.vertices, w.triangles);
  EXPECT_GT(volume, 0.5 * 5 * 0.04 * 2 * offset);
  EXPECT_LT(volume, 2.0 * 5 * 0.04 * 2 * offset);
}

TEST(AlphaWrap, SealsAnOpeningNarrowerThanAlpha) {
  const TriMesh box = open_box(0.2);
  const double offset = 0.004;
  const TriMesh w = alpha_wrap(box.vertices, box.triangles, wrap_at(0.25, offset));
  expect_watertight(w);
  // The wrap encloses the box and stays within the offset of it.
  const double volume = enclosed_volume(w.vertices, w.triangles);
  EXPECT_GT(volume, 0.2 * 0.2 * 0.2);
  EXPECT_LT(volume, std::pow(0.2 + 2 * offset, 3));
  EXPECT_LE(distance_to_surface(w.vertices, ClosestPoint(box.vertices, box.triangles)).max,
            offset * (1 + 1e-6));
}

TEST(AlphaWrap, TwoDisjointPartsGiveTwoClosedParts) {
  TriMesh a = shapes::sphere(3, 0.05), b = shapes::sphere(3, 0.05);
  b.vertices.col(0).array() += 0.3;
  const TriMesh both = shapes::without(shapes::merged(a, b), [](long t) { return t % 10 == 0; });
  const WrapOptions o = wrap_options_for_edge_length(0.01);
  const TriMesh w = alpha_wrap(both.vertices, both.triangles, o);
  expect_watertight(w);
  std::vector<int> label;
  EXPECT_EQ(triangle_components(w.triangles, int(w.vertices.rows()), label), 2);
  // Each part is the sphere grown by the offset (its facets cut slightly inside that).
  const double expected = 2 * 4.0 / 3 * M_PI * std::pow(0.05 + o.offset, 3);
  EXPECT_NEAR(enclosed_volume(w.vertices, w.triangles), expected, 0.08 * expected);
}

TEST(AlphaWrap, AHoleIsSealedByALargerAlphaEnteredByASmallerOne) {
  // A sphere of 10 cm radius without the fan of its north pole: a hole about 1 cm across.
  const TriMesh s = shapes::sphere(4, 0.1);
  const TriMesh holed =
      shapes::without(s, [&](long t) { return (s.triangles.row(t).array() == 4).any(); });
  ASSERT_TRUE(closed_manifold_problem(holed.vertices, holed.triangles).has_value());
  const double sphere_volume = 4.0 / 3 * M_PI * std::pow(0.1, 3);

  const TriMesh sealed = alpha_wrap(holed.vertices, holed.triangles, wrap_at(0.02, 0.02 / 6));
  expect_watertight(sealed);
  std::vector<int> label;
  EXPECT_EQ(triangle_components(sealed.triangles, int(sealed.vertices.rows()), label), 1);
  const long euler = sealed.vertices.rows() - long(unique_edges(sealed.triangles).size()) +
                     sealed.triangles.rows();
  EXPECT_EQ(euler, 2);  // a sphere, no handle
  EXPECT_NEAR(enclosed_volume(sealed.vertices, sealed.triangles), sphere_volume,
              0.15 * sphere_volume);

  const TriMesh entered = alpha_wrap(holed.vertices, holed.triangles, wrap_at(0.005, 0.005 / 6));
  expect_watertight(entered);
  EXPECT_LT(enclosed_volume(entered.vertices, entered.triangles),
            0.2 * sphere_volume);  // a thin shell
}

TEST(AlphaWrap, OptionsForAnEdgeLengthGiveThatEdgeLength) {
  // An open ellipsoid (a limb, 10 x 10 x 40 cm) and a box, wrapped for 1.2 cm edges.
  TriMesh limb = shapes::sphere(5);
  limb.vertices.col(0) *= 0.05;
  limb.vertices.col(1) *= 0.05;
  limb.vertices.col(2) *= 0.2;
  limb = shapes::without(limb, [](long t) { return t % 50 == 0; });
  const TriMesh box = shapes::cube(0.2);
  for (const TriMesh* in : {static_cast<const TriMesh*>(&limb), &box}) {
    const double edge = 0.012;
    const WrapOptions o = wrap_options_for_edge_length(edge);
    EXPECT_NEAR(o.offset, o.alpha / 6, 1e-15);
    const TriMesh w = alpha_wrap(in->vertices, in->triangles, o);
    expect_watertight(w);
    const double ratio = mean_edge(w) / edge;
    const double faces =
        double(w.triangles.rows()) / wrap_face_estimate(in->vertices, in->triangles, o);
    std::printf("[ wrap     ] %ld faces, mean edge %.3f x wanted, %.2f x the estimate\n",
                long(w.triangles.rows()), ratio, faces);
    EXPECT_NEAR(ratio, 1.0, 0.15);
    EXPECT_GT(faces, 0.5);
    EXPECT_LT(faces, 1.5);
  }
  EXPECT_THROW(wrap_options_for_edge_length(0.0), Error);
  EXPECT_THROW(wrap_options_for_edge_length(std::numeric_limits<double>::quiet_NaN()), Error);
}

TEST(AlphaWrap, RefusesBadInputAndAbsurdSizesBeforeStarting) {
  const TriMesh box = open_box(0.2);
  const WrapOptions ok = wrap_at(0.05, 0.01);
  EXPECT_THROW(alpha_wrap(Positions(0, 3), Triangles(0, 3), ok), Error);
  EXPECT_THROW(alpha_wrap(box.vertices, Triangles(0, 3), ok), Error);
  TriMesh bad = box;
  bad.triangles(3, 2) = -1;
  EXPECT_THROW(alpha_wrap(bad.vertices, bad.triangles, ok), Error);
  bad = box;
  bad.vertices(2, 0) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(alpha_wrap(bad.vertices, bad.triangles, ok), Error);
  EXPECT_THROW(wrap_face_estimate(bad.vertices, bad.triangles, ok), Error);
  for (double alpha : {0.0, -0.1, std::numeric_limits<double>::quiet_NaN()})
    EXPECT_THROW(alpha_wrap(box.vertices, box.triangles, wrap_at(alpha, 0.01)), Error);
  for (double offset : {0.0, -0.1, std::numeric_limits<double>::infinity()})
    EXPECT_THROW(alpha_wrap(box.vertices, box.triangles, wrap_at(0.05, offset)), Error);
  // Every triangle flat: nothing to wrap.
  TriMesh flat = box;
  flat.vertices.col(1).setZero();
  flat.vertices.col(2).setZero();
  EXPECT_THROW(alpha_wrap(flat.vertices, flat.triangles, ok), Error);
  // 1 mm alpha on a 20 cm box: about 2.4e5 triangles, over a bound of 1e5.
  WrapOptions tiny = wrap_at(0.001, 0.0002);
  tiny.max_faces = 1e5;
  EXPECT_NEAR(wrap_face_estimate(box.vertices, box.triangles, tiny), 6 * std::pow(0.2004, 2) / 1e-6,
              1.0);
  try {
    alpha_wrap(box.vertices, box.triangles, tiny);
    ADD_FAILURE() << "an absurd wrap was started";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("raise alpha"), std::string::npos) << e.what();
  }
  // A huge offset makes a huge wrap too (a 100 m ball at 5 cm alpha), under the default bound.
  EXPECT_THROW(alpha_wrap(box.vertices, box.triangles, wrap_at(0.05, 100.0)), Error);
  // A vertex no triangle uses does not count (it would make the box 10 km wide).
  TriMesh stray = box;
  stray.vertices.conservativeResize(9, 3);
  stray.vertices.row(8) << 1e4, 0, 0;
  EXPECT_DOUBLE_EQ(wrap_face_estimate(stray.vertices, stray.triangles, ok),
                   wrap_face_estimate(box.vertices, box.triangles, ok));
}

TEST(AlphaWrap, StopsAWrapThatOutgrowsItsBound) {
  // The open box at a small alpha: the wrap covers both sides of the walls, about 1.4 x the
  // estimate (which counts the bounding box once). A bound just over the estimate stops it.
  const TriMesh box = open_box(0.2);
  WrapOptions o = wrap_at(0.02, 0.004);
  const double estimate = wrap_face_estimate(box.vertices, box.triangles, o);
  const long full = alpha_wrap(box.vertices, box.triangles, o).triangles.rows();
  ASSERT_GT(double(full), 1.2 * estimate);
  o.max_faces = 1.1 * estimate;
  try {
    alpha_wrap(box.vertices, box.triangles, o);
    ADD_FAILURE() << "the wrap ran past its bound";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("max_faces"), std::string::npos) << e.what();
  }
}

TEST(AlphaWrap, ReportsProgressAndCancels) {
  const TriMesh s = shapes::without(shapes::sphere(4, 0.1), [](long t) { return t % 50 == 0; });
  WrapOptions o = wrap_at(0.01, 0.01 / 6);
  std::vector<double> seen;
  o.progress = [&](double f, const std::string&) {
    seen.push_back(f);
    return true;
  };
  const TriMesh w = alpha_wrap(s.vertices, s.triangles, o);
  ASSERT_GE(seen.size(), 4u);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_EQ(seen.front(), 0.0);
  EXPECT_EQ(seen.back(), 1.0);
  int calls = 0;
  o.progress = [&](double, const std::string&) { return ++calls < 3; };
  EXPECT_THROW(alpha_wrap(s.vertices, s.triangles, o), Cancelled);
  EXPECT_EQ(calls, 3);
  // Nothing is left over from the cancelled run.
  o.progress = {};
  const TriMesh again = alpha_wrap(s.vertices, s.triangles, o);
  EXPECT_EQ(again.vertices, w.vertices);
  EXPECT_EQ(again.triangles, w.triangles);
}

TEST(AlphaWrap, TimeOnAnOpenLimbOf8kTriangles) {
  // The figure of the toolchain notes (alpha = diagonal / 100, offset = diagonal / 600) on a
  // limb-sized open ellipsoid; reported, not asserted.
  TriMesh limb = shapes::sphere(5);
  limb.vertices.col(0) *= 0.05;
  limb.vertices.col(1) *= 0.05;
  limb.vertices.col(2) *= 0.2;
  limb = shapes::without(limb, [](long t) { return t % 50 == 0; });
  const double diagonal =
      (limb.vertices.colwise().maxCoeff() - limb.vertices.colwise().minCoeff()).norm();
  const auto start = std::chrono::steady_clock::now();
  const TriMesh w =
      alpha_wrap(limb.vertices, limb.triangles, wrap_at(diagonal / 100, diagonal / 600));
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  std::printf("[ wrap     ] %ld open triangles -> %ld in %.0f ms\n", long(limb.triangles.rows()),
              long(w.triangles.rows()), ms);
  RecordProperty("wrap_ms", int(ms));
  expect_watertight(w);
}
