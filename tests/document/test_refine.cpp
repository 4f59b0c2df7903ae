#include "document/refine.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/error.h"
#include "document/rig_build.h"
#include "core/files.h"
#include "mesh/closest.h"
#include "mesh/ply_io.h"
#include "mesh/remesh.h"
#include "document/bake.h"
#include "document/commands.h"
#include "document/scene_io.h"
#include "document/skin_layers.h"

using namespace leman;
using namespace leman::model;

namespace {

const std::string kArm = std::string(LEMAN_SOURCE_DIR) + "/data/characters/arm.json";

// The default arm with a coarse skin, so refining it stays quick.
Scene coarse_arm() {
  Scene s = load_scene(kArm);
  set_section(s, "skin", R"({"edge_length": 0.014})", "test");
  return s;
}

double linear_field(const Vec3& p) { return 0.002 + 0.01 * p.x() - 0.02 * p.y() + 0.03 * p.z(); }

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Refine, TransferInterpolatesALinearFieldExactly) {
  const Scene s = coarse_arm();
  Rig rig = build_rig(s);
  SkinRest& low = rig.skin;
  for (long i = 0; i < low.mesh.vertices.rows(); ++i) {
    low.fat[i] = linear_field(low.mesh.vertices.row(i));
    low.tissue_stiffness[i] = 1e5 * (1 + low.mesh.vertices(i, 0));
  }
  mesh::RemeshOptions ro;
  ro.edge_length = 0.007;
  const mesh::TriMesh fine = mesh::isotropic_remesh(low.mesh, ro);
  const SkinRest high = transfer_layers(low, fine, s.skeleton);
  const auto rest = s.skeleton.forward(s.skeleton.rest_pose());
  ASSERT_EQ(high.fat.size(), fine.vertices.rows());
  for (long i = 0; i < fine.vertices.rows(); ++i) {
    const Vec3 p = fine.vertices.row(i);
    EXPECT_NEAR(high.fat[i], linear_field(p), 1e-12) << "vertex " << i;
    EXPECT_NEAR(high.tissue_stiffness[i], 1e5 * (1 + p.x()), 1e-7) << "vertex " << i;
    // Anchors are world points interpolated on the old surface, re-expressed in their link frame.
    const Vec3 anchor = rest[size_t(high.anchor_link[i])] * Vec3(high.anchor_local.row(i));
    EXPECT_LT((anchor - p).norm(), 1e-12) << "vertex " << i;
  }
  EXPECT_NEAR(high.area.sum(), low.area.sum(), 0.01 * low.area.sum());
}

TEST(Refine, FinerSkinKeepsTheLayersRoundTripsAndBakesWithoutPenetration) {
  Scene s = coarse_arm();
  // A painted fat stroke and the scene's pin region must survive the change of resolution.
  s.fat_paint.push_back({"add", Vec3(0.0, -0.05, 0.05), 0.04, 0.004});
  const Rig low = build_rig(s);
  RefineOptions opt;
  opt.factor = 2;
  RefineReport rep;
  const Scene fine = refine_scene(s, low, opt, &rep);
  ASSERT_TRUE(fine.skin_layers);
  EXPECT_EQ(fine.skin.source, "layers");
  EXPECT_TRUE(fine.fat_paint.empty());
  EXPECT_TRUE(fine.pins.empty());
  const double ratio = double(rep.vertices_after) / double(rep.vertices_before);
  EXPECT_GT(ratio, 3.0);
  EXPECT_LT(ratio, 5.0);
  EXPECT_GE(rep.edges_within, 0.95);
  EXPECT_GT(rep.after.min_angle_deg, 20.0);
  EXPECT_LT(rep.rest_max_distance, 0.01 * rep.target_edge);  // on the old surface
  // Painted fat and pins carried over: the same thickness and pinned area as before.
  const SkinRest& h = *fine.skin_layers;
  EXPECT_NEAR(h.fat.maxCoeff(), low.skin.fat.maxCoeff(), 0.1 * 0.004);
  auto pinned_area = [](const SkinRest& k) { return (k.pin_link.array() >= 0).cast<double>().matrix().dot(k.area); };
  EXPECT_NEAR(pinned_area(h), pinned_area(low.skin), 0.2 * pinned_area(low.skin));
  EXPECT_GT(h.pinned_count(), 4 * low.skin.pinned_count() / 2);

  // Saved with its .skin.ply and read back exactly.
  const std::string dir = "/tmp/leman_test_refine";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  save_scene(dir + "/fine.json", fine);
  EXPECT_TRUE(std::filesystem::exists(dir + "/fine.skin.ply"));
  const Scene back = load_scene(dir + "/fine.json");
  EXPECT_EQ(back.skin.mesh, "fine.skin.ply");
  Scene named = fine;
  named.skin.mesh = "fine.skin.ply";  // the name the save gave the layers file
  EXPECT_TRUE(back == named);
  const Rig rig = build_rig(back);
  EXPECT_EQ(rig.skin.mesh.vertices, h.mesh.vertices);
  EXPECT_EQ(rig.skin.fat, h.fat);

  // The whole animation re-simulated at the new resolution stays out of the muscles.
  BakeOptions bo;
  const BakeResult r = bake(back, rig, bo);
  for (const auto& f : r.frames) {
    EXPECT_TRUE(f.finite);
    EXPECT_LE(f.max_penetration, 0.5 * back.implicit.voxel_size) << "t = " << f.time;
  }
}

