#include "rig/animation.h"

#include <gtest/gtest.h>

using namespace leman;
using namespace leman::model;

namespace {

std::vector<ChannelKey> keys(std::initializer_list<std::pair<double, double>> tv) {
  std::vector<ChannelKey> k;
  for (auto [t, v] : tv) k.push_back({t, v, 0, 0, 0, 0, 0});
  return k;
}

}  // namespace

TEST(Animation, SplinePassesThroughItsKeys) {
  const auto k = keys({{0, 0}, {1, 10}, {1.5, -5}, {3, 20}});
  for (const auto& key : k) EXPECT_NEAR(evaluate_channel(k, key.time), key.value, 1e-12);
  EXPECT_EQ(evaluate_channel(k, -1), 0);   // holds before the first key
  EXPECT_EQ(evaluate_channel(k, 10), 20);  // and after the last
}

TEST(Animation, CatmullRomMidpointForUniformKeys) {
  // Uniform keys: Catmull-Rom tangents (p_{i+1} - p_{i-1}) / 2; midpoint of segment 1..2 is
  // (p1 + p2) / 2 + (m1 - m2) / 8.
  const auto k = keys({{0, 0}, {1, 1}, {2, 4}, {3, 9}});
  const double m1 = (4 - 0) / 2.0, m2 = (9 - 1) / 2.0;
  EXPECT_NEAR(evaluate_channel(k, 1.5), (1 + 4) / 2.0 + (m1 - m2) / 8.0, 1e-12);
}

TEST(Animation, FullTensionGivesZeroTangents) {
  auto k = keys({{0, 0}, {1, 1}, {2, 0}});
  for (auto& key : k) key.tension = 1;
  // Hermite with zero tangents: smoothstep between the keys.
  EXPECT_NEAR(evaluate_channel(k, 0.25), 3 * 0.0625 - 2 * 0.015625, 1e-12);
}

TEST(Animation, EaseCurve) {
  EXPECT_EQ(ease(0.3, 0, 0), 0.3);
  for (double a : {0.2, 0.5}) {
    EXPECT_NEAR(ease(0, a, 0.3), 0, 1e-12);
    EXPECT_NEAR(ease(1, a, 0.3), 1, 1e-12);
    double prev = 0;
    for (double u = 0.01; u <= 1.0; u += 0.01) {
      const double e = ease(u, a, 0.3);
      EXPECT_GE(e, prev);
      prev = e;
    }
    // Slow in: early progress is behind linear.
    EXPECT_LT(ease(0.1, a, 0.3), 0.1);
  }
}

TEST(Animation, EaseSlowsTheStartOfASegment) {
  auto k = keys({{0, 0}, {1, 10}});
  const double plain = evaluate_channel(k, 0.1);
  k[0].ease_out = 0.5;
  EXPECT_LT(evaluate_channel(k, 0.1), plain);
  EXPECT_NEAR(evaluate_channel(k, 1.0), 10, 1e-12);
}

TEST(Animation, EvaluateClampsToJointLimitsAndUsesPerChannelKeys) {
  Skeleton s;
  Joint root;
  root.name = "root";
  Joint j;
  j.name = "elbow";
  j.parent = 0;
  j.dofs = {{'z', 0, 100}, {'x', -10, 10}};
  s.joints = {root, j};
  Animation a;
  KeyPosture k0, k1, k2;
  k0.time = 0;
  k0.joints["elbow"] = {0, 0};
  k1.time = 1;
  k1.joints["elbow"] = {100, 10};
  k2.time = 2;
  k2.joints["elbow"] = {100, 10};
  a.keys = {k0, k1, k2};
  // Catmull-Rom overshoots past 100 just after t = 1? It is flat there; check the limits hold
  // everywhere and the keys are hit.
  for (double t = 0; t <= 2.0; t += 0.01) {
    const Pose p = evaluate(s, a, t);
    EXPECT_GE(p.dofs[0], 0);
    EXPECT_LE(p.dofs[0], 100);
    EXPECT_GE(p.dofs[1], -10);
    EXPECT_LE(p.dofs[1], 10);
  }
  EXPECT_NEAR(evaluate(s, a, 1.0).dofs[0], 100, 1e-12);
  // A channel overshooting its limit is clamped: keys 0, 100, 0 with negative tension.
  a.keys[2].joints["elbow"] = {0, 0};
  for (auto& key : a.keys) key.tension = -1;
  double highest = 0;
  for (double t = 0; t <= 2.0; t += 0.01) highest = std::max(highest, evaluate(s, a, t).dofs[0]);
  EXPECT_EQ(highest, 100);
  // Channels without keys keep the fallback pose value.
  Joint w;
  w.name = "wrist";
  w.parent = 1;
  w.dofs = {{'z', -50, 50}};
  s.joints.push_back(w);
  Pose fallback = s.rest_pose();
  fallback.dofs[2] = 7;
  EXPECT_EQ(evaluate(s, a, 0.5, &fallback).dofs[2], 7);
  EXPECT_EQ(evaluate(s, a, 0.5).dofs[2], 0);
}
