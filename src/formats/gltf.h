// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// glTF 2.0 binary (.glb) export of a bake: the skeleton as a glTF skin (animated joint nodes), the
// skin mesh bound to it with each frame's residual in bind space as a morph target (an animated
// weight track), and the muscles as meshes riding on their links. docs/gltf.md describes the file.
#pragma once
#include <string>
#include <vector>

#include "document/scene.h"
#include "rig/rig.h"

namespace leman::model {

struct BakedFrames {
  double fps = 24;
  std::vector<double> times;                 ///< one per frame (s)
  std::vector<Positions> skin;               ///< skin positions per frame (world, m)
  std::vector<std::vector<Iso3>> joints;     ///< joint world transforms per frame
};

struct GlbOptions {
  /// Morph-target position offsets as normalized 16-bit integers (KHR_mesh_quantization, then a
  /// required extension), each target's range carried by its animated weight, and no normal
  /// targets: 8 bytes per vertex and frame instead of 24. Default: float offsets and normals.
  bool compress = false;
};

struct GlbReport {
  /// Largest distance (m) between a skin vertex as the file's quantised targets give it and as
  /// baked, over all frames; 0 without compress.
  double max_quantisation_error = 0;
};

/// The bone (joint index) each skin vertex follows in the .glb: its pin's link when pinned, else
/// its tissue anchor's link; -1 for all when the skeleton has no joints.
VecXi glb_vertex_bones(const Rig& rig, size_t joint_count);

/// The .glb bytes. The skin mesh is skinned to the joint nodes (bind pose: frame 0's joint
/// transforms), each vertex with weight 1 on its glb_vertex_bones bone. Its base shape is frame 0;
/// frame k > 0 is morph target k-1 (named "frame_000k" in mesh.extras.targetNames), holding the
/// frame carried back into bind space by its bone's motion minus the base, so that skinning the
/// morphed mesh gives the baked positions at every frame time. The weight track interpolates
/// linearly between neighbouring frames. Muscles are polygonised from their level sets and move
/// rigidly with their link (spanning muscles do not show their bulge). Throws Error for an empty
/// or inconsistent bake.
std::string glb_bytes(const Scene& scene, const Rig& rig, const BakedFrames& frames,
                      const GlbOptions& options = {}, GlbReport* report = nullptr);

/// Writes glb_bytes atomically.
void write_glb(const std::string& path, const Scene& scene, const Rig& rig, const BakedFrames& frames,
               const GlbOptions& options = {}, GlbReport* report = nullptr);

/// Point cache (.pc2: "POINTCACHE2", version 1, point count, start frame, sample rate, sample
/// count, then float32 x y z per point per sample), the format Blender's Mesh Cache modifier,
/// 3ds Max and Maya read. Written atomically. Throws Error.
std::string pc2_bytes(const BakedFrames& frames);
void write_pc2(const std::string& path, const BakedFrames& frames);

/// Reads a .pc2 back (for checks and tools): positions per sample. Throws Error naming the problem.
std::vector<Positions> read_pc2(const std::string& path, double* sample_rate = nullptr,
                                double* start_frame = nullptr);

}  // namespace leman::model
