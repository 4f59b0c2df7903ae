// `leman import-model` and `leman import-bvh`: characters and motion made elsewhere.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "app/args.h"
#include "app/subcommands.h"
#include "core/files.h"
#include "document/scene_io.h"
#include "formats/bvh.h"
#include "formats/import_model.h"
#include "mesh/ply_io.h"

namespace leman::app {

namespace {

// The scene name from OUT: its file name without ".json".
std::string scene_stem(const std::string& out) {
  std::string stem = out.substr(out.find_last_of('/') == std::string::npos ? 0 : out.find_last_of('/') + 1);
  if (stem.size() > 5 && stem.substr(stem.size() - 5) == ".json") stem.resize(stem.size() - 5);
  return stem;
}

// OUT's folder, made when it does not exist yet.
void make_parent_folder(const std::string& out) {
  const std::string dir = parent_dir(out);
  if (dir.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw Error(out + ": cannot create the folder " + dir + " (" + ec.message() + ")");
}

void print_animations(const std::vector<model::ModelAnimationInfo>& list, int chosen, FILE* to = stderr) {
  if (list.empty()) {
    std::fprintf(to, "animations none in the file\n");
    return;
  }
  std::fprintf(to, "animations %zu in the file (--animation NAME|INDEX picks one):\n", list.size());
  for (size_t i = 0; i < list.size(); ++i)
    std::fprintf(to, "  %zu '%s' %.3g s, %d channels, up to %d keys%s\n", i, list[i].name.c_str(),
                 list[i].seconds, list[i].channels, list[i].keys, int(i) == chosen ? "  <- keyed" : "");
}

void print_import(const model::ImportedModel& im) {
  const model::Scene& s = im.scene;
  std::fprintf(stderr, "units      %.6g m per file unit (%s)\n", im.scale, im.scale_source.c_str());
  std::fprintf(stderr, "height     %.4g m (y extent); largest extent %.4g m\n", im.height, im.size);
  if (im.scene.skeleton.joints.size() > 1)
    std::fprintf(stderr, "bind pose  %s; the mesh lies %.3g m from its bones (median)\n", im.placement.c_str(),
                 im.bone_distance);
  else
    std::fprintf(stderr, "bind pose  %s\n", im.placement.c_str());
  std::fprintf(stderr, "skeleton   %zu joints (%d DOFs)\n", s.skeleton.joints.size(), s.skeleton.dof_count());
  print_animations(im.animations, im.animation);
  if (im.animation >= 0)
    std::fprintf(stderr, "keys       %zu key postures over %.3g s\n", s.animation.keys.size(), s.animation.duration());
  std::fprintf(stderr, "mesh       %ld vertices, %ld triangles%s%s\n", long(im.source.vertices.rows()),
               long(im.source.triangles.rows()), im.source_problem ? ", not a closed manifold: " : ", a closed manifold",
               im.source_problem ? im.source_problem->c_str() : "");
  std::fprintf(stderr, "skin       %ld vertices, edge %.3g m: %s\n", long(s.skin_layers->mesh.vertices.rows()),
               s.skin.edge_length, im.skin_how.c_str());
  std::fprintf(stderr, "muscles    %zu (%d on one link, %d spanning a joint; %d joints too small for one)\n",
               s.muscles.size(), im.rigid_muscles, im.spanning_muscles, im.skipped_joints);
  std::fprintf(stderr, "fit        skin to the file's mesh at rest: mean %.3g m, largest %.3g m (fat %.3g m)\n",
               im.fit.mean, im.fit.max, s.fat.thickness);
  std::fprintf(stderr, "time       read %.0f ms (sandboxed), skin %.0f ms, muscles %.0f ms\n", im.read_ms,
               im.skin_ms, im.muscle_ms);
}

}  // namespace

int info_model_file(const std::string& path) {
  const model::ModelFile f = model::read_model(path);
  long vertices = 0, triangles = 0;
  size_t bones = 0;
  for (const model::ModelMesh& m : f.meshes) {
    vertices += long(m.vertices.rows());
    triangles += long(m.triangles.rows());
    bones += m.bones.size();
  }
  std::printf("model      %s (for import-model)\n", path.c_str());
  std::printf("nodes      %zu; %zu meshes, %ld vertices, %ld triangles, %zu bones\n", f.nodes.size(),
              f.meshes.size(), vertices, triangles, bones);
  if (f.unit_scale > 0)
    std::printf("units      %.6g m per file unit (%s)\n", f.unit_scale, f.unit_source.c_str());
  else
    std::printf("units      none in the file (import-model assumes metres)\n");
  print_animations(model::model_animations(f), -1, stdout);
  return 0;
}

int cmd_import_model(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"new", "scale", "animation", "muscles", "time-limit", "wrap-alpha"},
                       {"help", "keep-mesh", "list"});
  if (a.has("help")) {
    std::cout << "leman import-model FILE --new OUT [--scale S|auto] [--animation NAME|INDEX]\n"
                 "                   [--muscles auto|none] [--keep-mesh] [--time-limit SECONDS]\n"
                 "leman import-model FILE --list\n"
                 "  Creates the scene OUT from a character made elsewhere (FBX, COLLADA, glTF, X,\n"
                 "  OBJ, PLY, ... read by assimp in a separate, limited process):\n"
                 "  - the nodes that deform its mesh (its bones) and their ancestors become the\n"
                 "    skeleton, placed by the file's bind pose (the bones' offset matrices), three\n"
                 "    rotation DOFs each;\n"
                 "  - units: S metres per file unit; auto (the default) takes the file's own unit\n"
                 "    (FBX UnitScaleFactor), else metres. The height is printed, with a warning\n"
                 "    and the --scale that gives 1.7 m when it is outside 0.05-20 m;\n"
                 "  - the file's animation (the first, or the one --animation names) becomes key\n"
                 "    postures fitted to the DOFs; --list prints the animations and exits;\n"
                 "  - the skin: the meshes, welded, are kept for reference as <stem>.source.ply;\n"
                 "    the skin is that mesh remeshed, or alpha-wrapped first when it is not one\n"
                 "    closed manifold (--keep-mesh binds a closed one as it is); it is tied to the\n"
                 "    joints the file's skin weights give, and saved with its layers as\n"
                 "    <stem>.skin.ply (skin.source \"layers\");\n"
                 "  - --muscles auto (the default) fits a superquadric per deforming bone inside\n"
                 "    the skin by the fat thickness, and a spanning muscle where weights blend\n"
                 "    across a joint; none makes no muscles. The fit is printed: how far the skin\n"
                 "    lies from the file's mesh.\n"
                 "  The reader gets SECONDS (default 120) of CPU and real time and 2 GiB of\n"
                 "  memory; a crash, a hang or an allocation storm there is an error naming FILE.\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("import-model takes exactly one model file");
  model::ModelImport opt;
  if (a.has("scale") && a.get("scale") != "auto") {
    opt.scale = parse_number(a.get("scale"), "--scale");
    if (!(opt.scale > 0)) throw Usage("--scale must be positive (or auto)");
  }
  if (a.has("time-limit")) {
    opt.limits.cpu_seconds = opt.limits.wall_seconds = parse_number(a.get("time-limit"), "--time-limit");
    if (!(opt.limits.wall_seconds > 0 && opt.limits.wall_seconds <= 86400))
      throw Usage("--time-limit must be within (0, 86400] seconds");
  }
  if (a.has("list")) {
    if (a.has("new")) throw Usage("--list does not make a scene; leave out --new");
    print_animations(model::model_animations(model::read_model(a.pos[0], opt.limits)), -1);
    return 0;
  }
  if (a.has("animation")) opt.animation = a.get("animation");
  if (a.has("muscles")) {
    const std::string m = a.get("muscles");
    if (m != "auto" && m != "none") throw Usage("--muscles takes auto or none");
    opt.muscles = m == "auto";
  }
  opt.keep_mesh = a.has("keep-mesh");
  if (a.has("wrap-alpha")) {
    opt.wrap_alpha = parse_number(a.get("wrap-alpha"), "--wrap-alpha");
    if (!(opt.wrap_alpha > 0)) throw Usage("--wrap-alpha must be a positive length in metres");
  }
  const std::string out = output_path(a, "new", {a.pos[0]});
  stop_on_signals();
  opt.progress = stderr_progress;
  model::ImportedModel im = model::import_model(a.pos[0], opt);
  for (const auto& w : im.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
  print_import(im);
  const std::string stem = scene_stem(out);
  im.scene.name = stem;
  make_parent_folder(out);
  mesh::PlyMesh ply;
  ply.mesh = im.source;
  ply.comments.push_back("the mesh of " + a.pos[0] + " at its bind pose, in metres (for reference)");
  mesh::write_ply(join_path(parent_dir(out), stem + ".source.ply"), ply);
  model::save_scene(out, im.scene);
  std::fprintf(stderr, "imported %zu joints, %zu muscles and a %ld-vertex skin into %s\n",
               im.scene.skeleton.joints.size(), im.scene.muscles.size(),
               long(im.scene.skin_layers->mesh.vertices.rows()), out.c_str());
  return 0;
}

int cmd_import_bvh(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"new", "scale", "every", "scene", "map", "out"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman import-bvh BVH --new OUT [--scale S|auto] [--every N]\n"
                 "leman import-bvh BVH --scene SCENE --map MAP --out OUT\n"
                 "  Creates the scene OUT from a BVH file: its hierarchy as the skeleton (rotation\n"
                 "  channels become DOFs in the file's order, the root's position channels its\n"
                 "  translation), one key posture every N frames (default 4), and an ellipsoid\n"
                 "  muscle on every bone so a skin can be generated. S converts file units to\n"
                 "  metres; auto (the default) tells metres, centimetres, millimetres, inches and\n"
                 "  the CMU conversions (0.056) apart by the height of the figure's hips, prints\n"
                 "  the factor chosen and warns when the figure is not 0.3-3 m tall.\n"
                 "  With --scene and --map the motion is retargeted onto SCENE's skeleton instead:\n"
                 "  MAP is {\"joints\": {\"<bvh joint>\": \"<scene joint>\", ...}, \"scale\": S,\n"
                 "  \"every\": N}; each mapped joint turns as its BVH joint does from the BVH rest\n"
                 "  pose, fitted to its own DOFs and limits; bone lengths stay the scene's; the\n"
                 "  key postures replace the scene's and OUT is written.\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("import-bvh takes exactly one BVH file");
  if (a.has("scene") || a.has("map")) {
    if (a.has("new")) throw Usage("--new and --scene do not go together");
    if (a.has("scale") || a.has("every")) throw Usage("with --scene, scale and every go in the map file");
    const model::Bvh bvh = model::read_bvh(a.pos[0]);
    for (const auto& w : bvh.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
    const model::Scene target = model::load_scene(a.get("scene"));
    const std::string map_path = a.get("map");
    const model::RetargetMap map = model::parse_retarget_map(read_file(map_path), map_path);
    const std::string out = output_path(a, "out", {a.pos[0], a.get("scene"), map_path});
    const model::Scene s = model::retarget_bvh(bvh, target, map);
    make_parent_folder(out);
    model::save_scene(out, s);
    std::fprintf(stderr, "retargeted %d frames onto %zu mapped joints (%zu key postures, %.2f s) into %s\n",
                 bvh.frames, map.joints.size(), s.animation.keys.size(), s.animation.duration(), out.c_str());
    return 0;
  }
  model::BvhImport opt;
  const bool auto_scale = !a.has("scale") || a.get("scale") == "auto";
  if (!auto_scale) {
    opt.scale = parse_number(a.get("scale"), "--scale");
    if (!(opt.scale > 0)) throw Usage("--scale must be positive (or auto)");
  }
  if (a.has("every")) opt.every = parse_int(a.get("every"), "--every", 1, 100000);
  const std::string out = output_path(a, "new", {a.pos[0]});
  const model::Bvh bvh = model::read_bvh(a.pos[0]);
  for (const auto& w : bvh.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
  if (auto_scale) {
    const model::BvhScale sc = model::auto_bvh_scale(bvh);
    opt.scale = sc.factor;
    std::fprintf(stderr, "scale auto: %s, %.4g m per unit (figure %.2f m tall, hips at %.2f m)\n",
                 sc.unit.c_str(), sc.factor, sc.figure_height, sc.hip_height);
    if (!sc.plausible)
      std::fprintf(stderr, "leman: warning: at %.4g m per unit the figure is %.2f m tall, outside 0.3-3 m: "
                   "give --scale S\n", sc.factor, sc.figure_height);
  } else {
    const model::BvhScale sc = model::auto_bvh_scale(bvh);
    const double h = sc.figure_height / sc.factor * opt.scale;
    if (h < 0.3 || h > 3.0)
      std::fprintf(stderr, "leman: warning: at --scale %.4g the figure is %.2f m tall, outside 0.3-3 m\n",
                   opt.scale, h);
  }
  const model::Scene s = model::scene_from_bvh(bvh, opt, scene_stem(out));
  make_parent_folder(out);
  model::save_scene(out, s);
  std::fprintf(stderr, "imported %zu joints, %d frames at %.4g s (%zu key postures, %.2f s) into %s\n",
               s.skeleton.joints.size(), bvh.frames, bvh.frame_time, s.animation.keys.size(),
               s.animation.duration(), out.c_str());
  return 0;
}

}  // namespace leman::app
