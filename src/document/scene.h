// document/: the one document (the scene) and all that edits or derives from it - its file,
// commands and undo, rig building, skin layers, refine, bake; uses rig and sim. This header: the
// Character document's data: everything a scene file holds. Plain values, cheap to copy
// (the command layer snapshots it for undo); derived state (level sets, skin) lives in the Rig.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include <memory>

#include "implicit/blobby.h"
#include "implicit/level_set.h"
#include "implicit/superquadric.h"
#include "mesh/tri_mesh.h"
#include "rig/animation.h"
#include "rig/rig.h"
#include "rig/skeleton.h"
#include "sim/sim_settings.h"

namespace leman::model {

enum class MuscleKind { superquadric, blobby };

/// A muscle spanning a joint: it runs from `origin` (in its own link's frame) to `insertion` (in
/// the frame of joint `insertion_link`), stretching along that axis and bulging as it shortens,
/// with its volume kept (cross-section scale 1 / sqrt(L / L0)).
struct Span {
  Vec3 origin = Vec3::Zero();
  std::string insertion_link;
  Vec3 insertion = Vec3::Zero();
  double activation = 0.0;  ///< contraction in [0, 1]: shortens the belly by up to 25 %, fattening it
  bool operator==(const Span& o) const {
    return origin == o.origin && insertion_link == o.insertion_link && insertion == o.insertion &&
           activation == o.activation;
  }
};

/// A muscle attached to a link (the frame of joint `link`): a superquadric or a soft object.
struct Muscle {
  std::string name;
  MuscleKind kind = MuscleKind::superquadric;
  std::string link;                    ///< joint whose frame carries the muscle
  implicit::Superquadric shape;        ///< superquadric: semi-axes (m) and exponents
  implicit::Blobby blobby;             ///< blobby: keys (muscle frame) and threshold
  Vec3 position = Vec3::Zero();        ///< origin of the muscle frame in the link frame (m)
  Vec3 rotation = Vec3::Zero();        ///< XYZ Euler angles (degrees) in the link frame
  std::optional<Span> span;            ///< set for a muscle spanning a joint
  /// Set once the muscle is sculpted: this level set (its own rest frame) replaces the shape.
  std::shared_ptr<const implicit::LevelSet> sculpted;
  std::string sculpt_file;             ///< .vdb sidecar it lives in, relative to the scene file
  std::string sculpt_digest;           ///< content_digest of that file when the scene was saved
  /// Same kind, shape parameters and sculpt: the same level set in the muscle's own frame,
  /// wherever the muscle is placed.
  bool same_shape(const Muscle& o) const;
  bool operator==(const Muscle& o) const;
};

struct ImplicitSettings {
  double voxel_size = 0.003;  ///< muscle level-set voxel (m)
  bool operator==(const ImplicitSettings& o) const { return voxel_size == o.voxel_size; }
};

struct SkinSettings {
  std::string source = "generate";  ///< "generate" (from the muscles), "mesh" or "layers"
  std::string mesh;                 ///< OBJ / PLY path relative to the scene file ("mesh", "layers")
  double edge_length = 0.008;       ///< target edge length of the generated skin (m)
  bool remesh = true;               ///< isotropic remeshing of the generated skin
  bool operator==(const SkinSettings& o) const {
    return source == o.source && mesh == o.mesh && edge_length == o.edge_length &&
           remesh == o.remesh;
  }
};

struct FatSettings {
  double thickness = 0.005;  ///< default fat thickness (m): skin keeps this far from the muscles
  bool operator==(const FatSettings& o) const { return thickness == o.thickness; }
};

struct TissueSettings {
  double stiffness = 4.0e5;  ///< connective-tissue spring per unit skin area (N/m per m^2)
  double damping = 20.0;     ///< damping per unit skin area (N s/m per m^2)
  /// How far from a joint the anchors follow both of its links, as a fraction of the shorter
  /// bone (0: every anchor moves rigidly with one link).
  double joint_blend = 0.15;
  /// The gap the skin keeps from a joint's plane (the bisector of its bend), as a fraction of its
  /// rest distance from it: the two links' skins stay on their own sides of it. 0: no joint
  /// planes.
  double joint_gap = 0;
  bool operator==(const TissueSettings& o) const {
    return stiffness == o.stiffness && damping == o.damping && joint_blend == o.joint_blend &&
           joint_gap == o.joint_gap;
  }
};

/// A brush stroke painting a per-vertex skin attribute (fat thickness or tissue stiffness),
/// replayed in order on whatever skin the rig builds, so it survives a change of resolution.
struct PaintStroke {
  std::string mode = "add";      ///< "add", "subtract" or "smooth"
  Vec3 centre = Vec3::Zero();    ///< rest-pose world position (m); with a path, its first point
  double radius = 0.02;          ///< m; the weight falls off to 0 at the radius
  double amount = 0.0;           ///< add / subtract: value at the centre; smooth: blend in [0, 1]
  /// When not empty, the brush is swept along these rest-pose world points (m): each vertex
  /// weighs falloff(distance to the polyline / radius), so a stroke adds its amount once however
  /// many points it has. Empty: one dab at `centre`.
  std::vector<Vec3> path;
  std::string falloff = "smooth";  ///< smooth, sphere, sharp or constant (implicit/brush.h)
  /// The stroke again mirrored across the rest-pose world plane x = 0 (y = 0, z = 0); a vertex
  /// takes the larger of its weights, so a stroke across the plane is not doubled.
  bool mirror_x = false, mirror_y = false, mirror_z = false;
  bool operator==(const PaintStroke& o) const {
    return mode == o.mode && centre == o.centre && radius == o.radius && amount == o.amount && path == o.path &&
           falloff == o.falloff && mirror_x == o.mirror_x && mirror_y == o.mirror_y && mirror_z == o.mirror_z;
  }
};

/// Pins every skin vertex within `radius` of joint `joint` (rest pose) to that joint's frame.
struct PinRegion {
  std::string joint;
  double radius = 0.02;
  bool operator==(const PinRegion& o) const { return joint == o.joint && radius == o.radius; }
};



constexpr int kSceneVersion = 1;

// Upper limits of a scene file (docs/reliability.md), checked while it is read; memory is
// budgeted besides (core/memory.h).
constexpr size_t kMaxJoints = 100'000;
constexpr size_t kMaxMuscles = 100'000;
constexpr size_t kMaxPins = 100'000;
constexpr size_t kMaxStrokes = 100'000;  ///< each of fat_paint and tissue_paint
constexpr size_t kMaxStrokePoints = 10'000;  ///< points in one paint stroke's path
constexpr size_t kMaxPaintPoints = 1'000'000;  ///< path points of all paint strokes together
constexpr size_t kMaxKeys = 100'000;

struct Scene {
  std::string name;
  Skeleton skeleton;
  std::vector<Muscle> muscles;
  ImplicitSettings implicit;
  SkinSettings skin;
  FatSettings fat;
  TissueSettings tissue;
  std::vector<PinRegion> pins;
  std::vector<PaintStroke> fat_paint;     ///< strokes on fat thickness (amount in m)
  std::vector<PaintStroke> tissue_paint;  ///< strokes on tissue stiffness (amount in N/m per m^2)
  Animation animation;
  SimSettings simulation;
  /// Set when skin.source is "layers": the skin with its layers, read from / written to the PLY
  /// file skin.mesh; paint strokes and pin regions then apply on top of it.
  std::shared_ptr<const SkinRest> skin_layers;
  Pose pose;              ///< the current posture (what set_dof edits; add_key records it)
  std::string directory;  ///< folder of the scene file, for relative paths (not saved)
  std::string file;       ///< the file it was read from ("" for a new scene), for messages (not saved)

  int find_muscle(const std::string& name) const;
  /// Activation of every muscle at time t: keyed channels interpolated like DOFs (clamped to
  /// [0, 1]), otherwise the muscle's own span.activation; 0 for muscles that do not span.
  std::vector<double> activations_at(double t) const;
  bool operator==(const Scene& o) const;
};

/// What the scene holds in memory apart from what it shares (level sets and skin layers are
/// counted only when `previous` does not hold the same ones): an estimate in bytes, for the
/// undo history's budget.
double scene_bytes(const Scene& scene, const Scene* previous = nullptr);

}  // namespace leman::model
