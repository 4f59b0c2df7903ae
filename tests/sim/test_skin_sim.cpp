#include "sim/skin_sim.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "document/rig_build.h"
#include "alloc_count.h"

#include "implicit/superquadric.h"
#include "mesh/tri_mesh.h"
#include "document/scene_io.h"

using namespace leman;
using namespace leman::model;

namespace {

// A ball muscle on a swinging link: root (fixed) -> arm (DOF z), the muscle 0.1 m out on arm.
Scene ball_scene(double gravity = 0) {
  const std::string text = R"({
    "leman_scene": 1, "name": "ball",
    "skeleton": {"joints": [
      {"name": "root"},
      {"name": "arm", "parent": "root", "dofs": [{"axis": "z", "min": -180, "max": 180}]}]},
    "muscles": [{"name": "ball", "link": "arm", "axes": [0.04, 0.04, 0.04], "position": [0.1, 0, 0]}],
    "implicit": {"voxel_size": 0.003},
    "skin": {"edge_length": 0.01},
    "fat": {"thickness": 0.004},
    "simulation": {"gravity": [0, )" + std::to_string(gravity) + R"(, 0], "iterations": 10}
  })";
  return parse_scene(text, "ball", "");
}

std::vector<Iso3> pose_at(const Scene& s, double deg) {
  Pose p = s.skeleton.rest_pose();
  p.dofs[0] = deg;
  return s.skeleton.forward(p);
}

// Skin positions after `steps` steps of 1/48 s turning the link by `degrees` each step.
Positions turn_steps(const Scene& s, const Rig& rig, int steps, double degrees) {
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  auto joints = pose_at(s, 0);
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  for (int i = 1; i <= steps; ++i) {
    joints = pose_at(s, degrees * i);
    muscles.set_transforms(rig.muscle_transforms(joints));
    sim.step(joints, muscles);
  }
  return sim.positions();
}

}  // namespace

TEST(SkinSim, RestPoseWithoutForcesStaysAtRest) {
  const Scene s = ball_scene(0);
  const Rig rig = build_rig(s);
  ASSERT_GT(rig.skin.mesh.vertices.rows(), 100);
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  const auto joints = pose_at(s, 0);
  const auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  const Positions start = sim.positions();
  for (int i = 0; i < 48; ++i) {
    const StepReport r = sim.step(joints, muscles);
    ASSERT_TRUE(r.finite);
  }
  EXPECT_LT((sim.positions() - start).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT(sim.velocities().cwiseAbs().maxCoeff(), 1e-3);
}

TEST(SkinSim, FastMotionNeverLeavesSkinInsideTheMuscle) {
  const Scene s = ball_scene(-9.81);
  const Rig rig = build_rig(s);
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  auto joints = pose_at(s, 0);
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  // A quarter turn in a quarter second, then back: the ball sweeps 15 cm through the skin.
  for (int i = 1; i <= 24; ++i) {
    const double deg = 90 * std::sin(M_PI * i / 24.0);
    joints = pose_at(s, deg);
    muscles.set_transforms(rig.muscle_transforms(joints));
    const StepReport r = sim.step(joints, muscles);
    ASSERT_TRUE(r.finite);
    EXPECT_LE(r.max_penetration, 0.5 * s.implicit.voxel_size) << "step " << i;
    EXPECT_EQ(r.iterations, s.simulation.iterations);
  }
}

TEST(SkinSim, SkinFollowsTheLinkAndSagsUnderGravity) {
  auto settled_centre = [](double gravity) {
    Scene s = ball_scene(gravity);
    s.tissue.stiffness = 2e4;  // soft tissue: a visible sag
    const Rig rig = build_rig(s);
    SkinSim sim(rig, s.simulation, 1.0 / 48);
    const auto joints = pose_at(s, 90);  // ball now straight above the root
    const auto muscles = rig.muscles_at(joints);
    sim.reset(joints, muscles);
    for (int i = 0; i < 96; ++i) sim.step(joints, muscles);
    return Vec3(sim.positions().colwise().mean());
  };
  const Vec3 still = settled_centre(0), hanging = settled_centre(-9.81);
  EXPECT_NEAR(still.x(), 0.0, 0.005);
  EXPECT_NEAR(still.y(), 0.1, 0.005);
  // Gravity pulls the skin down against the tissue springs, and only down.
  EXPECT_LT(hanging.y(), still.y() - 1e-4);
  EXPECT_NEAR(hanging.x(), still.x(), 1e-4);
}

TEST(SkinSim, NonFiniteInputIsReportedNotThrown) {
  const Scene s = ball_scene(0);
  const Rig rig = build_rig(s);
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  auto joints = pose_at(s, 0);
  const auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  const Positions before = sim.positions();
  joints[1].translation().x() = std::numeric_limits<double>::quiet_NaN();
  StepReport r;
  EXPECT_NO_THROW(r = sim.step(joints, muscles));
  EXPECT_FALSE(r.finite);
  EXPECT_EQ(sim.positions(), before);  // the step was undone
  EXPECT_TRUE(sim.positions().allFinite());
}

TEST(SkinSim, StepsAreDeterministic) {
  const Scene s = ball_scene(-9.81);
  const Rig rig = build_rig(s);
  const Positions a = turn_steps(s, rig, 20, 4.0), b = turn_steps(s, rig, 20, 4.0);
  EXPECT_EQ(a, b);
}

// The local step's AVX2 and scalar versions (processors without AVX2) give the same skin.
TEST(SkinSim, VectorAndScalarLocalStepsAgreeBitForBit) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (!__builtin_cpu_supports("avx2")) GTEST_SKIP() << "no AVX2 here: only the scalar version runs";
#else
  GTEST_SKIP() << "no AVX2 version on this processor";
#endif
  const Scene s = ball_scene(-9.81);
  const Rig rig = build_rig(s);
  auto run = [&](bool vector) {
    SkinSim sim(rig, s.simulation, 1.0 / 48);
    sim.use_vector_kernels(vector);
    auto joints = pose_at(s, 0);
    auto muscles = rig.muscles_at(joints);
    sim.reset(joints, muscles);
    for (int i = 1; i <= 6; ++i) {
      joints = pose_at(s, 15.0 * i);
      muscles.set_transforms(rig.muscle_transforms(joints));
      sim.step(joints, muscles);
    }
    return sim.positions();
  };
  const Positions a = run(true), b = run(false);
  EXPECT_GT((a - rig.skin.mesh.vertices).cwiseAbs().maxCoeff(), 1e-3);  // the skin did move
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), sizeof(double) * size_t(a.size())));
}

