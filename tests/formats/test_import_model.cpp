// Characters from other tools: the model wire format, the sandboxed reader, the bind pose and
// the animation from plain model data, and the assimp test characters end to end (import, fit,
// a short bake).
#include "formats/import_model.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>

#include "core/error.h"
#include "core/files.h"
#include "document/bake.h"
#include "document/rig_build.h"
#include "formats/model_file.h"
#include "formats/model_rig.h"
#include "formats/sandbox.h"
#include "mesh/self_intersections.h"
#include "rig/animation.h"

using namespace leman;
using namespace leman::model;

namespace {

const std::string kModels = "/usr/share/assimp/models/";

Mat4 translate(const Vec3& t) {
  Mat4 m = Mat4::Identity();
  m.block<3, 1>(0, 3) = t;
  return m;
}

Mat4 rotate(const Vec3& axis, double deg) {
  Mat4 m = Mat4::Identity();
  m.block<3, 3>(0, 0) = Eigen::AngleAxisd(deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  return m;
}

// A leg in a file's terms: root node, "hips" 1 m up, "knee" 0.5 m below it. The knee's node
// transform is bent 30 degrees, but its bind pose (the offset matrices) is straight; the mesh (a
// tetrahedron about each bone) sits at a node 5 m along x. `fbx_style`: the offsets include the
// mesh node's transform (FBX); otherwise the vertices are stored in place and the offsets are
// plain inverse binds (glTF, COLLADA, X).
ModelFile leg(bool fbx_style) {
  ModelFile f;
  const Mat4 mesh_node = translate(Vec3(5, 0, 0));
  f.nodes.push_back({"scene", -1, Mat4::Identity(), {}});
  f.nodes.push_back({"hips", 0, fbx_style ? Mat4(mesh_node * translate(Vec3(0, 1, 0))) : translate(Vec3(0, 1, 0)), {}});
  f.nodes.push_back({"knee", 1, Mat4(translate(Vec3(0, -0.5, 0)) * rotate(Vec3::UnitZ(), 30)), {}});
  f.nodes.push_back({"body", 0, mesh_node, {0}});
  const Mat4 bind_hips = translate(Vec3(0, 1, 0)), bind_knee = translate(Vec3(0, 0.5, 0));
  ModelMesh m;
  m.name = "legs";
  m.vertices.resize(8, 3);
  m.vertices << 0.1, 1.0, 0.1, -0.1, 1.0, 0.1, 0.0, 1.0, -0.1, 0.0, 0.7, 0.0,  //
      0.1, 0.5, 0.1, -0.1, 0.5, 0.1, 0.0, 0.5, -0.1, 0.0, 0.1, 0.0;
  m.triangles.resize(8, 3);
  m.triangles << 0, 2, 1, 0, 1, 3, 1, 2, 3, 2, 0, 3, 4, 6, 5, 4, 5, 7, 5, 6, 7, 6, 4, 7;
  // Offsets: FBX's inverse(bone global) * mesh global is bind^-1 M^-1 M = bind^-1 too; what
  // differs is that the same vertices are then in the mesh node's frame (5 m along x in the
  // world) and the bones' nodes sit there, while glTF/X store the vertices in place.
  m.bones.push_back({1, Mat4(bind_hips.inverse()), {{0, 1.f}, {1, 1.f}, {2, 1.f}, {3, 1.f}}});
  m.bones.push_back({2, Mat4(bind_knee.inverse()), {{4, 1.f}, {5, 1.f}, {6, 1.f}, {7, 1.f}}});
  f.meshes.push_back(m);
  // The animation: the knee turns 90 degrees about x over 1 s, the hips move 1 m along z.
  ModelAnimation a;
  a.name = "kick";
  a.duration = 10;
  a.ticks_per_second = 10;
  ModelChannel knee;
  knee.node = 2;
  knee.position = {{0, Vec3(0, -0.5, 0)}};
  knee.rotation = {{0, Eigen::Vector4d(1, 0, 0, 0)},
                   {10, Eigen::Vector4d(std::cos(M_PI / 4), std::sin(M_PI / 4), 0, 0)}};
  knee.scaling = {{0, Vec3::Ones()}};
  ModelChannel hips;
  hips.node = 1;
  const Vec3 h0 = f.nodes[1].local.block<3, 1>(0, 3);
  hips.position = {{0, h0}, {10, Vec3(h0 + Vec3(0, 0, 1))}};
  hips.rotation = {{0, Eigen::Vector4d(1, 0, 0, 0)}};
  hips.scaling = {{0, Vec3::Ones()}};
  a.channels = {knee, hips};
  f.animations.push_back(a);
  return f;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Sets an environment variable for one scope.
struct ScopedEnv {
  ScopedEnv(const char* k, const char* v) : key(k) { setenv(k, v, 1); }
  ~ScopedEnv() { unsetenv(key); }
  const char* key;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

TEST(ModelFile, BytesRoundTripAndBadBytesAreRefused) {
  const ModelFile f = leg(false);
  const std::string b = model_bytes(f);
  const ModelFile g = parse_model_bytes(b, "leg");
  ASSERT_EQ(g.nodes.size(), f.nodes.size());
  EXPECT_EQ(g.nodes[2].name, "knee");
  EXPECT_TRUE(g.nodes[2].local.isApprox(f.nodes[2].local));
  ASSERT_EQ(g.meshes.size(), 1u);
  EXPECT_EQ(g.meshes[0].vertices, f.meshes[0].vertices);
  EXPECT_EQ(g.meshes[0].bones[1].weights.size(), 4u);
  EXPECT_EQ(g.animations[0].channels[0].rotation.size(), 2u);
  // Cut short, trailing bytes, a bad tag, a count past the budget, a NaN: each an error.
  EXPECT_NE(error_of([&] { parse_model_bytes(b.substr(0, b.size() / 2), "leg"); }).find("leg: "), std::string::npos);
  EXPECT_NE(error_of([&] { parse_model_bytes(b + "x", "leg"); }).find("past its end"), std::string::npos);
  EXPECT_NE(error_of([&] { parse_model_bytes("LMODEL99" + b.substr(8), "leg"); }).find("bad tag"), std::string::npos);
  ModelBudget small;
  small.vertices = 7;
  EXPECT_NE(error_of([&] { parse_model_bytes(b, "leg", small); }).find("too many vertices"), std::string::npos);
  ModelFile nan = f;
  nan.meshes[0].vertices(3, 1) = std::nan("");
  EXPECT_NE(error_of([&] { parse_model_bytes(model_bytes(nan), "nan.obj"); }).find("nan.obj: the file holds a non-finite number"),
            std::string::npos);
  ModelFile bad_index = f;
  bad_index.meshes[0].triangles(0, 0) = 99;
  EXPECT_NE(error_of([&] { parse_model_bytes(model_bytes(bad_index), "x"); }).find("out of range"), std::string::npos);
}

// Both conventions of offset matrices give the same bind pose; the node tree's bent knee does
// not leak into it.
TEST(ModelRig, SkeletonAndMeshArePlacedByTheBindPose) {
  for (bool fbx : {false, true}) {
    const ModelRig r = rig_from_model(leg(fbx), {1.0, -1, 30});
    ASSERT_EQ(r.skeleton.joints.size(), 2u) << fbx;
    EXPECT_EQ(r.skeleton.joints[0].name, "hips");
    EXPECT_TRUE(r.skeleton.joints[0].translate);
    const auto w = r.skeleton.forward(r.skeleton.rest_pose());
    const Vec3 origin = fbx ? Vec3(5, 0, 0) : Vec3::Zero();
    EXPECT_LT((w[0].translation() - (origin + Vec3(0, 1, 0))).norm(), 1e-9) << fbx;
    EXPECT_LT((w[1].translation() - (origin + Vec3(0, 0.5, 0))).norm(), 1e-9) << fbx;
    EXPECT_LT((w[1].linear() - Mat3::Identity()).norm(), 1e-9) << "the bind pose is straight";
    EXPECT_EQ(r.placement, fbx ? "offset matrices, meshes in their nodes' frames" : "offset matrices, meshes as stored");
    // The mesh sits on its bones: the knee tetrahedron's tip is 0.4 m below the knee.
    ASSERT_EQ(r.mesh.vertices.rows(), 8);
    Box3 box;
    for (long i = 0; i < 8; ++i) box.extend(Vec3(r.mesh.vertices.row(i)));
    EXPECT_LT((box.min - (origin + Vec3(-0.1, 0.1, -0.1))).norm(), 1e-9) << fbx << " min " << box.min.transpose();
    EXPECT_EQ(r.weights.dominant(7), 1);
    EXPECT_EQ(r.weights.dominant(0), 0);
    EXPECT_DOUBLE_EQ(r.weights.of(7, 1), 1.0);
  }
}

// The file's animation becomes keys whose forward kinematics turn and move the joints as the
// file's nodes do, relative to the bind pose.
TEST(ModelRig, AnimationIsFittedToTheDofs) {
  for (bool fbx : {false, true}) {
    const ModelRig r = rig_from_model(leg(fbx), {2.0, 0, 30});  // 2 m per unit
    ASSERT_GE(r.animation.keys.size(), 2u);
    EXPECT_NEAR(r.animation.duration(), 1.0, 1e-9);
    const Pose end = evaluate(r.skeleton, r.animation, 1.0);
    const auto w = r.skeleton.forward(end);
    const auto w0 = r.skeleton.forward(r.skeleton.rest_pose());
    // The knee's channel replaces its node's bent rotation: 90 degrees about x at the end,
    // from the straight bind.
    const Mat3 want = Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX()).toRotationMatrix();
    EXPECT_LT((w[1].linear() - want).norm(), 1e-6) << fbx;
    EXPECT_LT((w[0].translation() - w0[0].translation() - Vec3(0, 0, 2)).norm(), 1e-9) << "1 unit = 2 m";
    const Pose start = evaluate(r.skeleton, r.animation, 0.0);
    EXPECT_LT((r.skeleton.forward(start)[1].linear() - Mat3::Identity()).norm(), 1e-6);
  }
  EXPECT_NE(error_of([] { find_model_animation(leg(false), "walk"); }).find("0 'kick'"), std::string::npos);
  EXPECT_EQ(find_model_animation(leg(false), "0"), 0);
  EXPECT_EQ(find_model_animation(leg(false), "kick"), 0);
}

TEST(Sandbox, ReturnsTheWorkOrItsError) {
  EXPECT_EQ(run_sandboxed([] { return std::string("bytes\0back", 10); }, {}, "w"), std::string("bytes\0back", 10));
  EXPECT_EQ(error_of([] { run_sandboxed([]() -> std::string { throw Error("no reader"); }, {}, "f.xyz"); }),
            "f.xyz: no reader");
  SandboxLimits tiny;
  tiny.output_bytes = 100;
  EXPECT_NE(error_of([&] { run_sandboxed([] { return std::string(1000, 'x'); }, tiny, "f"); }).find("more than 100 bytes"),
            std::string::npos);
}

// A crash, an abort, a hang, a CPU spin and an allocation storm in the reader are each a clean
// error naming the file, within the limits.
TEST(Sandbox, MisbehavingReaderIsStoppedAndNamed) {
  const std::string file = kModels + "X/test_cube_text.x";
  SandboxLimits lim;
  lim.cpu_seconds = 1;
  lim.wall_seconds = 1.5;
  lim.memory_bytes = uint64_t(256) << 20;
  struct Case {
    const char* fault;
    const char* says;
  };
  std::vector<Case> cases = {{"crash", "crashed (signal 11"}, {"abort", "crashed (signal 6"},
                             {"hang", "did not finish within 1.5 s"}, {"spin", "CPU time"},
                             {"garbage", "not a model"}};
  if (sandbox_limits_memory()) cases.push_back({"alloc", "memory budget (256 MiB)"});
  // Under AddressSanitizer (the build where memory limits are off) the sanitizer catches the
  // child's SIGSEGV itself and exits with a status instead of dying by the signal.
  else cases[0].says = "stopped without an answer";
  for (const Case& c : cases) {
    ScopedEnv env("LEMAN_IMPORT_FAULT", c.fault);
    // A spinning child must meet its CPU limit first even on a loaded machine, where 1 s of CPU
    // may take longer than the 1.5 s wall limit the hang meets.
    SandboxLimits l = lim;
    if (std::string(c.fault) == "spin") l.wall_seconds = 8;
    const auto t0 = std::chrono::steady_clock::now();
    const std::string e = error_of([&] { read_model(file, l); });
    EXPECT_EQ(e.rfind(file + ": ", 0), 0u) << c.fault << ": " << e;
    EXPECT_NE(e.find(c.says), std::string::npos) << c.fault << ": " << e;
    EXPECT_LT(seconds_since(t0), 10.0) << c.fault;  // stopped by the limits, not by ctest
  }
  EXPECT_EQ(read_model(file, lim).meshes.size(), 1u);  // and the same file reads fine
}

// Damaged real files: whatever assimp does with them, an error naming the file.
TEST(Sandbox, DamagedFilesAreCleanErrors) {
  const std::string dir = "/tmp/leman_import_damaged";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  int crashed = 0;
  for (const char* f : {"PLY/Wuson.ply", "X/BCN_Epileptic.X", "Collada/duck.dae", "FBX/huesitos.fbx"})
    for (double frac : {0.2, 0.6}) {
      const std::string bytes = read_file(kModels + f);
      const std::string path = dir + "/" + std::to_string(int(frac * 100)) + "_" + std::filesystem::path(f).filename().string();
      write_file_atomic(path, bytes.substr(0, size_t(double(bytes.size()) * frac)));
      const std::string e = error_of([&] { import_model(path, {}); });
      EXPECT_EQ(e.rfind(path + ": ", 0), 0u) << e;
      crashed += e.find("crashed") != std::string::npos;
    }
  EXPECT_GE(crashed, 1) << "the 20 % Wuson.ply crashes assimp: the sandbox must have caught it";
  EXPECT_NE(error_of([&] { read_model(dir); }).find("is a folder, not a regular file"), std::string::npos);
  EXPECT_NE(error_of([&] { read_model(dir + "/none.fbx"); }).find("none.fbx: cannot open for reading"), std::string::npos);
}

namespace {

struct Expected {
  const char* file;
  double size;       // m, the largest extent Blender's importer gives (see each case)
  double duration;   // s, of the file's first animation
};

// One import-model of a test character, the checks every character passes, and a bake of its
// first `frames` frames with its own animation; returns the import and the last baked skin.
ImportedModel import_and_bake(const Expected& x, int frames, Positions* last = nullptr) {
  ImportedModel im = import_model(kModels + x.file, {});
  const Scene& s = im.scene;
  EXPECT_NEAR(im.size, x.size, 0.05 * x.size) << x.file;
  EXPECT_NEAR(s.animation.duration(), x.duration, 0.05) << x.file;
  EXPECT_GE(s.animation.keys.size(), 10u);
  // The skin lies on the file's mesh: mean within fat + one skin edge.
  EXPECT_LE(im.fit.mean, s.fat.thickness + s.skin.edge_length) << x.file;
  EXPECT_LE(im.fit.max, 4 * s.skin.edge_length) << x.file;
  EXPECT_GE(s.muscles.size(), 5u) << x.file;
  EXPECT_TRUE(s.skin_layers);
  if (!s.skin_layers) return im;
  EXPECT_FALSE(mesh::closed_manifold_problem(s.skin_layers->mesh.vertices, s.skin_layers->mesh.triangles));
  // ... and nowhere through itself (exact test over every triangle pair).
  EXPECT_EQ(mesh::find_self_intersections(s.skin_layers->mesh.vertices, s.skin_layers->mesh.triangles).count(), 0u)
      << x.file << ": " << im.skin_how;
  // The animation moves the figure.
  const Pose mid = evaluate(s.skeleton, s.animation, 0.5 * s.animation.duration());
  EXPECT_GT((mid.dofs - s.skeleton.rest_pose().dofs).cwiseAbs().maxCoeff(), 5.0) << x.file;
  // A bake from the start of it: no skin in a muscle past half a voxel.
  const Rig rig = build_rig(s);
  BakeOptions bo;
  bo.frames = frames;
  bo.on_frame = [&](int, double, const Positions& p) {
    if (last) *last = p;
  };
  const BakeResult r = bake(s, rig, bo);
  EXPECT_EQ(r.frames.size(), size_t(frames));
  for (const FrameStats& f : r.frames) {
    EXPECT_TRUE(f.finite) << x.file;
    EXPECT_LE(f.max_penetration, 0.5 * s.implicit.voxel_size) << x.file << " t " << f.time;
  }
  return im;
}

}  // namespace

// huesitos.fbx: UnitScaleFactor 1 (1 cm per unit) and its nodes scaled 100 (Blender's export):
// 5.36 m across x, 5.44 m up (y) in metres, which is what Blender's importer shows (it applies
// the same UnitScaleFactor / 100 and the object's scale).
TEST(ImportModel, HuesitosAtBlendersSizeWithItsAnimation) {
  const ImportedModel im = import_and_bake({"FBX/huesitos.fbx", 5.44, 1.56}, 4);
  EXPECT_DOUBLE_EQ(im.scale, 0.01);
  EXPECT_NEAR(im.height, 5.44, 0.05);
  EXPECT_EQ(im.scene.animation.keys.size(), 40u);  // 40 frames at 25 per second
}

// animation_with_skeleton.fbx: a bar 7 121 units long at 1 cm per unit: 71.2 m, as in Blender;
// the size warning names the --scale that makes it 1.7 m.
TEST(ImportModel, AnimationWithSkeletonAtItsUnitsAndWarned) {
  const ImportedModel im = import_and_bake({"FBX/animation_with_skeleton.fbx", 71.2, 0.833}, 4);
  ASSERT_FALSE(im.warnings.empty());
  EXPECT_NE(im.warnings.back().find("--scale 0.0002387 would make it 1.7 m"), std::string::npos) << im.warnings.back();
  ModelImport scaled;
  scaled.scale = 0.01 * 1.7 / 71.21;
  scaled.muscles = false;
  EXPECT_NEAR(import_model(kModels + "FBX/animation_with_skeleton.fbx", scaled).size, 1.7, 0.01);
}

// BCN_Epileptic.X: three open meshes (holes, separate parts) in metres (X files carry no unit;
// the figure's vertices span y -1.024..0.790). Placed by the bind pose, the mesh lies about 4 cm
// from its bones (median); by its nodes' transforms it would be 10-40 cm off.
TEST(ImportModel, BcnEpilepticWrappedOnItsBones) {
  Positions last;
  const ImportedModel im = import_and_bake({"X/BCN_Epileptic.X", 1.814, 3.3}, 20, &last);
  EXPECT_TRUE(im.source_problem.has_value());
  EXPECT_NE(im.skin_how.find("alpha wrap"), std::string::npos);
  EXPECT_NEAR(im.bone_distance, 0.042, 0.01);
  EXPECT_EQ(im.scale_source, "none in the file: metres assumed");
  EXPECT_GE(im.spanning_muscles, 1);
  // At 0.8 s the left arm is raised from the hip its thumb rested on: the skin there follows
  // the arm or the hip, and no edge is drawn out between them (a fused wrap gave 12x).
  ASSERT_TRUE(im.scene.skin_layers);
  const mesh::TriMesh& rest = im.scene.skin_layers->mesh;
  ASSERT_EQ(last.rows(), rest.vertices.rows());
  double stretch = 0;
  for (const auto& [a, b] : mesh::unique_edges(rest.triangles))
    stretch = std::max(stretch, (last.row(a) - last.row(b)).norm() / (rest.vertices.row(a) - rest.vertices.row(b)).norm());
  EXPECT_LT(stretch, 6.0);
}

TEST(ImportModel, OptionsAndRefusals) {
  ModelImport none;
  none.muscles = false;
  none.animation = "1";
  EXPECT_NE(error_of([&] { import_model(kModels + "FBX/huesitos.fbx", none); }).find("no such animation"), std::string::npos);
  none.animation = "Armature|Action";
  const ImportedModel im = import_model(kModels + "FBX/huesitos.fbx", none);
  EXPECT_TRUE(im.scene.muscles.empty());
  EXPECT_EQ(im.animation, 0);
  ModelImport bad;
  bad.scale = -1;
  EXPECT_THROW(import_model(kModels + "FBX/huesitos.fbx", bad), Error);
  // A mesh with a non-finite vertex never reaches a scene.
  const std::string path = "/tmp/leman_import_inf.obj";
  write_file_atomic(path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1e999 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n");
  EXPECT_NE(error_of([&] { import_model(path, {}); }).find(path + ": the file holds a non-finite number"), std::string::npos);
  EXPECT_EQ(size_warning(1.8, 1), "");
  EXPECT_NE(size_warning(536, 1).find("--scale 0.003172"), std::string::npos);
}
