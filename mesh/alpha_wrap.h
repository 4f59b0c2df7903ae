// Alpha wrapping (Portaneri et al. 2022, CGAL's 3D alpha wrap behind this header): a closed,
// watertight, 2-manifold, intersection-free surface around any triangle soup, to turn an open or
// broken mesh into something a skin can be made of.
#pragma once
#include "core/progress.h"
#include "mesh/tri_mesh.h"

namespace leman::mesh {

struct WrapOptions {
  /// Radius of the carving ball (m). Gaps, holes and cracks narrower than about alpha are sealed;
  /// a wider opening lets the wrap in, and it then encloses the sheet from both sides (a closed
  /// shell 2 x offset thick). Output edges come out about 1.3 alpha long (offset = alpha / 6).
  double alpha = 0;
  /// Distance of the wrap from the input (m): output vertices lie on the offset surface, and the
  /// wrap encloses the input. Sharp input edges come out rounded with this radius.
  double offset = 0;
  /// Work bound, in output triangles: the wrap is refused before it starts when
  /// wrap_face_estimate exceeds this, and abandoned (Error) as soon as the points it has inserted
  /// would make more triangles (an input with openings wider than alpha makes the wrap larger than
  /// the estimate: it encloses both sides). CGAL wraps about 10k triangles per second here, so the
  /// default bounds a wrap to a few minutes.
  double max_faces = 1.0e6;
  /// Fraction done (estimated from the points inserted so far against the expected size) and a
  /// stage label; return false to cancel (throws Cancelled). CGAL has no progress interface of
  /// its own in 5.5; this one rides on its wrapping visitor, called at each refinement step.
  ProgressFn progress;
};

/// Options that give a wrap whose edges are about `edge_length` (m) long: alpha = L / 1.3 (CGAL's
/// output edges are 1.3 alpha at this offset ratio, measured 1.27-1.32 on ellipsoids and a cube)
/// and offset = alpha / 6. CGAL's default is alpha / 30; alpha / 6 gives 40 % fewer faces
/// for the same alpha, edges of more even length, rounder creases and a safer seal of holes just
/// under alpha, at the cost of a surface L / 8 outside the input (1 mm at an 8 mm skin edge).
/// Remesh afterwards to the exact edge length (isotropic_remesh). Throws Error for L <= 0.
WrapOptions wrap_options_for_edge_length(double edge_length);

/// Expected output triangle count of a wrap: the area of the input's bounding box grown by the
/// offset, over alpha^2. Wraps that do not go inside came out at 0.8-1.4 times that (0.85 on an
/// ellipsoid, 1.4 on a cube at offset = alpha / 6); one that encloses a sheet from both sides
/// can come out at twice that or more. Throws Error for bad input or options, as alpha_wrap does.
double wrap_face_estimate(const Positions& vertices, const Triangles& triangles,
                          const WrapOptions& options);

/// The alpha wrap of a triangle soup (open, several parts, holes, non-manifold, degenerate
/// triangles: all accepted; degenerate triangles are ignored), oriented outward. The input is not
/// modified. Throws Error for an empty input, an index out of range, a non-finite coordinate, no
/// triangle of nonzero area, alpha or offset not positive and finite, or a wrap bigger than
/// options.max_faces (see there); throws Cancelled when the progress callback asks to stop.
TriMesh alpha_wrap(const Positions& vertices, const Triangles& triangles,
                   const WrapOptions& options);

}  // namespace leman::mesh