TEST(SkinSim, ElasticEnergyIsZeroAtRestAndGrowsWithStretch) {
  Scene s = ball_scene(0);
  const Rig rig = build_rig(s);
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  const auto joints = pose_at(s, 0);
  const Positions& rest = rig.skin.mesh.vertices;
  EXPECT_NEAR(sim.elastic_energy(rest, joints), 0.0, 1e-12);
  const Vec3 c(0.1, 0, 0);
  Positions grown = rest;
  for (long i = 0; i < grown.rows(); ++i) grown.row(i) = (c + 1.05 * (Vec3(rest.row(i)) - c)).transpose();
  Positions grown_more = rest;
  for (long i = 0; i < grown.rows(); ++i) grown_more.row(i) = (c + 1.10 * (Vec3(rest.row(i)) - c)).transpose();
  const double e1 = sim.elastic_energy(grown, joints), e2 = sim.elastic_energy(grown_more, joints);
  EXPECT_GT(e1, 0);
  // Quadratic in the stretch: twice the strain, four times the energy (within a few percent).
  EXPECT_NEAR(e2 / e1, 4.0, 0.1);
}

// The step's time split: self-collision has its own entry, exactly 0 when it is off and taking
// time when it is on, apart from the constraints; the parts never add up to more than the step.
TEST(SkinSim, SelfCollisionTimeIsReportedApartAndZeroWhenOff) {
  Scene s = ball_scene(-9.81);
  const Rig rig = build_rig(s);
  for (const bool on : {false, true}) {
    s.simulation.self_collision = on;
    SkinSim sim(rig, s.simulation, 1.0 / 48);
    EXPECT_EQ(sim.self_thickness() > 0, on);
    auto joints = pose_at(s, 0);
    auto muscles = rig.muscles_at(joints);
    sim.reset(joints, muscles);
    for (int i = 1; i <= 4; ++i) {
      joints = pose_at(s, 10.0 * i);
      muscles.set_transforms(rig.muscle_transforms(joints));
      const StepReport r = sim.step(joints, muscles);
      if (on) {
        EXPECT_GT(r.ms_self, 0) << "step " << i;
      } else {
        EXPECT_EQ(r.ms_self, 0.0) << "step " << i;
      }
      EXPECT_GE(r.ms_constraints, 0) << "step " << i;
      EXPECT_LE(r.ms_forces + r.ms_solve + r.ms_constraints + r.ms_self, r.ms + 1e-9) << "step " << i;
    }
  }
}

TEST(SkinSim, PinnedVerticesFollowTheirLink) {
  std::string text = R"({
    "leman_scene": 1,
    "skeleton": {"joints": [{"name": "root"},
      {"name": "arm", "parent": "root", "dofs": [{"axis": "z"}]}]},
    "muscles": [{"name": "ball", "link": "arm", "axes": [0.04, 0.04, 0.04], "position": [0.1, 0, 0]}],
    "skin": {"edge_length": 0.01},
    "pins": [{"joint": "arm", "radius": 0.08}]
  })";
  const Scene s = parse_scene(text, "pins", "");
  const Rig rig = build_rig(s);
  ASSERT_GT(rig.skin.pinned_count(), 0);
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  auto joints = pose_at(s, 0);
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  joints = pose_at(s, 30);
  muscles.set_transforms(rig.muscle_transforms(joints));
  sim.step(joints, muscles);
  for (long i = 0; i < rig.skin.mesh.vertices.rows(); ++i) {
    if (rig.skin.pin_link[i] < 0) continue;
    const Vec3 target = joints[1] * Vec3(rig.skin.pin_local.row(i));
    EXPECT_LT((Vec3(sim.positions().row(i)) - target).norm(), 1e-12);
  }
}

