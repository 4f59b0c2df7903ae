#include "app/bake_folder.h"

#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/files.h"
#include "document/json_node.h"
#include "mesh/obj_io.h"

namespace leman::app {

void read_bake_meta(const std::string& dir, double& fps, long& count) {
  const std::string bj = join_path(dir, "bake.json");
  const nlohmann::json meta = model::read_json_file(bj);
  if (!meta.contains("fps") || !meta["fps"].is_number() || !meta.contains("frames") || !meta["frames"].is_array())
    throw Error(bj + ": missing fps or frames");
  fps = meta["fps"].get<double>();
  count = long(meta["frames"].size());
  if (count == 0 || !(fps > 0)) throw Error(bj + ": the bake has no frames");
}

Positions read_baked_skin(const std::string& dir, long f, const model::Rig& rig, const std::string& scene) {
  char name[32];
  std::snprintf(name, sizeof name, "skin_%04ld.obj", f);
  const mesh::TriMesh m = mesh::read_obj(join_path(dir, name));
  if (m.vertices.rows() != rig.skin.mesh.vertices.rows() || m.triangles.rows() != rig.skin.mesh.triangles.rows() ||
      m.triangles != rig.skin.mesh.triangles)
    throw Error(join_path(dir, name) + ": this bake does not belong to " + scene + " (different skin mesh)");
  return m.vertices;
}

}  // namespace leman::app