TEST(Refine, AbsurdTargetsAreRefusedBeforeAnyWork) {
  const Scene s = coarse_arm();
  const Rig rig = build_rig(s);
  int calls = 0;
  RefineOptions opt;
  opt.edge_length = 1e-5;
  opt.progress = [&](double, const std::string&) { return ++calls > 0; };
  EXPECT_NE(error_of([&] { refine_scene(s, rig, opt); }).find("would give about"), std::string::npos);
  EXPECT_EQ(calls, 0);
  opt.edge_length = 0;
  opt.factor = 0.5;
  EXPECT_THROW(refine_scene(s, rig, opt), Error);
  opt.factor = 2;
  opt.edge_length = 0.004;
  EXPECT_THROW(refine_scene(s, rig, opt), Error);  // both given
  opt.edge_length = 0;
  opt.factor = 64;
  opt.loop = true;
  EXPECT_NE(error_of([&] { refine_scene(s, rig, opt); }).find("would give about"), std::string::npos);
  EXPECT_EQ(calls, 0);
}

TEST(Refine, CancelledRefineChangesNothing) {
  const Scene s = coarse_arm();
  const Rig rig = build_rig(s);
  RefineOptions opt;
  opt.factor = 2;
  opt.progress = [](double f, const std::string&) { return f < 0.3; };
  EXPECT_THROW(refine_scene(s, rig, opt), Cancelled);
}

TEST(Refine, LoopSubdivisionOption) {
  const Scene s = coarse_arm();
  const Rig rig = build_rig(s);
  RefineOptions opt;
  opt.factor = 2;
  opt.loop = true;
  RefineReport rep;
  const Scene fine = refine_scene(s, rig, opt, &rep);
  EXPECT_EQ(fine.skin_layers->mesh.triangles.rows(), 4 * rig.skin.mesh.triangles.rows());
  EXPECT_LT(rep.rest_mean_distance, 0.2 * rep.target_edge);  // Loop shrinks a little into curves
}

TEST(Refine, CommandIsUndoable) {
  Document doc(coarse_arm());
  const Scene before = doc.scene();
  doc.apply(R"({"cmd": "refine", "factor": 2})", "t:1");
  EXPECT_EQ(doc.scene().skin.source, "layers");
  ASSERT_TRUE(doc.scene().skin_layers);
  const long n = doc.scene().skin_layers->mesh.vertices.rows();
  // Later commands keep the refined skin.
  doc.apply(R"({"cmd": "set_sim", "friction": 0.3})", "t:2");
  ASSERT_TRUE(doc.scene().skin_layers);
  EXPECT_EQ(doc.scene().skin_layers->mesh.vertices.rows(), n);
  ASSERT_TRUE(doc.undo());
  ASSERT_TRUE(doc.undo());
  EXPECT_TRUE(doc.scene() == before);
  ASSERT_TRUE(doc.redo());
  EXPECT_EQ(doc.scene().skin_layers->mesh.vertices.rows(), n);
  for (const char* bad : {R"({"cmd": "refine"})", R"({"cmd": "refine", "factor": 2, "edge_length": 0.01})",
                          R"({"cmd": "refine", "factor": 0.5})", R"({"cmd": "refine", "factor": 2, "subdivide": "cubic"})",
                          R"({"cmd": "refine", "edge_length": 0.00001})"}) {
    const Scene now = doc.scene();
    EXPECT_NE(error_of([&] { doc.apply(bad, "t:9"); }).find("t:9: refine:"), std::string::npos) << bad;
    EXPECT_TRUE(doc.scene() == now);
  }
}