// The step's report measures the positions the step returns, the same as a fresh sample of the
// union at every vertex would (the step reuses its reaction pass's sample where nothing moved).
TEST(SkinSim, ReportMeasuresTheFinalPositions) {
  Scene s = ball_scene(-9.81);
  s.pins.push_back({"root", 0.065});
  const Rig rig = build_rig(s);
  ASSERT_GT(rig.skin.pinned_count(), 0);
  SkinSim sim(rig, s.simulation, 1.0 / 48);
  auto joints = pose_at(s, 0);
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  int touching = 0, pinned_inside = 0;
  for (int i = 1; i <= 16; ++i) {
    joints = pose_at(s, 60 * std::sin(M_PI * i / 16.0));
    muscles.set_transforms(rig.muscle_transforms(joints));
    const StepReport r = sim.step(joints, muscles);
    ASSERT_TRUE(r.finite);
    VecX d;
    Positions g;
    VecXi which;
    muscles.query(sim.positions(), d, g, which);
    double pen = 0, pinned_pen = 0, fat = 0;
    for (long v = 0; v < d.size(); ++v) {
      if (which[v] < 0) continue;
      if (rig.skin.pin_link[v] >= 0) {
        pinned_pen = std::max(pinned_pen, -d[v]);
        continue;
      }
      pen = std::max(pen, -d[v]);
      fat = std::max(fat, rig.skin.fat[v] - d[v]);
    }
    EXPECT_EQ(r.max_penetration, pen) << "step " << i;
    EXPECT_EQ(r.max_pinned_penetration, pinned_pen) << "step " << i;
    EXPECT_EQ(r.max_fat_violation, fat) << "step " << i;
    touching += r.contacts > 0;
    pinned_inside += pinned_pen > 0;
  }
  EXPECT_GT(touching, 0);
  EXPECT_GT(pinned_inside, 0);  // the pinned vertices were measured where their pins put them
}

namespace {

// Volume of the solid {d < 0} of a union query, by counting grid cells over its bounds.
double union_volume(const implicit::UnionQuery& u, double h) {
  const Box3 b = u.bounds();
  long inside = 0, n = 0;
  Positions pts;
  std::vector<Vec3> buf;
  for (double x = b.min.x(); x <= b.max.x(); x += h)
    for (double y = b.min.y(); y <= b.max.y(); y += h)
      for (double z = b.min.z(); z <= b.max.z(); z += h) buf.emplace_back(x, y, z);
  pts.resize(long(buf.size()), 3);
  for (size_t i = 0; i < buf.size(); ++i) pts.row(long(i)) = buf[i].transpose();
  VecX d;
  u.distance(pts, d);
  for (long i = 0; i < d.size(); ++i, ++n) inside += d[i] < 0;
  return double(inside) * h * h * h;
}

Scene biceps_scene(double activation = 0) {
  return parse_scene(R"({
    "leman_scene": 1,
    "skeleton": {"joints": [{"name": "shoulder"},
      {"name": "elbow", "parent": "shoulder", "offset": [0.3, 0, 0], "dofs": [{"axis": "z", "min": 0, "max": 150}]}]},
    "muscles": [{"name": "biceps", "link": "shoulder", "axes": [0.03, 0.03, 0.11],
      "position": [0.16, 0.03, 0], "rotation": [0, 90, 0],
      "span": {"origin": [0.05, 0.03, 0], "insertion_link": "elbow", "insertion": [0.03, 0.02, 0],
               "activation": )" + std::to_string(activation) + R"(}}],
    "skin": {"edge_length": 0.012}
  })", "biceps", "");
}

}  // namespace

TEST(SpanningMuscle, BulgesAsTheElbowBendsAndKeepsItsVolume) {
  const Scene s = biceps_scene();
  const Rig rig = build_rig(s);
  ASSERT_TRUE(rig.muscle_span[0].has_value());
  double rest_volume = 0, rest_thickness = 0;
  for (double deg : {0.0, 45.0, 90.0, 130.0}) {
    const auto joints = pose_at(s, deg);
    const auto muscles = rig.muscles_at(joints);
    const double v = union_volume(muscles, 0.002);
    // Thickness across the axis at the muscle's centre, from the query: how far up from the
    // centre the surface is.
    const Vec3 c = muscles.placed(0).world_from_local.translation();
    const Vec3 axis = (joints[1] * Vec3(0.03, 0.02, 0) - Vec3(0.05, 0.03, 0)).normalized();
    const Vec3 up = axis.cross(Vec3::UnitZ()).normalized();
    double t = 0;
    while (muscles.query(c + t * up).distance < 0 && t < 0.2) t += 0.0005;
    if (deg == 0) {
      rest_volume = v;
      rest_thickness = t;
      EXPECT_NEAR(v, implicit::volume(s.muscles[0].shape), 0.03 * v);
    } else {
      EXPECT_NEAR(v / rest_volume, 1.0, 0.03) << deg << " degrees";
      EXPECT_GT(t, rest_thickness) << deg << " degrees: a shorter muscle is thicker";
    }
  }
}

TEST(SpanningMuscle, ActivationThickensTheBelly) {
  const Scene relaxed = biceps_scene(0), tense = biceps_scene(1);
  const Rig a = build_rig(relaxed), b = build_rig(tense);
  const auto joints = pose_at(relaxed, 60);
  const Mat3 la = a.muscle_transforms(joints)[0].linear(), lb = b.muscle_transforms(joints)[0].linear();
  EXPECT_NEAR(std::abs(la.determinant()), 1.0, 1e-9);
  EXPECT_NEAR(std::abs(lb.determinant()), 1.0, 1e-9);
  // The muscle's local x (across the axis) is longer when it contracts.
  EXPECT_GT((lb * Vec3::UnitX()).norm(), (la * Vec3::UnitX()).norm() * 1.1);
}

