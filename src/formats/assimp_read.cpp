#include "formats/assimp_read.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <assimp/Importer.hpp>
#include <unordered_map>

#include "core/error.h"

namespace leman::model {
namespace {

Mat4 to_mat4(const aiMatrix4x4& m) {
  Mat4 a;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) a(r, c) = m[r][c];
  return a;
}

// metres per unit from the file's metadata: FBX states centimetres per unit.
void read_units(const aiScene* sc, ModelFile& out) {
  if (!sc->mMetaData) return;
  double v = 0;
  float f = 0;
  if (sc->mMetaData->Get("UnitScaleFactor", v) || (sc->mMetaData->Get("UnitScaleFactor", f) && (v = f, true))) {
    if (v > 0) {
      out.unit_scale = v * 0.01;
      out.unit_source = "FBX UnitScaleFactor " + std::to_string(v) + " cm per unit";
    }
  }
}

// Preorder walk with an explicit stack, so parents come first and depth costs no stack.
void read_nodes(const aiScene* sc, ModelFile& out, std::unordered_map<const aiNode*, int>& index) {
  std::vector<std::pair<const aiNode*, int>> todo = {{sc->mRootNode, -1}};
  while (!todo.empty()) {
    const auto [n, parent] = todo.back();
    todo.pop_back();
    ModelNode m;
    m.name = n->mName.C_Str();
    m.parent = parent;
    m.local = to_mat4(n->mTransformation);
    for (unsigned k = 0; k < n->mNumMeshes; ++k) m.meshes.push_back(int(n->mMeshes[k]));
    const int self = int(out.nodes.size());
    index[n] = self;
    out.nodes.push_back(std::move(m));
    for (unsigned c = n->mNumChildren; c-- > 0;) todo.push_back({n->mChildren[c], self});
  }
}

int node_named(const std::unordered_map<std::string, int>& names, const aiString& s) {
  const auto it = names.find(s.C_Str());
  return it == names.end() ? -1 : it->second;
}

void read_meshes(const aiScene* sc, const std::unordered_map<std::string, int>& names, ModelFile& out) {
  for (unsigned i = 0; i < sc->mNumMeshes; ++i) {
    const aiMesh* a = sc->mMeshes[i];
    ModelMesh m;
    m.name = a->mName.C_Str();
    m.vertices.resize(a->mNumVertices, 3);
    for (unsigned v = 0; v < a->mNumVertices; ++v)
      m.vertices.row(v) << a->mVertices[v].x, a->mVertices[v].y, a->mVertices[v].z;
    std::vector<Eigen::RowVector3i> tris;
    for (unsigned f = 0; f < a->mNumFaces; ++f) {
      const aiFace& face = a->mFaces[f];
      if (face.mNumIndices != 3) continue;
      bool ok = true;
      for (int k = 0; k < 3; ++k) ok = ok && face.mIndices[k] < a->mNumVertices;
      if (ok) tris.emplace_back(int(face.mIndices[0]), int(face.mIndices[1]), int(face.mIndices[2]));
    }
    m.triangles.resize(long(tris.size()), 3);
    for (size_t t = 0; t < tris.size(); ++t) m.triangles.row(long(t)) = tris[t];
    for (unsigned b = 0; b < a->mNumBones; ++b) {
      const aiBone* bone = a->mBones[b];
      ModelBone mb;
      mb.node = node_named(names, bone->mName);
      if (mb.node < 0) continue;  // a bone no node moves cannot deform anything
      mb.offset = to_mat4(bone->mOffsetMatrix);
      for (unsigned w = 0; w < bone->mNumWeights; ++w)
        if (bone->mWeights[w].mVertexId < a->mNumVertices)
          mb.weights.emplace_back(int(bone->mWeights[w].mVertexId), bone->mWeights[w].mWeight);
      m.bones.push_back(std::move(mb));
    }
    out.meshes.push_back(std::move(m));
  }
}

void read_animations(const aiScene* sc, const std::unordered_map<std::string, int>& names, ModelFile& out) {
  for (unsigned i = 0; i < sc->mNumAnimations; ++i) {
    const aiAnimation* a = sc->mAnimations[i];
    ModelAnimation m;
    m.name = a->mName.C_Str();
    m.duration = a->mDuration;
    m.ticks_per_second = a->mTicksPerSecond;
    for (unsigned c = 0; c < a->mNumChannels; ++c) {
      const aiNodeAnim* ch = a->mChannels[c];
      ModelChannel mc;
      mc.node = node_named(names, ch->mNodeName);
      if (mc.node < 0) continue;
      for (unsigned k = 0; k < ch->mNumPositionKeys; ++k) {
        const auto& v = ch->mPositionKeys[k];
        mc.position.push_back({v.mTime, Vec3(v.mValue.x, v.mValue.y, v.mValue.z)});
      }
      for (unsigned k = 0; k < ch->mNumRotationKeys; ++k) {
        const auto& v = ch->mRotationKeys[k];
        mc.rotation.push_back({v.mTime, Eigen::Vector4d(v.mValue.w, v.mValue.x, v.mValue.y, v.mValue.z)});
      }
      for (unsigned k = 0; k < ch->mNumScalingKeys; ++k) {
        const auto& v = ch->mScalingKeys[k];
        mc.scaling.push_back({v.mTime, Vec3(v.mValue.x, v.mValue.y, v.mValue.z)});
      }
      m.channels.push_back(std::move(mc));
    }
    out.animations.push_back(std::move(m));
  }
}

}  // namespace

ModelFile read_model_with_assimp(const std::string& path) {
  Assimp::Importer importer;
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_LINE | aiPrimitiveType_POINT);
  const aiScene* sc = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                                                  aiProcess_SortByPType | aiProcess_ValidateDataStructure);
  if (!sc || !sc->mRootNode) throw Error(importer.GetErrorString());
  ModelFile out;
  std::unordered_map<const aiNode*, int> index;
  read_nodes(sc, out, index);
  std::unordered_map<std::string, int> names;  // the first node of each name, as assimp matches
  for (size_t i = 0; i < out.nodes.size(); ++i) names.emplace(out.nodes[i].name, int(i));
  read_units(sc, out);
  read_meshes(sc, names, out);
  read_animations(sc, names, out);
  return out;
}

}  // namespace leman::model
