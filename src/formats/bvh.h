// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// BVH motion capture: parsing (hierarchy + motion) and turning it into a LEMAN scene.
#pragma once
#include <string>
#include <vector>

#include "document/scene.h"

namespace leman::model {

struct BvhJoint {
  std::string name;
  int parent = -1;
  Vec3 offset = Vec3::Zero();         ///< file units, in the parent frame
  std::vector<std::string> channels;  ///< e.g. Xposition ... Zrotation Yrotation Xrotation
  int first_channel = 0;              ///< column of its first channel in the motion rows
  bool end_site = false;              ///< an "End Site": no channels, marks a bone's tip
};

struct Bvh {
  std::vector<BvhJoint> joints;  ///< parents first
  int channel_count = 0;
  int frames = 0;
  double frame_time = 0;         ///< s
  Eigen::MatrixXd motion;        ///< frames x channel_count, file units and degrees
  std::vector<std::string> warnings;  ///< tolerated irregularities (e.g. extra whole frames)
};

/// Most joints (End Sites included) a BVH hierarchy may declare: the scene's own joint limit.
constexpr size_t kMaxBvhJoints = kMaxJoints;

/// Parses BVH text; the hierarchy is read without recursion, so its depth is bounded only by
/// kMaxBvhJoints. Throws Error "<name>:<line>: <what>" for a malformed hierarchy, a channel
/// count that does not match its names, a bad number, or motion data shorter than Frames x
/// channels or with a partial extra frame. Whole frames past the declared count (a common
/// off-by-one in exported files) are ignored with a warning.
Bvh parse_bvh(const std::string& text, const std::string& name);
Bvh read_bvh(const std::string& path);

struct BvhImport {
  double scale = 1.0;  ///< metres per file unit (CMU conversions: 0.056; centimetre files: 0.01)
  int every = 4;       ///< keep one frame in `every` as a key posture
};

/// A new scene whose skeleton is the BVH hierarchy (rotation channels become DOFs in the file's
/// order, limited to the range the motion uses; position channels the root translation), whose
/// animation holds the motion as key postures, and with one ellipsoid muscle per bone so a skin
/// can be generated over the figure. Throws Error for bad options or unusable data.
Scene scene_from_bvh(const Bvh& bvh, const BvhImport& options, const std::string& name);

/// Retargeting motion capture onto an existing skeleton.
struct RetargetMap {
  std::vector<std::pair<std::string, std::string>> joints;  ///< BVH joint -> scene joint
  double scale = 0;  ///< metres per BVH unit for the root's travel; 0: from the two hip heights
  int every = 4;     ///< keep one frame in `every` as a key posture
};

/// Reads a map file: {"joints": {"<bvh joint>": "<scene joint>", ...}, "scale": S, "every": N}
/// ("scale" and "every" optional). Throws Error naming the file and the key.
RetargetMap parse_retarget_map(const std::string& text, const std::string& name);

/// A copy of `target` whose animation is the BVH motion carried onto its skeleton: each mapped
/// joint turns in the world as its BVH joint turns away from the BVH's zero pose, starting from
/// the target's rest pose (all DOFs 0, clamped to the limits) - so the two should face the same
/// way and stand alike, e.g. both in a T-pose - fitted to the target joint's own DOF axes within
/// their limits; unmapped joints stay at rest; the root travels as the BVH root, scaled. Bone lengths stay the target's. Key postures replace the
/// scene's. Throws Error for a joint name that does not exist on either side, a mapped target
/// joint without DOFs that would need turning, or an empty map.
Scene retarget_bvh(const Bvh& bvh, const Scene& target, const RetargetMap& map);

}  // namespace leman::model