TEST(SpanningMuscle, ActivationIsKeyedLikeADof) {
  std::string text = scene_to_json(biceps_scene());
  auto j = nlohmann::json::parse(text);
  j["animation"]["keys"] = {{{"time", 0.0}, {"activations", {{"biceps", 0.0}}}},
                            {{"time", 1.0}, {"activations", {{"biceps", 1.0}}}}};
  const Scene s = parse_scene(j.dump(), "keyed", "");
  EXPECT_EQ(s.activations_at(0.0)[0], 0.0);
  EXPECT_NEAR(s.activations_at(0.5)[0], 0.5, 1e-12);  // two keys: Catmull-Rom is linear here
  EXPECT_EQ(s.activations_at(2.0)[0], 1.0);
  EXPECT_EQ(scene_to_json(parse_scene(scene_to_json(s), "again", "")), scene_to_json(s));
  const Rig rig = build_rig(s);
  const auto joints = pose_at(s, 30);
  const auto a0 = s.activations_at(0.0), a1 = s.activations_at(1.0);
  const double w0 = (rig.muscle_transforms(joints, &a0)[0].linear() * Vec3::UnitX()).norm();
  const double w1 = (rig.muscle_transforms(joints, &a1)[0].linear() * Vec3::UnitX()).norm();
  EXPECT_GT(w1, w0 * 1.1);
  // Only spanning muscles have an activation.
  j["muscles"][0].erase("span");
  try {
    parse_scene(j.dump(), "keyed", "");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("animation.keys[0].activations.biceps"), std::string::npos) << e.what();
  }
}

namespace {

// Runs the ball scene through a swing of `degrees` over `seconds`, then holds still for `hold`
// seconds; returns per step the largest distance of a skin vertex from where the link alone would
// carry it (its anchor), i.e. how much the skin lags, stretches and overshoots.
std::vector<double> swing(Scene s, double degrees, double seconds, double hold) {
  const Rig rig = build_rig(s);
  const double dt = 1.0 / 48;
  SkinSim sim(rig, s.simulation, dt);
  auto joints = pose_at(s, 0);
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  std::vector<double> lag;
  const int moving = int(std::lround(seconds / dt)), still = int(std::lround(hold / dt));
  for (int i = 1; i <= moving + still; ++i) {
    const double u = std::min(1.0, double(i) / moving);
    joints = pose_at(s, degrees * u);
    muscles.set_transforms(rig.muscle_transforms(joints));
    sim.step(joints, muscles);
    double worst = 0;
    for (long v = 0; v < sim.positions().rows(); ++v) {
      const Vec3 rigid = joints[size_t(rig.skin.anchor_link[v])] * Vec3(rig.skin.anchor_local.row(v));
      worst = std::max(worst, (Vec3(sim.positions().row(v)) - rigid).norm());
    }
    lag.push_back(worst);
  }
  return lag;
}

Scene soft_ball(double damping) {
  Scene s = ball_scene(0);
  s.tissue.stiffness = 2e4;
  s.tissue.damping = 0;
  s.simulation.damping = damping;
  return s;
}

}  // namespace

TEST(SkinBehaviour, FollowThroughOvershootsAndSettlesLessWithMoreDamping) {
  // The skin shell on a ball, held by soft tissue: a quick quarter turn, then an abrupt stop.
  // Track the shell's centroid in the link frame, along the direction of motion (local +y for a
  // turn about z): it lags behind while turning, swings past its rest place after the stop.
  auto run = [](double damping) {
    Scene s = ball_scene(0);
    s.tissue.stiffness = 2e3;
    s.tissue.damping = 0;
    s.simulation.damping = damping;
    const Rig rig = build_rig(s);
    const double dt = 1.0 / 240;
    SkinSim sim(rig, s.simulation, dt);
    auto joints = pose_at(s, 0);
    auto muscles = rig.muscles_at(joints);
    sim.reset(joints, muscles);
    for (int i = 0; i < 240; ++i) sim.step(joints, muscles);  // settle
    const double rest = (joints[1].inverse() * Vec3(sim.positions().colwise().mean())).y();
    std::vector<double> along;
    for (int i = 1; i <= 60 + 480; ++i) {
      joints = pose_at(s, 90 * std::min(1.0, i / 60.0));
      muscles.set_transforms(rig.muscle_transforms(joints));
      sim.step(joints, muscles);
      along.push_back((joints[1].inverse() * Vec3(sim.positions().colwise().mean())).y() - rest);
    }
    return along;
  };
  const auto low = run(0.5), high = run(60);
  const auto peak = [](const std::vector<double>& v) { return *std::max_element(v.begin() + 60, v.end()); };
  EXPECT_LT(*std::min_element(low.begin(), low.begin() + 60), -1e-4) << "it lags while turning";
  EXPECT_GT(peak(low), 1e-4) << "and overshoots after the stop";
  EXPECT_LT(peak(high), 0.6 * peak(low)) << "more damping, less overshoot";
  EXPECT_LT(std::abs(low.back()), 0.3 * peak(low)) << "and it settles";
}

TEST(SkinBehaviour, AFastMoveDeformsMoreThanASlowOne) {
  const auto fast = swing(soft_ball(1), 60, 0.2, 0);
  const auto slow = swing(soft_ball(1), 60, 2.0, 0);
  EXPECT_GT(*std::max_element(fast.begin(), fast.end()),
            2.0 * *std::max_element(slow.begin(), slow.end()));
}

TEST(SkinBehaviour, SameRunOnOneAndTwoThreadsIsBitIdentical) {
  auto run = [](int threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
    const Scene s = ball_scene(-9.81);
    return turn_steps(s, build_rig(s), 24, 5.0);
  };
  EXPECT_EQ(run(1), run(2));
}

