// Ray picking of triangle meshes (Embree stays behind this header). Deforming meshes (the skin)
// are refitted, not rebuilt; static ones sit in their own scene; meshes that move as a whole (a
// muscle on its link) are instances of their own scene, placed by a transform.
#pragma once
#include <memory>
#include <optional>

#include "core/types.h"

namespace leman::mesh {

struct PickHit {
  int mesh = -1;      ///< id returned by add_mesh
  int triangle = -1;  ///< triangle index in that mesh
  double u = 0, v = 0;  ///< barycentrics: point = (1-u-v) p0 + u p1 + v p2
  double distance = 0;  ///< along the ray, in units of |direction|
  Vec3 point = Vec3::Zero();
};

class Picker {
 public:
  Picker();
  ~Picker();
  Picker(const Picker&) = delete;
  Picker& operator=(const Picker&) = delete;

  /// Adds a mesh; `deforming` meshes go to a scene built for refitting. Returns its id.
  /// Throws Error for an invalid index or a vertex that is not finite (or past 1e30).
  int add_mesh(const Positions& vertices, const Triangles& triangles, bool deforming);
  /// Adds a mesh given in its own frame and placed in the world by an affine map (identity until
  /// set_transform): its tree is built once; moving it only rebuilds the small tree over the
  /// placed meshes. Returns its id (shared with add_mesh's). Throws Error for an invalid index.
  int add_placed_mesh(const Positions& vertices, const Triangles& triangles);
  /// The world_from_local map of a placed mesh (rigid, or stretched like a spanning muscle).
  void set_transform(int mesh, const Aff3& world_from_local);
  /// New vertex positions for a mesh added by add_mesh (same count): a deforming mesh's BVH is
  /// refitted at the next pick. Positions that are not finite (or past 1e30) are ignored: the
  /// mesh keeps its last ones.
  void update(int mesh, const Positions& vertices);
  /// Nearest hit along origin + t * direction (t > 0), or nothing (also for a ray that is not
  /// finite or has no direction).
  std::optional<PickHit> pick(const Vec3& origin, const Vec3& direction);
  /// The nearest hit on one placed mesh only, every other mesh ignored (a sculpt stroke on a
  /// muscle under the skin). Throws Error for a mesh that is not a placed one.
  std::optional<PickHit> pick_mesh(int mesh, const Vec3& origin, const Vec3& direction);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace leman::mesh
