// `leman info`: what a scene holds.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "app/args.h"
#include "app/subcommands.h"
#include "core/files.h"
#include "document/rig_build.h"
#include "document/scene_io.h"
#include "implicit/superquadric.h"

namespace leman::app {
namespace {

// The default sample character, its folder and the other samples named on stderr (stdout may
// be --json).
std::string sample_character() {
  const std::string dir = join_path(data_dir(), "characters");
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec))
    if (e.path().extension() == ".json") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  std::fprintf(stderr, "leman info: no SCENE given: the sample character %s (samples in %s: %s)\n",
               join_path(dir, "arm.json").c_str(), dir.c_str(),
               list.empty() ? "none" : list.c_str());
  return join_path(dir, "arm.json");
}

}  // namespace

int cmd_info(int argc, char** argv) {
  const Args a = parse(argc, argv, 2, {}, {"json", "help"});
  if (a.has("help")) {
    std::cout << "leman info [SCENE] [--json]\n  Loads the scene, builds its muscles and skin and "
                 "prints what it holds.\n"
                 "  Without SCENE: the sample character arm.json, from the folder of samples that\n"
                 "  came with leman (share/leman/characters when installed), which it names.\n"
                 "leman info MODEL\n  For a model file import-model reads (FBX, COLLADA, glTF, X, "
                 "...; any\n"
                 "  file not ending in .json): its meshes, units and animations.\n";
    return 0;
  }
  if (a.pos.size() > 1) throw Usage("info takes one SCENE file (or none: the sample character)");
  const std::string path = a.pos.empty() ? sample_character() : a.pos[0];
  if (!(path.size() >= 5 && path.compare(path.size() - 5, 5, ".json") == 0) && !a.has("json"))
    return info_model_file(path);
  const model::Scene s = model::load_scene(path);
  const model::Rig rig = model::build_rig(s);
  warn_about_skin(rig);
  nlohmann::ordered_json o;
  o["name"] = s.name;
  nlohmann::ordered_json joints = nlohmann::ordered_json::array();
  for (const auto& j : s.skeleton.joints) {
    std::string axes;
    for (const auto& d : j.dofs) axes += d.axis;
    joints.push_back({{"name", j.name},
                      {"parent", j.parent < 0 ? "" : s.skeleton.joints[size_t(j.parent)].name},
                      {"dofs", axes}});
  }
  o["joints"] = joints;
  nlohmann::ordered_json muscles = nlohmann::ordered_json::array();
  for (size_t i = 0; i < s.muscles.size(); ++i)
    muscles.push_back(
        {{"name", s.muscles[i].name},
         {"kind", s.muscles[i].kind == model::MuscleKind::blobby ? "blobby" : "superquadric"},
         {"link", s.muscles[i].link},
         {"spans_to", s.muscles[i].span ? s.muscles[i].span->insertion_link : ""},
         {"sculpted", bool(s.muscles[i].sculpted)},
         {"volume", rig.muscle_sets[i].volume()},
         {"analytic_volume",
          s.muscles[i].kind == model::MuscleKind::superquadric && !s.muscles[i].sculpted
              ? nlohmann::ordered_json(implicit::volume(s.muscles[i].shape))
              : nlohmann::ordered_json(nullptr)}});
  o["muscles"] = muscles;
  o["skin"] = {{"source", s.skin.source},
               {"vertices", rig.skin.mesh.vertices.rows()},
               {"triangles", rig.skin.mesh.triangles.rows()},
               {"pinned", rig.skin.pinned_count()},
               {"area", mesh::surface_area(rig.skin.mesh.vertices, rig.skin.mesh.triangles)}};
  o["animation"] = {{"keys", s.animation.keys.size()}, {"duration", s.animation.duration()}};
  o["voxel_size"] = s.implicit.voxel_size;
  if (a.has("json")) {
    std::cout << o.dump(2) << "\n";
    return 0;
  }
  std::printf("scene      %s\n", s.name.c_str());
  std::printf("joints     %zu (%d DOFs)\n", s.skeleton.joints.size(), s.skeleton.dof_count());
  for (const auto& j : joints)
    std::printf("  %-14s parent %-12s dofs %s\n", j["name"].get<std::string>().c_str(),
                j["parent"].get<std::string>().c_str(), j["dofs"].get<std::string>().c_str());
  std::printf("muscles    %zu (voxel %.4g m)\n", s.muscles.size(), s.implicit.voxel_size);
  for (const auto& m : muscles) {
    std::printf("  %-18s %-12s on %-10s volume %8.2f cm^3", m["name"].get<std::string>().c_str(),
                m["kind"].get<std::string>().c_str(), m["link"].get<std::string>().c_str(),
                m["volume"].get<double>() * 1e6);
    if (!m["analytic_volume"].is_null())
      std::printf(" (closed form %.2f)", m["analytic_volume"].get<double>() * 1e6);
    if (m["sculpted"].get<bool>()) std::printf(" sculpted");
    if (!m["spans_to"].get<std::string>().empty())
      std::printf(" spans to %s", m["spans_to"].get<std::string>().c_str());
    std::printf("\n");
  }
  std::printf("skin       %ld vertices, %ld triangles, %d pinned (%s)\n",
              long(rig.skin.mesh.vertices.rows()), long(rig.skin.mesh.triangles.rows()),
              rig.skin.pinned_count(), s.skin.source.c_str());
  std::printf("animation  %zu keys, %.3g s\n", s.animation.keys.size(), s.animation.duration());
  return 0;
}

}  // namespace leman::app