// Self-collision's search splits over threads (the traversal's top subtrees, the candidate
// list's chunks): on the shipped flexion, through the first fold of the crease, one thread and
// two give the same skin bit for bit, and the search did find and cut motions.
TEST(SkinBehaviour, SelfCollisionOnOneAndTwoThreadsIsBitIdentical) {
  const Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm_flex.json");
  ASSERT_TRUE(s.simulation.self_collision);
  const Rig rig = build_rig(s);
  auto run = [&](int threads, long& candidates, long& impacts) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
    const double h = 1.0 / 48;
    SkinSim sim(rig, s.simulation, h);
    auto joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, 0.0, &s.pose));
    auto muscles = rig.muscles_at(joints);
    sim.reset(joints, muscles);
    candidates = impacts = 0;
    for (int k = 1; k <= 60; ++k) {  // to the 90-degree hold, where the crease has folded
      const double t = k * h;
      joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, t, &s.pose));
      const std::vector<double> acts = s.activations_at(t);
      muscles.set_transforms(rig.muscle_transforms(joints, &acts));
      const StepReport r = sim.step(joints, muscles);
      EXPECT_TRUE(r.finite);
      candidates += r.self.candidates;
      impacts += r.self.impacts;
    }
    return sim.positions();
  };
  long c1 = 0, i1 = 0, c2 = 0, i2 = 0;
  const Positions one = run(1, c1, i1), two = run(2, c2, i2);
  EXPECT_GT(c1, 10000);
  EXPECT_GT(i1, 0);
  EXPECT_EQ(c1, c2);
  EXPECT_EQ(i1, i2);
  ASSERT_EQ(one.rows(), two.rows());
  EXPECT_EQ(0, std::memcmp(one.data(), two.data(), sizeof(double) * size_t(one.size())));
}

namespace {

// The ball scene with stiff tissue, its skin at rest at the pose, and its highest vertex: a
// vertex to pull on.
struct BallToPull {
  explicit BallToPull(const Scene& scene)
      : s(scene), rig(build_rig(s)), sim(rig, s.simulation, 1.0 / 48), joints(pose_at(s, 0)),
        muscles(rig.muscles_at(joints)) {
    sim.reset(joints, muscles);
    for (long i = 0; i < sim.positions().rows(); ++i)
      if (sim.positions()(i, 1) > sim.positions()(top, 1)) top = i;
  }
  Scene s;
  Rig rig;
  SkinSim sim;
  std::vector<Iso3> joints;
  implicit::UnionQuery muscles;
  long top = 0;
};

Scene stiff_tissue_ball() {
  Scene s = ball_scene(0);
  s.tissue.stiffness = 2e4;
  return s;
}

}  // namespace

TEST(SkinBehaviour, DragSpringPullsAVertexAndLetsGo) {
  BallToPull b(stiff_tissue_ball());
  SkinSim& sim = b.sim;
  const auto& joints = b.joints;
  const auto& muscles = b.muscles;
  const long top = b.top;
  const Vec3 start = sim.positions().row(top);
  const Vec3 target = start + Vec3(0, 0.03, 0);  // pull straight out
  sim.set_drag(top, target, 50);
  for (int i = 0; i < 48; ++i) sim.step(joints, muscles);
  const double pulled = (Vec3(sim.positions().row(top)) - start).y();
  EXPECT_GT(pulled, 0.005);
  EXPECT_LT(pulled, 0.03);
  sim.clear_drag();
  for (int i = 0; i < 96; ++i) sim.step(joints, muscles);
  EXPECT_LT((Vec3(sim.positions().row(top)) - start).norm(), 0.3 * pulled) << "released, it springs back";
  EXPECT_THROW(sim.set_drag(-1, target, 1), Error);
}

TEST(SkinBehaviour, StrainLimitingBoundsEveryEdgesStretch) {
  // A soft skin pulled hard at one vertex: its edges there stretch far, unless the strain limit
  // holds every edge to the limit times its rest length (the contact pass after it may move an
  // end a little). Off, or at a limit never reached, the step is the same, bit for bit.
  const auto pulled = [](double limit, StepReport* last) {
    Scene s = stiff_tissue_ball();
    s.simulation.stretch = 2;
    s.simulation.strain_limit = limit;
    BallToPull b(s);
    SkinSim& sim = b.sim;
    const Rig& rig = b.rig;
    sim.set_drag(b.top, Vec3(sim.positions().row(b.top)) + Vec3(0, 0.05, 0), 500);
    double worst = 0;
    const Positions& X = rig.skin.mesh.vertices;
    for (int n = 0; n < 48; ++n) {
      const StepReport r = sim.step(b.joints, b.muscles);
      if (last) *last = r;
      for (const auto& [i, j] : mesh::unique_edges(rig.skin.mesh.triangles))
        worst = std::max(worst, (sim.positions().row(i) - sim.positions().row(j)).norm() /
                                    (X.row(i) - X.row(j)).norm());
    }
    return std::make_pair(worst, sim.positions());
  };
  StepReport off_report, on_report;
  const auto [free_stretch, free_x] = pulled(0, &off_report);
  const auto [limited, limited_x] = pulled(1.3, &on_report);
  EXPECT_GT(free_stretch, 1.6);
  EXPECT_LT(limited, 1.3 * 1.01);
  EXPECT_GT(on_report.strain_limited, 0);
  EXPECT_GT(on_report.ms_strain, 0);
  EXPECT_EQ(off_report.ms_strain, 0.0);
  EXPECT_EQ(off_report.strain_limited, 0);
  // A limit the skin never reaches changes nothing.
  const auto [loose, loose_x] = pulled(10, nullptr);
  EXPECT_EQ(loose, free_stretch);
  EXPECT_TRUE(loose_x == free_x);
}