TEST(Refine, BrokenLayerFilesAreClearErrors) {
  const Scene s = coarse_arm();
  const Rig rig = build_rig(s);
  const std::string dir = "/tmp/leman_test_refine_bad";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  Scene layered = s;
  layered.skin.source = "layers";
  layered.skin_layers = std::make_shared<const SkinRest>(rig.skin);
  save_scene(dir + "/a.json", layered);
  layered.skin.mesh = "a.skin.ply";
  EXPECT_TRUE(load_scene(dir + "/a.json") == layered);
  // A joint the skeleton does not have.
  std::string ply = read_file(dir + "/a.skin.ply");
  const auto at = ply.find(" elbow\n");
  ASSERT_NE(at, std::string::npos);
  std::string renamed = ply;
  renamed.replace(at, 7, " elbox\n");
  write_file_atomic(dir + "/a.skin.ply", renamed);
  std::string e = error_of([&] { load_scene(dir + "/a.json"); });
  EXPECT_NE(e.find("skin.mesh"), std::string::npos) << e;
  EXPECT_NE(e.find("'elbox'"), std::string::npos) << e;
  // Truncated.
  write_file_atomic(dir + "/a.skin.ply", ply.substr(0, ply.size() / 2));
  e = error_of([&] { load_scene(dir + "/a.json"); });
  EXPECT_NE(e.find("the file ends inside"), std::string::npos) << e;
  // Missing.
  std::filesystem::remove(dir + "/a.skin.ply");
  e = error_of([&] { load_scene(dir + "/a.json"); });
  EXPECT_NE(e.find("a.skin.ply"), std::string::npos) << e;
}

TEST(Refine, RefinedSkinIsFreeOfSelfIntersections) {
  const Scene s = coarse_arm();
  const Rig rig = build_rig(s);
  RefineOptions opt;
  opt.factor = 2;
  const Scene fine = refine_scene(s, rig, opt);
  EXPECT_FALSE(mesh::closed_manifold_problem(fine.skin_layers->mesh.vertices, fine.skin_layers->mesh.triangles));
  EXPECT_FALSE(mesh::self_intersects(fine.skin_layers->mesh));
}

// A skin mesh read from a PLY (or OBJ) file must be a closed manifold: a hole is named.
TEST(Refine, PlySkinWithAHoleIsRejectedWithTheReason) {
  const Scene s = coarse_arm();
  const Rig rig = build_rig(s);
  const std::string dir = "/tmp/leman_test_ply_skin";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  mesh::PlyMesh good;
  good.mesh = rig.skin.mesh;
  mesh::write_ply(dir + "/skin.ply", good);
  Scene from_mesh = s;
  from_mesh.directory = dir;
  from_mesh.skin.source = "mesh";
  from_mesh.skin.mesh = "skin.ply";
  EXPECT_EQ(build_rig(from_mesh).skin.mesh.vertices.rows(), rig.skin.mesh.vertices.rows());
  mesh::PlyMesh holed = good;
  holed.mesh.triangles.conservativeResize(holed.mesh.triangles.rows() - 1, 3);
  mesh::write_ply(dir + "/skin.ply", holed);
  const std::string e = error_of([&] { build_rig(from_mesh); });
  EXPECT_NE(e.find("skin.ply: the skin mesh must be a closed manifold"), std::string::npos) << e;
  EXPECT_NE(e.find("boundary"), std::string::npos) << e;
}
