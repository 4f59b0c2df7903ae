#include "formats/import_model.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <assimp/Importer.hpp>
#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <unordered_map>

#include "core/error.h"

namespace leman::model {
namespace {

Aff3 to_aff(const aiMatrix4x4& m) {
  Aff3 a = Aff3::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) a.matrix()(r, c) = m[r][c];
  return a;
}

}  // namespace

ImportedModel import_model(const std::string& path, const ModelImport& opt) {
  check(opt.scale > 0 && std::isfinite(opt.scale), "import-model: --scale must be positive");
  Assimp::Importer importer;
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_LINE | aiPrimitiveType_POINT);
  const aiScene* sc = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                                                  aiProcess_SortByPType | aiProcess_ValidateDataStructure);
  if (!sc || !sc->mRootNode) throw Error(path + ": " + importer.GetErrorString());
  ImportedModel out;
  // Bones: the nodes named by the meshes' bones.
  std::set<std::string> bones;
  for (unsigned m = 0; m < sc->mNumMeshes; ++m)
    for (unsigned b = 0; b < sc->mMeshes[m]->mNumBones; ++b) bones.insert(sc->mMeshes[m]->mBones[b]->mName.C_Str());
  // Nodes on the way to a bone are joints too (their transforms move the bones).
  std::set<const aiNode*> joint_nodes;
  std::function<bool(const aiNode*)> mark = [&](const aiNode* n) {
    bool any = bones.count(n->mName.C_Str()) > 0;
    for (unsigned c = 0; c < n->mNumChildren; ++c) any = mark(n->mChildren[c]) || any;
    if (any && n != sc->mRootNode) joint_nodes.insert(n);
    return any;
  };
  mark(sc->mRootNode);
  Skeleton& sk = out.scene.skeleton;
  Joint root;
  root.name = "root";
  root.translate = true;
  sk.joints.push_back(root);
  std::map<const aiNode*, Aff3> global;
  std::set<std::string> names = {"root"};
  std::vector<Iso3> joint_world = {Iso3::Identity()};  // rigid world frame of each joint (m)
  auto nearest_rotation = [](const Eigen::Matrix3d& m) {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat3 r = svd.matrixU() * svd.matrixV().transpose();
    if (r.determinant() < 0) r = -r;
    return r;
  };
  std::function<void(const aiNode*, const Aff3&, int)> walk = [&](const aiNode* n, const Aff3& parent_world, int parent_joint) {
    const Aff3 world = parent_world * to_aff(n->mTransformation);
    global[n] = world;
    int me = parent_joint;
    if (joint_nodes.count(n)) {
      const Eigen::Matrix3d lin = world.linear();
      const Vec3 scale(lin.col(0).norm(), lin.col(1).norm(), lin.col(2).norm());
      if ((scale - scale.mean() * Vec3::Ones()).cwiseAbs().maxCoeff() > 1e-3 * scale.mean())
        out.warnings.push_back(std::string("node '") + n->mName.C_Str() + "' is scaled unevenly; the joint keeps its rotation only");
      Iso3 frame = Iso3::Identity();
      frame.linear() = nearest_rotation(lin);
      frame.translation() = world.translation() * opt.scale;
      const Iso3& pf = joint_world[size_t(parent_joint)];
      Joint j;
      j.name = n->mName.C_Str();
      if (j.name.empty() || names.count(j.name)) j.name = "joint_" + std::to_string(sk.joints.size());
      names.insert(j.name);
      j.parent = parent_joint;
      j.offset = pf.linear().transpose() * (frame.translation() - pf.translation());
      const Mat3 rest = pf.linear().transpose() * frame.linear();
      j.rest_rotation = rest.eulerAngles(0, 1, 2) * (180.0 / M_PI);
      for (char a : {'x', 'y', 'z'}) j.dofs.push_back({a, -180.0, 180.0});
      sk.joints.push_back(j);
      joint_world.push_back(frame);
      me = int(sk.joints.size()) - 1;
    }
    for (unsigned c = 0; c < n->mNumChildren; ++c) walk(n->mChildren[c], world, me);
  };
  walk(sc->mRootNode, Aff3::Identity(), 0);
  // Skin: every triangle mesh in its node's bind-pose placement, welded by position.
  std::vector<Vec3> verts;
  std::vector<Eigen::RowVector3i> tris;
  std::unordered_map<std::string, int> weld;
  std::function<void(const aiNode*)> meshes = [&](const aiNode* n) {
    const Aff3& world = global[n];
    for (unsigned k = 0; k < n->mNumMeshes; ++k) {
      const aiMesh* m = sc->mMeshes[n->mMeshes[k]];
      if (!(m->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
      std::vector<int> id(m->mNumVertices);
      for (unsigned v = 0; v < m->mNumVertices; ++v) {
        const Vec3 p = world * Vec3(m->mVertices[v].x, m->mVertices[v].y, m->mVertices[v].z) * opt.scale;
        char key[96];
        std::snprintf(key, sizeof key, "%.7g %.7g %.7g", p.x(), p.y(), p.z());
        auto [it, fresh] = weld.emplace(key, int(verts.size()));
        if (fresh) verts.push_back(p);
        id[v] = it->second;
      }
      for (unsigned f = 0; f < m->mNumFaces; ++f) {
        const aiFace& face = m->mFaces[f];
        if (face.mNumIndices != 3) continue;
        const int a = id[face.mIndices[0]], b = id[face.mIndices[1]], c = id[face.mIndices[2]];
        if (a != b && b != c && a != c) tris.emplace_back(a, b, c);
      }
    }
    for (unsigned c = 0; c < n->mNumChildren; ++c) meshes(n->mChildren[c]);
  };
  meshes(sc->mRootNode);
  if (tris.empty()) throw Error(path + ": the file holds no triangle meshes");
  out.skin.vertices.resize(long(verts.size()), 3);
  for (size_t i = 0; i < verts.size(); ++i) out.skin.vertices.row(long(i)) = verts[i].transpose();
  out.skin.triangles.resize(long(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) out.skin.triangles.row(long(i)) = tris[i];
  out.skin_problem = mesh::closed_manifold_problem(out.skin.vertices, out.skin.triangles);
  if (bones.empty()) out.warnings.push_back("the file has no bones: the skeleton is a single root joint");
  // Sizes in proportion to the figure, like a BVH import.
  Box3 box;
  for (const auto& v : verts) box.extend(v);
  const double size = std::max((box.max - box.min).maxCoeff(), 1e-3);
  out.scene.implicit.voxel_size = std::clamp(size / 200.0, 1e-4, 0.05);
  out.scene.skin.edge_length = std::clamp(size / 90.0, 2e-4, 0.1);
  out.scene.fat.thickness = std::clamp(size / 300.0, 1e-4, 0.05);
  out.scene.pose = sk.rest_pose();
  sk.validate();
  return out;
}

}  // namespace leman::model