TEST(SkinBehaviour, StableFromVerySoftToVeryStiffAtAnyFrameRateAndMass) {
  for (double stretch : {0.5, 50.0, 5e5})
    for (double dt : {1.0 / 24, 1.0 / 240})
      for (double density : {0.3, 30.0, 300.0}) {
        Scene s = ball_scene(-9.81);
        s.simulation.stretch = stretch;
        s.simulation.bend = stretch / 10;
        s.simulation.density = density;
        const Rig rig = build_rig(s);
        SkinSim sim(rig, s.simulation, dt);
        auto joints = pose_at(s, 0);
        auto muscles = rig.muscles_at(joints);
        sim.reset(joints, muscles);
        const Vec3 c0 = sim.positions().colwise().mean();
        double worst = 0;
        for (int i = 1; i <= 40; ++i) {
          joints = pose_at(s, 120 * std::sin(i * 0.3));  // a violent shake
          muscles.set_transforms(rig.muscle_transforms(joints));
          const StepReport r = sim.step(joints, muscles);
          ASSERT_TRUE(r.finite) << stretch << " " << dt << " " << density;
          for (long v = 0; v < sim.positions().rows(); ++v)
            worst = std::max(worst, (Vec3(sim.positions().row(v)) - c0).norm());
        }
        // Bounded: nothing flies away from the 10 cm arm the ball swings on.
        EXPECT_LT(worst, 0.5) << "stretch " << stretch << " dt " << dt << " density " << density;
      }
}

TEST(SkinBehaviour, SkinSlidesOverATurningMuscleUnlessFrictionHoldsIt) {
  // A ball turning about its own centre under a skin that presses on it (rubber tension) and is
  // held by nothing else: frictionless, the ball turns beneath the skin; with friction the skin
  // is carried along.
  auto turned = [](double friction) {
    Scene s = parse_scene(R"({
      "leman_scene": 1,
      "skeleton": {"joints": [{"name": "root"},
        {"name": "arm", "parent": "root", "dofs": [{"axis": "z"}]}]},
      "muscles": [{"name": "ball", "link": "arm", "axes": [0.04, 0.04, 0.04]}],
      "skin": {"edge_length": 0.01},
      "tissue": {"stiffness": 0, "damping": 0},
      "simulation": {"gravity": [0, 0, 0], "damping": 0.5, "tension": 0.05}
    })", "egg", "");
    s.simulation.friction = friction;
    const Rig rig = build_rig(s);
    SkinSim sim(rig, s.simulation, 1.0 / 96);
    auto joints = pose_at(s, 0);
    auto muscles = rig.muscles_at(joints);
    sim.reset(joints, muscles);
    const Positions start = sim.positions();
    for (int i = 1; i <= 96; ++i) {
      joints = pose_at(s, 45.0 * i / 96);
      muscles.set_transforms(rig.muscle_transforms(joints));
      sim.step(joints, muscles);
    }
    // Mean turn of the skin about z, from the vertices away from the axis.
    double sum = 0;
    int n = 0;
    for (long v = 0; v < start.rows(); ++v) {
      const double r = std::hypot(start(v, 0), start(v, 1));
      if (r < 0.02) continue;
      double a = std::atan2(sim.positions()(v, 1), sim.positions()(v, 0)) - std::atan2(start(v, 1), start(v, 0));
      a = std::remainder(a, 2 * M_PI);
      sum += a * 180 / M_PI;
      ++n;
    }
    return sum / n;
  };
  const double free_turn = turned(0.0), held_turn = turned(1.0);
  // Measured: 17 degrees frictionless, 44.6 with friction 1, for a 45 degree turn.
  EXPECT_GT(held_turn, 30.0) << "friction carries the skin with the muscle";
  EXPECT_LT(free_turn, 0.6 * held_turn) << "without friction the muscle slides beneath the skin";
  EXPECT_GT(free_turn, 0.0);
}

// Every energy term's gradient against central finite differences of the energy: stretch and
// bending springs, connective tissue, pins (the ball scene pins nothing; the arm pins its clavicle).
// Once running, a step allocates nothing (on any thread): its scratch is sized when the
// simulation is made. Through the arm's animation, at the benchmark's time step.
TEST(SkinSim, StepsDoNotAllocateOnceRunning) {
  if (!leman::testing::counting_allocations())
    GTEST_SKIP() << "allocations are not counted under the address sanitizer";
  const Scene s = load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json");
  const Rig rig = build_rig(s);
  const double h = 1.0 / 60;
  SkinSim sim(rig, s.simulation, h);
  auto joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, 0.0, &s.pose));
  auto muscles = rig.muscles_at(joints);
  sim.reset(joints, muscles);
  const long before_first = leman::testing::allocations();
  long in_steps = 0, contacts = 0;
  for (int k = 1; k <= 40; ++k) {
    joints = s.skeleton.forward(evaluate(s.skeleton, s.animation, 3 * k * h, &s.pose));
    muscles.set_transforms(rig.muscle_transforms(joints));
    const long a = leman::testing::allocations();
    const StepReport r = sim.step(joints, muscles);
    const long used = leman::testing::allocations() - a;
    ASSERT_TRUE(r.finite);
    contacts += r.contacts;
    if (k > 2) in_steps += used;  // the first steps may still warm the thread pool up
  }
  EXPECT_GT(leman::testing::allocations(), before_first);  // the counter does count
  EXPECT_GT(contacts, 0);                                   // the contact passes ran
  EXPECT_EQ(in_steps, 0);
}

