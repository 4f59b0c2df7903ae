// Sculpt brushes for muscle level sets: kinds, falloff curves, strengths, dabs laid along a
// stroke's path, mirror symmetry and the volume a stroke sweeps. Pure math, no grids: the session
// (sculpt_session.h) applies the dabs.
//
// A dab at centre c with radius R weighs each point x by w(x) = f(|x - c| / R), f a falloff curve
// (zero beyond R). Displacement brushes move the surface by an amplitude
//   A = k * strength * pressure * R / overlap(f, spacing),  k = kDisplacementScale,
// where overlap() is Blender's "adjust strength for spacing": the largest sum of the falloffs of
// the dabs of a straight stroke at any point of its centre line, so that a stroke raises about
// k * strength * R whatever the spacing. The brushes (n the local unit normal, N and C the "area"
// normal and centre under the brush: the w-weighted mean normal and closest surface point):
//   draw / carve      the surface moves by +/- A w(x) along N;
//   inflate / deflate the surface moves by +/- A w(x) along n;
//   smooth            volume-preserving mean-curvature flow: the surface moves by
//                     a w(x) (kappa_mean - kappa(x)) dx^2 / 6 per iteration, a = strength;
//   flatten           the surface moves a fraction a w(x) of its way to the plane (C, N),
//                     a = strength * pressure / overlap;
//   pinch             points move a fraction a w(x) of their way to the line through c along
//                     N, a = kPinchScale * strength * pressure / overlap;
//   crease            pinch, plus carve at half its amplitude;
//   grab              the region as it was at the stroke's start moves: a point p0 of it goes to
//                     p0 + strength * w0(p0) * displacement, w0 weighing from the stroke's first
//                     dab, the displacement the pointer's motion since then;
//   add / subtract    a sphere of radius strength * R at c joins (leaves) the shape with a
//                     smooth minimum (maximum) of width kSphereBlend * R: the stroke's spheres
//                     are united first, so a stroke of them is one smooth tube.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "core/types.h"
#include "implicit/level_set.h"

