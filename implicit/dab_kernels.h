// The voxel work of one sculpt dab on a dense box of signed distances: the brushes of brush.h,
// then a local renormalisation of what they touched. No OpenVDB: the session reads the box out
// of the grid and writes the result back.
#pragma once
#include <cstdint>
#include <utility>
#include <vector>

#include "core/types.h"
#include "implicit/brush.h"

namespace leman::implicit {

using Vec3i = Eigen::Vector3i;

/// A dense box of voxel values (world units), voxel indices lo .. hi inclusive, z fastest (the
/// order of OpenVDB's leaves).
struct Region {
  Vec3i lo = Vec3i::Zero(), hi = Vec3i::Constant(-1);
  std::vector<float> v;

  /// Sizes the box; its values are left as they were (the caller fills them).
  void reset(const Vec3i& lo, const Vec3i& hi);
  long count() const { return long(v.size()); }
  bool contains(int i, int j, int k) const {
    return i >= lo.x() && j >= lo.y() && k >= lo.z() && i <= hi.x() && j <= hi.y() && k <= hi.z();
  }
  long index(int i, int j, int k) const {
    return (long(i - lo.x()) * ny_ + (j - lo.y())) * nz_ + (k - lo.z());
  }
  float at(int i, int j, int k) const { return v[size_t(index(i, j, k))]; }
  float& at(int i, int j, int k) { return v[size_t(index(i, j, k))]; }
  long stride_x() const { return ny_ * nz_; }
  long stride_y() const { return nz_; }
  /// Trilinear value at voxel-index point p and its slope per voxel; p is clamped into the box.
  float sample(const Vec3& p, Vec3* slope) const;
  /// Trilinear value at p and the trilinear blend of the central-difference slopes at the
  /// corners of its cell: a gradient continuous across cells and mirror symmetric (the
  /// interpolant's own slope is one-sided on a cell's faces, where a voxel lies). p is clamped
  /// one voxel inside the box.
  float sample_smooth(const Vec3& p, Vec3& gradient) const;

 private:
  long ny_ = 0, nz_ = 0;
};

/// One dab as the kernels apply it, lengths in voxels unless said otherwise.
struct DabKernel {
  Brush brush = Brush::draw;
  Falloff falloff = Falloff::smooth;
  Vec3 centre = Vec3::Zero();  ///< voxel index space
  double radius = 0;           ///< voxels
  double amplitude =
      0;  ///< voxels: displacement at the centre (draw, carve, inflate, deflate, crease)
  double fraction = 0;            ///< smooth, flatten, pinch, crease (dab_fraction)
  Vec3 grab_from = Vec3::Zero();  ///< grab: the stroke's first (snapped) centre
  Vec3 grab_by = Vec3::Zero();    ///< grab: displacement, strength included
  double sphere_radius = 0;       ///< add / subtract
  double blend = 0;               ///< add / subtract: smooth minimum width
  double dx = 0;                  ///< m per voxel
  float background = 0;           ///< m: the band's outside value
  double band = 0;                ///< voxels each side of the surface kept a true distance
};

/// The area normal and centre under the brush (voxel units): the means, weighted by the falloff
/// and by nearness to the surface, of the unit normals and closest surface points of the voxels
/// within the radius that lie within a voxel of the surface. False when there are none (the dab
/// meets no surface).
bool area_plane(const DabKernel& k, const Region& phi, const Vec3i& lo, const Vec3i& hi,
                Vec3& normal, Vec3& centre);

/// Grab's memory within a stroke (one per mirror image): the field the previous dab carried
/// along, over the box it wrote (the stroke's starting field beyond that box). A grab dab writes
/// only the voxels where its own carried field differs from that one, so the voxels that an
/// earlier dab moved, that were renormalised since, and that this dab does not move again, keep
/// their values instead of being reset and renormalised again on every dab.
struct GrabTrace {
  Region last;  ///< the previous dab's carried field; an empty box before the first dab
  Region next;  ///< scratch for the dab under way
};

/// Applies the brush to `phi` over voxels lo .. hi (inside phi's box, with room for stencils):
/// `out` becomes phi with the brushed values, `changed` (phi's size) flags the voxels whose
/// value differs. Grab and the spheres read the stroke's starting values in `base`; the spheres
/// also keep the union of the stroke's spheres in `spheres` (box lo .. hi, background +max);
/// grab reads and updates its stroke's `trace` (lo .. hi must hold the previous dab's box).
/// Returns false when nothing changed (no surface under a surface brush, or no effect).
bool apply_dab(const DabKernel& k, const Region& phi, const Region* base, Region* spheres,
               GrabTrace* trace, const Vec3i& lo, const Vec3i& hi, Region& out,
               std::vector<uint8_t>& changed);

/// Grows the flags of `mask` (phi's box) by `by` voxels along each axis (a cube), within lo .. hi.
void dilate(const Region& shape, std::vector<uint8_t>& mask, int by, const Vec3i& lo,
            const Vec3i& hi);

/// Makes the flagged voxels of `out` a signed distance again, into `result` (a copy of out
/// elsewhere). Voxels next to the surface (a sign change along an axis) keep their values, so the
/// surface stays exactly where the brush put it (a field stretched to a gradient length outside
/// [2/3, 3/2] there is divided by it, Russo & Smereka's sub-cell fix); the others within two
/// voxels of it take the distance to it along the gradient
/// (Newton projection onto the trilinear zero level); the others are marched outwards from
/// those and from the unflagged voxels around (fast marching, each side of the surface on its
/// own), so the band also grows where the surface moved out. Values at or above the
/// background become the background.
struct RenormaliseScratch {
  std::vector<uint8_t> state;
  std::vector<long> todo;
  std::vector<std::vector<long>> slab_todo;
  std::vector<double> best;
  std::vector<std::vector<std::pair<double, long>>> buckets;
};
void renormalise(const DabKernel& k, const Region& out, const std::vector<uint8_t>& mask,
                 const Vec3i& lo, const Vec3i& hi, Region& result, RenormaliseScratch& scratch);

/// Moves a voxel-index point onto the zero level of `phi` by Newton steps along the gradient;
/// false when they do not converge within `reach` voxels of the start.
bool project_to_surface(const Region& phi, Vec3& p, double reach, double dx);

/// Polynomial smooth minimum of width k (Quilez): min(a, b) - h^2 k / 4, h = max(k - |a - b|, 0) /
/// k.
double smooth_min(double a, double b, double k);

}  // namespace leman::implicit
