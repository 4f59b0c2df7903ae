// One-shot sculpting of muscle level sets (a single dab; live strokes use SculptSession), and
// their .vdb sidecar files. Every operation returns a new level set: the old one stays valid
// (undo keeps it).
#pragma once
#include <map>
#include <string>

#include "implicit/brush.h"
#include "implicit/level_set.h"

namespace leman::implicit {

/// One dab of a brush at a point.
struct BrushStroke {
  Brush brush = Brush::add;
  Vec3 centre = Vec3::Zero();  ///< in the level set's own frame (m)
  double radius = 0.01;        ///< m
  double strength = 1.0;       ///< (0, 1]; add / subtract: the sphere's radius is radius * strength
  Falloff falloff = Falloff::smooth;
  bool snap_to_surface = true;  ///< the centre first moves onto the surface within the radius
};

/// Applies one dab of the stroke's brush (see brush.h): only the voxels within the brush's
/// reach change, renormalised there as a signed distance; the band, the voxel size and the
/// filled interior stay. Throws Error for a bad radius or strength, a brush too large for the
/// session's limits, or a dab that leaves nothing of the muscle.
LevelSet sculpt(const LevelSet& in, const BrushStroke& stroke);

/// The same level set with its exterior band widened to at least `band` (m); returns `in` when it
/// is already wide enough (to a thousandth of a voxel: the grid keeps its band in single
/// precision).
LevelSet with_band(const LevelSet& in, double band);

/// True when both hold the same voxel size and the same values everywhere (exact).
bool identical(const LevelSet& a, const LevelSet& b);

/// Mean absolute mean curvature (1/m) over the voxels next to the surface.
double mean_abs_curvature(const LevelSet& ls);

/// The bytes of a .vdb file holding the named level sets (`name` for errors). Throws Error.
std::string vdb_bytes(const std::map<std::string, LevelSet>& sets, const std::string& name);

/// Writes named level sets to one .vdb file atomically (a temporary file beside it, flushed to
/// disk, renamed). Throws Error.
void write_vdb(const std::string& path, const std::map<std::string, LevelSet>& sets);

/// Every grid of .vdb file bytes as a level set. Throws Error naming `name` (and the grid) when
/// the bytes are not a readable .vdb, or a grid is not a float level set, has no plain cubic
/// voxel scale (voxel within [0.0001, 1] m, as a scene's), holds a value that is not finite, reaches more than
/// 10 km from its centre or would need a block table past the memory budget.
std::map<std::string, LevelSet> parse_vdb(const std::string& bytes, const std::string& name);

/// parse_vdb of a file read with read_file (a regular file only). Throws Error naming the file.
std::map<std::string, LevelSet> read_vdb(const std::string& path);

}  // namespace leman::implicit