TEST(SkinSim, EnergyGradientMatchesFiniteDifferences) {
  for (const bool arm : {false, true}) {
    const Scene s = arm ? load_scene(std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json") : ball_scene(0);
    const Rig rig = build_rig(s);
    SkinSim sim(rig, s.simulation, 1.0 / 48);
    const auto joints = s.skeleton.forward(s.skeleton.rest_pose());
    // A deformed state: every term away from its minimum.
    Positions x = rig.skin.mesh.vertices;
    for (long i = 0; i < x.rows(); ++i)
      x.row(i) += 0.004 * Eigen::RowVector3d(std::sin(37.0 * i), std::cos(11.0 * i), std::sin(5.0 * i + 1));
    Positions g;
    sim.elastic_gradient(x, joints, g);
    double worst = 0, scale = g.cwiseAbs().maxCoeff();
    ASSERT_GT(scale, 0);
    const double h = 1e-6;
    for (long i = 0; i < x.rows(); i += std::max<long>(1, x.rows() / 60)) {
      for (int k = 0; k < 3; ++k) {
        Positions a = x, b = x;
        a(i, k) += h;
        b(i, k) -= h;
        const double fd = (sim.elastic_energy(a, joints) - sim.elastic_energy(b, joints)) / (2 * h);
        worst = std::max(worst, std::abs(fd - g(i, k)));
      }
    }
    EXPECT_LT(worst, 1e-5 * scale + 1e-7) << (arm ? "arm" : "ball");
    if (arm) {
      EXPECT_GT(rig.skin.pinned_count(), 0);
    }
  }
}

// The projective-dynamics iterations minimise inertia + elastic energy: with no muscles in the
// way, many iterations leave the objective's gradient M/h^2 (x - y) + grad E near zero.
TEST(SkinSim, IterationsBalanceInertiaAndElasticForces) {
  // The relative imbalance left after `iterations` projective-dynamics iterations of one step.
  auto imbalance = [](int iterations) {
    Scene s = ball_scene(0);
    s.simulation.iterations = iterations;
    s.tissue.damping = 0;
    s.simulation.damping = 0;
    const Rig rig = build_rig(s);
    const double h = 1.0 / 48;
    SkinSim sim(rig, s.simulation, h);
    const auto joints = pose_at(s, 0);
    implicit::UnionQuery none(std::vector<implicit::Placed>{});
    sim.reset(joints, none);
    const VecX& m = sim.masses();
    const Positions before = sim.positions();
    const Positions v0 = sim.velocities();
    // The link turns under the skin: the tissue anchors move and the skin must follow.
    std::vector<Iso3> turned = joints;
    for (auto& j : turned) j = Iso3(Eigen::AngleAxisd(0.2, Vec3::UnitY())) * j;
    sim.step(turned, none);
    const Positions x = sim.positions();
    Positions g;
    sim.elastic_gradient(x, turned, g);
    double worst = 0, scale = 0;
    for (long i = 0; i < x.rows(); ++i) {
      const Eigen::RowVector3d inertia = m[i] / (h * h) * (x.row(i) - (before.row(i) + h * v0.row(i)));
      worst = std::max(worst, (inertia + g.row(i)).norm());
      scale = std::max(scale, g.row(i).norm());
    }
    EXPECT_GT(scale, 1e-3);  // the forces are real, not zero at rest
    return worst / scale;
  };
  const double few = imbalance(1), many = imbalance(200);
  EXPECT_LT(many, 1e-3);
  EXPECT_GT(few, 10 * many);  // the check sees an unconverged step
}

// A rebuild after an edit reuses the level sets of muscles whose shape did not change, even when
// they moved or turned (the level set is in the muscle's own frame), and gives the same muscle
// layer as a build from scratch.
TEST(Rig, RebuildKeepsTheLevelSetsOfMusclesThatOnlyMoved) {
  const Scene s = ball_scene();
  const Rig first = build_rig(s);
  Scene moved = s;
  moved.muscles[0].position = Vec3(0.12, 0.01, 0);
  moved.muscles[0].rotation = Vec3(0, 0, 30);
  const Rig again = build_rig(moved, {}, {&s, &first});
  ASSERT_EQ(again.muscle_sets.size(), 1u);
  EXPECT_TRUE(again.muscle_sets[0].shares(first.muscle_sets[0]));
  const Rig scratch = build_rig(moved);
  EXPECT_FALSE(scratch.muscle_sets[0].shares(first.muscle_sets[0]));
  const auto joints = pose_at(moved, 20);
  Positions probe = scratch.skin.mesh.vertices;
  VecX da, db;
  Positions ga, gb;
  VecXi wa, wb;
  again.muscles_at(joints).query(probe, da, ga, wa);
  scratch.muscles_at(joints).query(probe, db, gb, wb);
  EXPECT_EQ(da, db);
  EXPECT_EQ(ga, gb);
  EXPECT_EQ(again.skin.mesh.vertices, scratch.skin.mesh.vertices);
  // A new shape is a new level set.
  Scene bigger = moved;
  bigger.muscles[0].shape.axes = Vec3(0.05, 0.04, 0.04);
  const Rig third = build_rig(bigger, {}, {&moved, &again});
  EXPECT_FALSE(third.muscle_sets[0].shares(again.muscle_sets[0]));
}

namespace {

// A membrane-like system: a closed grid's graph Laplacian (springs of weight 10 to 14) plus a
// diagonal `mass` (1 to 7 times), as the skin's springs and masses give.
Eigen::SparseMatrix<double> membrane_system(int side, double mass) {
  const int n = side * side;  // a torus grid: no boundary, like a closed skin
  std::vector<Eigen::Triplet<double>> trip;
  auto id = [&](int a, int b) { return ((a + side) % side) * side + (b + side) % side; };
  for (int a = 0; a < side; ++a)
    for (int b = 0; b < side; ++b) {
      const int i = id(a, b);
      trip.emplace_back(i, i, mass * (1 + (i % 7)));
      for (const int j : {id(a + 1, b), id(a, b + 1), id(a + 1, b + 1)}) {
        const double w = 10.0 + double((i * 31 + j) % 5);
        trip.emplace_back(i, i, w);
        trip.emplace_back(j, j, w);
        trip.emplace_back(i, j, -w);
        trip.emplace_back(j, i, -w);
      }
    }
  Eigen::SparseMatrix<double> A(n, n);
  A.setFromTriplets(trip.begin(), trip.end());
  return A;
}

Positions membrane_rhs(long n) {
  Positions b(n, 3);
  for (long i = 0; i < n; ++i) b.row(i) << std::sin(0.1 * double(i)), std::cos(0.37 * double(i)), double(i % 11) - 5.0;
  return b;
}

// One factorisation of A checked against Eigen's own LDL^T solve x_ref: split between two
// threads for real, the same bit for bit on one and two threads, within `one_solve` of x_ref
// (relative, per coordinate), and converging to round-off when it solves for corrections, as
// the simulation uses it.
void check_prefactored(Prefactored3& solver, const Eigen::SparseMatrix<double>& A, const Positions& b,
                       const Positions& xr, double one_solve) {
  EXPECT_LT(solver.serial_fraction(), 0.1);  // nearly all of the factor is swept two-wide
  Positions x1, x2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    solver.solve(b, x1);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    solver.solve(b, x2);
  }
  EXPECT_EQ(0, std::memcmp(x1.data(), x2.data(), sizeof(double) * size_t(x1.size())));
  for (int c = 0; c < 3; ++c) EXPECT_LT((x1.col(c) - xr.col(c)).norm(), one_solve * xr.col(c).norm()) << "column " << c;
  // Corrections: x += A^-1 (b - A x).
  Positions x = x1, r(A.rows(), 3), dx;
  for (int it = 0; it < 8; ++it) {
    for (int c = 0; c < 3; ++c) r.col(c) = b.col(c) - A * x.col(c);
    solver.solve(r, dx);
    x += dx;
  }
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT((x.col(c) - xr.col(c)).norm(), 1e-11 * xr.col(c).norm()) << "column " << c;
    EXPECT_LT((A * x.col(c) - b.col(c)).norm(), 1e-11 * b.col(c).norm()) << "column " << c;
  }
}