namespace leman::implicit {

enum class Brush {
  draw,
  carve,
  inflate,
  deflate,
  smooth,
  flatten,
  pinch,
  crease,
  grab,
  add,
  subtract
};

/// Blender's falloff presets, with p = 1 - q and q = distance / radius in [0, 1]:
/// smooth 3p^2 - 2p^3, sphere sqrt(2p - p^2) = sqrt(1 - q^2), sharp p^2, constant 1.
enum class Falloff { smooth, sphere, sharp, constant };

/// Parses a brush name ("draw", "carve", ..., "subtract"); throws Error naming the valid ones.
Brush parse_brush(const std::string& name);
const char* brush_name(Brush b);
/// Parses "smooth", "sphere", "sharp" or "constant"; throws Error otherwise.
Falloff parse_falloff(const std::string& name);
const char* falloff_name(Falloff f);

/// The displacement scale k of draw, carve, inflate and deflate (and half of it for crease).
constexpr double kDisplacementScale = 0.5;
/// The pinch brush's fraction per stroke at full strength.
constexpr double kPinchScale = 0.5;
/// Width of the smooth minimum blending add / subtract spheres, as a fraction of the radius.
constexpr double kSphereBlend = 0.25;
/// Smoothing iterations of one smooth dab.
constexpr int kSmoothIterations = 2;

struct BrushSettings {
  Brush brush = Brush::draw;
  double radius = 0.02;   ///< m
  double strength = 0.5;  ///< (0, 1]
  Falloff falloff = Falloff::smooth;
  double spacing = 0.15;  ///< distance between dabs along a path, fraction of the radius
  /// Each dab's centre first moves onto the surface within its radius (the current surface, or
  /// the stroke's starting one for add / subtract and grab), as a pick on the surface would.
  bool snap_to_surface = true;
};

/// One application of a brush. The session reads `displacement` for grab only.
struct Dab {
  Vec3 centre = Vec3::Zero();  ///< in the level set's own frame (m)
  Vec3 displacement =
      Vec3::Zero();       ///< grab: the pointer's motion since the stroke's first dab (m)
  double pressure = 1.0;  ///< (0, 1]: scales the strength (a tablet's pressure)
};

/// Throws Error for a radius that is not positive and finite, a strength outside (0, 1] or a
/// spacing outside (0, 4] radii.
void check_settings(const BrushSettings& b);

/// f(q) for q = distance / radius; 0 for q >= 1.
double falloff(Falloff f, double q);
/// Integral over q in [0, 1] of f(q) q: a dab's volume on a plane is 2 pi A R^2 times this.
double falloff_moment(Falloff f);
/// Blender's spacing attenuation: the largest sum, along the centre line of a straight stroke,
/// of the falloffs of dabs `spacing` radii apart (at least 1). Divides a dab's amplitude.
double overlap(Falloff f, double spacing);
/// A displacement brush's amplitude A (m) for one dab of the given pressure (see the file's
/// comment); 0 for the other brushes.
double dab_amplitude(const BrushSettings& b, double pressure = 1.0);
/// The fraction a of flatten, pinch and smooth for one dab (see the file's comment); 0 otherwise.
double dab_fraction(const BrushSettings& b, double pressure = 1.0);

/// Volume (m^3, signed: positive grows) the dabs sweep for draw, carve, inflate and deflate: the
/// sum over dabs of the displacement integrated over each dab's footprint,
/// 2 pi A R^2 falloff_moment(f), with A as the session applies it (spacing attenuation
/// included). Assumes a surface flat at the brush's scale with every dab on it. Empty for the
/// brushes whose volume change is not a displacement (smooth, flatten, pinch, crease, grab,
/// add, subtract).
std::optional<double> swept_volume(const BrushSettings& b, const std::vector<Dab>& dabs);
/// The same integral over the surface of `surface` as it is (a stroke's start) instead of a
/// plane: each dab's centre snapped onto it as the session does (when the settings ask), the
/// displacement integrated over the surface within the brush, times its cosine with the
/// surface's normal (draw and carve move along the area normal). It accounts for the surface's
/// curvature under the brush, which the flat formula does not: a 2 cm brush on a muscle of
/// 3.5 cm radius sweeps about 10 % less than on a plane. Numerical (a voxel-spaced sampling of
/// the brush's box, the surface picked out by a smoothed delta of the distance). Throws Error
/// for an empty level set.
std::optional<double> swept_volume(const BrushSettings& b, const std::vector<Dab>& dabs,
                                   const LevelSet& surface);

/// Lays dabs along a path fed point by point: the first at the first point, then one every
/// `spacing` metres of arc length. The distance left over at the end of each call carries to the
/// next, so a path fed in any number of pieces gives the same dabs, bit for bit, as the whole
/// path at once. Each dab's displacement is its centre less the first one (for grab).
class DabSpacer {
 public:
  /// Throws Error for a spacing that is not positive and finite.
  explicit DabSpacer(double spacing);
  /// Extends the path to `point` and appends the dabs on the new segment. A point equal to the
  /// last one adds nothing.
  void extend(const Vec3& point, std::vector<Dab>& dabs);
  void extend(const std::vector<Vec3>& points, std::vector<Dab>& dabs);
  bool started() const { return started_; }

 private:
  double spacing_;
  bool started_ = false;
  Vec3 first_ = Vec3::Zero(), last_ = Vec3::Zero();
  double to_next_ = 0;  // path length from last_ to the next dab
};

/// The dabs along a whole polyline path at `spacing` metres (DabSpacer over every point).
std::vector<Dab> lay_dabs(const std::vector<Vec3>& path, double spacing);

/// Mirror planes of the level set's own frame: x = centre.x(), y = centre.y(), z = centre.z().
struct Symmetry {
  bool x = false, y = false, z = false;
  Vec3 centre = Vec3::Zero();
  bool any() const { return x || y || z; }
};

/// The dab's images under the symmetry, the dab itself first, then (Blender's order) its
/// mirrors in x, y, xy, z, xz, yz, xyz for the planes enabled: image i is mirrored in the axes
/// of the bits of mirror_mask(i).
std::vector<Dab> mirrored(const Dab& dab, const Symmetry& symmetry);
/// The axes (bit 0 x, bit 1 y, bit 2 z) mirrored in image i of mirrored()'s list.
std::vector<int> mirror_masks(const Symmetry& symmetry);
/// A point mirrored in the axes of `mask` through `centre`.
Vec3 mirror_point(const Vec3& p, int mask, const Vec3& centre);

}  // namespace leman::implicit
