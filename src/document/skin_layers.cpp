#include "document/skin_layers.h"

#include <cmath>

#include "core/error.h"
#include "core/numbers.h"

namespace leman::model {
namespace {

constexpr long kMaxVertices = 5'000'000;
const char* const kJointComment = "leman-joint ";

}  // namespace

void check_skin_layers(const SkinRest& s, const Skeleton& skeleton, const std::string& name) {
  const long n = s.mesh.vertices.rows();
  check(n > 0, name + ": the skin has no vertices");
  check(s.area.size() == n && s.fat.size() == n && s.tissue_stiffness.size() == n &&
            s.tissue_damping.size() == n && s.anchor_link.size() == n && s.anchor_local.rows() == n &&
            s.pin_link.size() == n && s.pin_local.rows() == n,
        name + ": the skin layers do not have one value per vertex");
  const long joints = long(skeleton.joints.size());
  for (long i = 0; i < n; ++i) {
    if (s.anchor_link[i] < 0 || s.anchor_link[i] >= joints)
      throw Error(name + ": vertex " + std::to_string(i) + ": anchor joint " +
                  std::to_string(s.anchor_link[i]) + " does not exist");
    if (s.pin_link[i] < -1 || s.pin_link[i] >= joints)
      throw Error(name + ": vertex " + std::to_string(i) + ": pin joint " +
                  std::to_string(s.pin_link[i]) + " does not exist");
  }
}

mesh::PlyMesh skin_layers_ply(const SkinRest& s, const Skeleton& skeleton) {
  check_skin_layers(s, skeleton, "skin layers");
  mesh::PlyMesh p;
  p.mesh = s.mesh;
  p.comments.push_back("LEMAN skin layers: rest pose (m), fat (m), tissue per area, anchors and pins in joint frames");
  for (size_t j = 0; j < skeleton.joints.size(); ++j)
    p.comments.push_back(kJointComment + std::to_string(j) + " " + skeleton.joints[j].name);
  p.properties["fat"] = s.fat;
  p.properties["tissue_stiffness"] = s.tissue_stiffness;
  p.properties["tissue_damping"] = s.tissue_damping;
  p.properties["anchor_link"] = s.anchor_link.cast<double>();
  p.properties["pin_link"] = s.pin_link.cast<double>();
  const char* axes[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    p.properties[std::string("anchor_") + axes[k]] = s.anchor_local.col(k);
    p.properties[std::string("pin_") + axes[k]] = s.pin_local.col(k);
  }
  return p;
}

SkinRest skin_layers_from_ply(const mesh::PlyMesh& ply, const Skeleton& skeleton, const std::string& name) {
  const long n = ply.mesh.vertices.rows();
  check(n <= kMaxVertices, name + ": " + std::to_string(n) + " vertices is more than the limit of " +
                               std::to_string(kMaxVertices));
  // The file's joint numbering, mapped onto the skeleton by name.
  std::vector<int> joint_map;
  for (const auto& c : ply.comments) {
    if (c.rfind(kJointComment, 0) != 0) continue;
    const std::string rest = c.substr(std::string(kJointComment).size());
    const auto space = rest.find(' ');
    int64_t idx = -1;
    if (space == std::string::npos || !parse_integer(rest.substr(0, space), 0, int64_t(kMaxJoints), idx)) idx = -1;
    if (idx != int64_t(joint_map.size()))
      throw Error(name + ": header comment '" + excerpt(c) + "': expected joint number " +
                  std::to_string(joint_map.size()));
    const std::string joint = rest.substr(space + 1);
    const int j = skeleton.find(joint);
    if (j < 0)
      throw Error(name + ": the skin layers refer to joint '" + excerpt(joint) + "', which the skeleton does not have");
    joint_map.push_back(j);
  }
  if (joint_map.empty()) throw Error(name + ": no 'leman-joint' header comments: this PLY holds no skin layers");
  auto prop = [&](const std::string& key) -> const VecX& {
    auto it = ply.properties.find(key);
    if (it == ply.properties.end()) throw Error(name + ": vertex property '" + key + "' is missing");
    for (long i = 0; i < n; ++i)
      if (!std::isfinite(it->second[i]))
        throw Error(name + ": vertex " + std::to_string(i) + ": property '" + key + "' is not finite");
    return it->second;
  };
  auto link = [&](const VecX& values, const std::string& key, long i, bool allow_none) {
    const double v = values[i];
    if (allow_none && v == -1) return -1;
    if (v != std::floor(v) || v < 0 || v >= double(joint_map.size()))
      throw Error(name + ": vertex " + std::to_string(i) + ": " + key + " " + std::to_string(v) +
                  " is not a joint number of the header");
    return joint_map[size_t(v)];
  };
  SkinRest s;
  s.mesh = ply.mesh;
  if (auto problem = mesh::closed_manifold_problem(s.mesh.vertices, s.mesh.triangles))
    throw Error(name + ": the skin must be a closed manifold: " + *problem);
  s.area = mesh::vertex_areas(s.mesh.vertices, s.mesh.triangles);
  s.fat = prop("fat");
  s.tissue_stiffness = prop("tissue_stiffness");
  s.tissue_damping = prop("tissue_damping");
  // The same ranges as the scene's own settings: values past them only make the solve fail.
  for (long i = 0; i < n; ++i) {
    if (s.fat[i] < 0 || s.fat[i] > 1) throw Error(name + ": vertex " + std::to_string(i) + ": fat must be within [0, 1] m");
    if (s.tissue_stiffness[i] < 0 || s.tissue_stiffness[i] > 1e9 || s.tissue_damping[i] < 0 || s.tissue_damping[i] > 1e7)
      throw Error(name + ": vertex " + std::to_string(i) +
                  ": tissue stiffness must be within [0, 1e9] and damping within [0, 1e7]");
  }
  s.anchor_link.resize(n);
  s.pin_link.resize(n);
  s.anchor_local.resize(n, 3);
  s.pin_local.resize(n, 3);
  const char* axes[] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k) {
    s.anchor_local.col(k) = prop(std::string("anchor_") + axes[k]);
    s.pin_local.col(k) = prop(std::string("pin_") + axes[k]);
  }
  for (long i = 0; i < n; ++i)
    if (s.anchor_local.row(i).cwiseAbs().maxCoeff() > 1e9 || s.pin_local.row(i).cwiseAbs().maxCoeff() > 1e9)
      throw Error(name + ": vertex " + std::to_string(i) + ": its anchor or pin lies more than 1e9 m from its joint");
  const VecX& anchor_links = prop("anchor_link");
  const VecX& pin_links = prop("pin_link");
  for (long i = 0; i < n; ++i) {
    s.anchor_link[i] = link(anchor_links, "anchor_link", i, false);
    s.pin_link[i] = link(pin_links, "pin_link", i, true);
  }
  return s;
}

void write_skin_layers(const std::string& path, const SkinRest& layers, const Skeleton& skeleton) {
  mesh::write_ply(path, skin_layers_ply(layers, skeleton));
}

SkinRest read_skin_layers(const std::string& path, const Skeleton& skeleton) {
  return skin_layers_from_ply(mesh::read_ply(path), skeleton, path);
}

}  // namespace leman::model
