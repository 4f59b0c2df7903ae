// The rig: what the skeleton carries at a posture. The muscles' level sets placed on their links
// (rigid, or stretched and bulging along a spanning muscle's axis) and the skin's rest state with
// its per-vertex layers. Uses core, implicit and mesh only: the document builds a rig from a scene
// (document/rig_build.h); the simulation reads it.
#pragma once
#include <optional>
#include <vector>

#include "implicit/level_set.h"
#include "implicit/union_query.h"
#include "mesh/tri_mesh.h"

namespace leman::model {

/// The skin's rest state and its per-vertex layers: what the rig derives from the settings, or,
/// for a scene whose skin source is "layers" (e.g. after refine), what the scene holds itself.
/// Joint indices refer to the scene's skeleton.
struct SkinRest {
  mesh::TriMesh mesh;        ///< rest pose, world units
  VecX area;                 ///< per-vertex area (m^2)
  VecX fat;                  ///< per-vertex fat thickness (m)
  VecX tissue_stiffness;     ///< per unit area (N/m per m^2)
  VecX tissue_damping;       ///< per unit area (N s/m per m^2)
  VecXi anchor_link;         ///< joint whose frame holds the vertex's anchor
  Positions anchor_local;    ///< anchor in that frame
  VecXi pin_link;            ///< joint a vertex is pinned to, -1 when free
  Positions pin_local;       ///< pin target in that frame
  int pinned_count() const { return int((pin_link.array() >= 0).count()); }
  bool operator==(const SkinRest& o) const;
};

/// What a spanning muscle needs to follow its origin and insertion.
struct SpanRig {
  int insertion_link = -1;
  Vec3 origin_local, insertion_local;  ///< in the origin / insertion link frames
  Vec3 rest_origin, rest_axis;         ///< world, rest pose (axis unit, origin -> insertion)
  double rest_length = 1;
  double activation = 0;
  Iso3 rest_origin_link = Iso3::Identity();  ///< the origin link's rest world transform
  Iso3 rest_frame = Iso3::Identity();        ///< the muscle's world frame at rest
};

/// Anchors near a joint follow both of its links: each such vertex's anchor turns about the
/// joint's centre by the rotation blended (slerp) between the anchor link's and the other link's,
/// as dual-quaternion skinning does for a pure rotation. Derived from the skeleton and the rest
/// skin when the rig is built, never stored.
struct AnchorBlend {
  VecXi other;   ///< the second link of the vertex's anchor, -1 when its anchor is rigid
  VecXi joint;   ///< the joint whose centre the blend turns about (the child of the two links)
  VecX weight;   ///< the other link's share in [0, 1]
  std::vector<Iso3> rest_joints;  ///< every joint's rest world transform
  /// The joint planes that keep the skin of two links apart: each free vertex near a joint
  /// stays on the side of that joint's plane it has at rest, by its margin (see
  /// Rig::side_plane), for up to two joints (the nearest first: a bone's skin keeps to the
  /// joints at both of its ends). With a gap of 0 there are none (side_joint all -1).
  Eigen::Matrix<int, Eigen::Dynamic, 2> side_joint;  ///< the joints whose planes vertex i keeps to, -1 for none
  /// Its signed rest distance to each plane (m), negative on the parent's side.
  Eigen::Matrix<double, Eigen::Dynamic, 2> side_along;
  Eigen::Matrix<double, Eigen::Dynamic, 2> side_margin;  ///< how far on its side it must stay (m), >= 0
  std::vector<int> parent;  ///< per joint: its parent, -1 for a root
  std::vector<Vec3> axis;   ///< per joint: the parent's bone direction at rest, zero at a root
  long blended() const { return long((other.array() >= 0).count()); }
};

struct Rig {
  std::vector<implicit::LevelSet> muscle_sets;  ///< one per Scene::muscles entry, own rest frame
  std::vector<int> muscle_link;                 ///< joint index carrying each muscle
  std::vector<Iso3> muscle_local;               ///< link_from_muscle
  std::vector<std::optional<SpanRig>> muscle_span;  ///< set for spanning muscles
  SkinRest skin;
  AnchorBlend anchor_blend;  ///< empty (no entries) for a rig without one
  mesh::CleanReport skin_clean;
  double voxel_size = 0;

  /// World placement of every muscle for the given joint transforms: rigid with its link, or, for
  /// a spanning muscle, following its origin -> insertion axis, stretched by L/L0 along it and
  /// scaled by 1/sqrt(L/L0) across it (volume kept).
  /// `activations` (one per muscle, e.g. Scene::activations_at) override the spans' own.
  std::vector<Aff3> muscle_transforms(const std::vector<Iso3>& joints,
                                      const std::vector<double>* activations = nullptr) const;
  /// Where vertex i's tissue anchor is for the given joint transforms: rigid with its link, or
  /// turned about a joint between two links (anchor_blend; rigid when `joints` is not the
  /// skeleton the rig was built for).
  Vec3 anchor_at(long i, const std::vector<Iso3>& joints) const;
  /// The plane between joint c's two links for the given joint transforms: through c's centre,
  /// square to the parent's bone at rest, and turned halfway between the two links (the
  /// bisector of the bend). False (and nothing set) for a root, a joint without a bone, or
  /// `joints` that are not the skeleton the rig was built for.
  bool side_plane(size_t c, const std::vector<Iso3>& joints, Vec3& centre, Vec3& normal) const;
  /// The union query with the muscles placed for the given joint transforms.
  implicit::UnionQuery muscles_at(const std::vector<Iso3>& joints,
                                  const std::vector<double>* activations = nullptr) const;
};

}  // namespace leman::model