Positions eigen_solve(const Eigen::SparseMatrix<double>& A, const Positions& b) {
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> reference(A);
  EXPECT_EQ(reference.info(), Eigen::Success);
  Positions xr(A.rows(), 3);
  for (int c = 0; c < 3; ++c) xr.col(c) = reference.solve(b.col(c));
  return xr;
}

}  // namespace

// The factor in single precision, on a system as well conditioned as the skin's and on a badly
// conditioned one. One solve: the factor and the supernodes' products are in single precision
// (measured: 9e-8 and 6e-6).
TEST(Prefactored3, SolvesLikeEigenAndIsTheSameOnAnyThreadCount) {
  for (const double mass : {1.0, 1e-3}) {  // condition numbers of about 1e2 and 1e5
    SCOPED_TRACE("mass " + std::to_string(mass));
    const Eigen::SparseMatrix<double> A = membrane_system(120, mass);
    const Positions b = membrane_rhs(A.rows());
    Prefactored3 solver;
    solver.factorize(A, false);
    EXPECT_FALSE(solver.half_precision());
    check_prefactored(solver, A, b, eigen_solve(A, b), mass == 1.0 ? 1e-6 : 3e-5);
  }
}

// Allowed to, the factor goes to half precision where a half-precision solve is close to the
// single-precision one (the two membranes above; measured: within 4e-4 and 7e-3 of Eigen's
// solve, the probes 2e-4 and 3e-3) and stays in single where it is not (a membrane of condition
// number about 1e8; the probe 15).
TEST(Prefactored3, HalfPrecisionOnlyWhereItIsAccurateEnough) {
  Prefactored3 probe;
  probe.factorize(membrane_system(8, 1.0));
  if (probe.half_difference() == 0) GTEST_SKIP() << "this processor has no half-precision conversion (F16C)";
  for (const double mass : {1.0, 1e-3}) {
    SCOPED_TRACE("mass " + std::to_string(mass));
    const Eigen::SparseMatrix<double> A = membrane_system(120, mass);
    const Positions b = membrane_rhs(A.rows());
    Prefactored3 solver;
    solver.factorize(A);
    EXPECT_TRUE(solver.half_precision());
    EXPECT_GT(solver.half_difference(), 1e-5);  // the probe really rounds the factor to half precision
    EXPECT_LT(solver.half_difference(), 1e-2);
    check_prefactored(solver, A, b, eigen_solve(A, b), mass == 1.0 ? 2e-3 : 3e-2);
  }
  const Eigen::SparseMatrix<double> A = membrane_system(120, 1e-6);
  const Positions b = membrane_rhs(A.rows());
  Prefactored3 solver, single;
  solver.factorize(A);
  single.factorize(A, false);
  EXPECT_FALSE(solver.half_precision());
  EXPECT_GT(solver.half_difference(), 1e-2);
  Positions x, xs;
  solver.solve(b, x);
  single.solve(b, xs);
  EXPECT_EQ(0, std::memcmp(x.data(), xs.data(), sizeof(double) * size_t(x.size())));
}
