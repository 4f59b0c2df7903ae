// `leman import-model` and `leman import-bvh`: characters and motion made elsewhere.
#include <cstdio>
#include <iostream>

#include "app/args.h"
#include "app/subcommands.h"
#include "core/files.h"
#include "document/scene_io.h"
#include "formats/bvh.h"
#include "formats/import_model.h"
#include "mesh/ply_io.h"

namespace leman::app {

int cmd_import_model(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"new", "scale"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman import-model FILE --new OUT [--scale S]\n"
                 "  Creates the scene OUT from a character made elsewhere (FBX, COLLADA, glTF, OBJ,\n"
                 "  PLY, ... read by assimp): the nodes that deform its mesh (its bones) and their\n"
                 "  ancestors become the skeleton, with bind-pose offsets and rest rotations and\n"
                 "  three rotation DOFs each; the meshes, welded, become the skin, written beside\n"
                 "  OUT as <stem>.skin.ply. A skin that is a closed manifold is bound as it is\n"
                 "  (skin.source \"mesh\"); otherwise the reason is printed and the scene generates\n"
                 "  its skin from the muscles you add. S converts file units to metres (default 1).\n";
    return 0;
  }
  if (a.pos.size() != 1) throw Usage("import-model takes exactly one model file");
  model::ModelImport opt;
  if (a.has("scale")) opt.scale = parse_number(a.get("scale"), "--scale");
  if (opt.scale <= 0) throw Usage("--scale must be positive");
  const std::string out = output_path(a, "new", {a.pos[0]});
  model::ImportedModel im = model::import_model(a.pos[0], opt);
  for (const auto& w : im.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
  std::string stem = out.substr(out.find_last_of('/') == std::string::npos ? 0 : out.find_last_of('/') + 1);
  if (stem.size() > 5 && stem.substr(stem.size() - 5) == ".json") stem.resize(stem.size() - 5);
  im.scene.name = stem;
  const std::string skin_file = stem + ".skin.ply";
  mesh::PlyMesh ply;
  ply.mesh = im.skin;
  ply.comments.push_back("skin imported from " + a.pos[0]);
  mesh::write_ply(join_path(parent_dir(out), skin_file), ply);
  if (!im.skin_problem) {
    im.scene.skin.source = "mesh";
    im.scene.skin.mesh = skin_file;
  } else {
    std::fprintf(stderr,
                 "leman: warning: the imported mesh is not a closed manifold (%s): it is kept in %s for "
                 "reference, and the scene will generate its skin from the muscles you add\n",
                 im.skin_problem->c_str(), skin_file.c_str());
  }
  model::save_scene(out, model::parse_scene(model::scene_to_json(im.scene), "import-model", parent_dir(out), false));
  std::fprintf(stderr, "imported %zu joints and a %ld-vertex mesh into %s\n", im.scene.skeleton.joints.size(),
               long(im.skin.vertices.rows()), out.c_str());
  return 0;
}

int cmd_import_bvh(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {"new", "scale", "every", "scene", "map", "out"}, {"help"});
  if (a.has("help")) {
    std::cout << "leman import-bvh BVH --new OUT [--scale S] [--every N]\n"
                 "leman import-bvh BVH --scene SCENE --map MAP --out OUT\n"
                 "  Creates the scene OUT from a BVH file: its hierarchy as the skeleton (rotation\n"
                 "  channels become DOFs in the file's order, the root's position channels its\n"
                 "  translation), one key posture every N frames (default 4), and an ellipsoid\n"
                 "  muscle on every bone so a skin can be generated. S converts file units to\n"
                 "  metres (default 1; CMU conversions: 0.056, centimetre files: 0.01).\n"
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
    model::save_scene(out, s);
    std::fprintf(stderr, "retargeted %d frames onto %zu mapped joints (%zu key postures, %.2f s) into %s\n",
                 bvh.frames, map.joints.size(), s.animation.keys.size(), s.animation.duration(), out.c_str());
    return 0;
  }
  model::BvhImport opt;
  if (a.has("scale")) opt.scale = parse_number(a.get("scale"), "--scale");
  if (opt.scale <= 0) throw Usage("--scale must be positive");
  if (a.has("every")) opt.every = parse_int(a.get("every"), "--every", 1, 100000);
  const std::string out = output_path(a, "new", {a.pos[0]});
  const model::Bvh bvh = model::read_bvh(a.pos[0]);
  for (const auto& w : bvh.warnings) std::fprintf(stderr, "leman: warning: %s\n", w.c_str());
  std::string name = out.substr(out.find_last_of('/') == std::string::npos ? 0 : out.find_last_of('/') + 1);
  if (name.size() > 5 && name.substr(name.size() - 5) == ".json") name.resize(name.size() - 5);
  const model::Scene s = model::scene_from_bvh(bvh, opt, name);
  model::save_scene(out, s);
  std::fprintf(stderr, "imported %zu joints, %d frames at %.4g s (%zu key postures, %.2f s) into %s\n",
               s.skeleton.joints.size(), bvh.frames, bvh.frame_time, s.animation.keys.size(),
               s.animation.duration(), out.c_str());
  return 0;
}

}  // namespace leman::app
