// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// glTF 2.0 binary (.glb) export of a bake: the skin as a mesh whose frames are morph targets with
// an animated weight track, the skeleton as a node hierarchy with sampled joint rotations and
// translations, and the muscles as meshes riding on their links.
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

/// The .glb bytes. The skin's base shape is frame 0 and frame k > 0 is morph target k-1 (position
/// and normal offsets); the weight track interpolates linearly between neighbouring frames. Muscles
/// are polygonised from their level sets and move rigidly with their link (spanning muscles do not
/// show their bulge). Throws Error for an empty or inconsistent bake.
std::string glb_bytes(const Scene& scene, const Rig& rig, const BakedFrames& frames);

/// Writes glb_bytes atomically.
void write_glb(const std::string& path, const Scene& scene, const Rig& rig, const BakedFrames& frames);

/// Point cache (.pc2: "POINTCACHE2", version 1, point count, start frame, sample rate, sample
/// count, then float32 x y z per point per sample), the format Blender's Mesh Cache modifier,
/// 3ds Max and Maya read. Written atomically. Throws Error.
std::string pc2_bytes(const BakedFrames& frames);
void write_pc2(const std::string& path, const BakedFrames& frames);

/// Reads a .pc2 back (for checks and tools): positions per sample. Throws Error naming the problem.
std::vector<Positions> read_pc2(const std::string& path, double* sample_rate = nullptr,
                                double* start_frame = nullptr);

}  // namespace leman::model
