// The narrow phase of the skin's self-collision: closest points between a point and a triangle
// and between two edges, and how far a pair can move before it comes closer than a given
// separation (continuous collision detection).
#pragma once
#include "core/types.h"

namespace leman::model {

/// Squared distance from p to triangle (a, b, c); `w` gets the closest point's barycentric
/// coordinates (for a, b, c). Any triangle, degenerate ones included.
double point_triangle_distance2(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, Vec3& w);

/// Squared distance between segments (a0, a1) and (b0, b1); the closest points are
/// a0 + s (a1 - a0) and b0 + t (b1 - b0). Parallel and degenerate segments included.
double edge_edge_distance2(const Vec3& a0, const Vec3& a1, const Vec3& b0, const Vec3& b1, double& s, double& t);

/// A pair of primitives: a point and a triangle (x[0]; x[1], x[2], x[3]) or two edges
/// (x[0], x[1]; x[2], x[3]).
enum class PairKind { point_triangle, edge_edge };

/// The pair's distance (m).
double pair_distance(PairKind kind, const Vec3 x[4]);

/// Additive continuous collision detection (Li, Kaufman & Jiang 2021, "Codimensional Incremental
/// Potential Contact", algorithm 1): the largest fraction t of the motion x[i] -> x[i] + d[i]
/// (straight, all four at once) known to keep the pair farther apart than `separation`. It never
/// overestimates: the pair stays farther than `separation` over [0, t] (t = 1 when it never comes
/// that close). 0 when it starts closer. `max_iterations` bounds the work; when it runs out the
/// time reached so far is returned, which is still safe.
double time_of_impact(PairKind kind, const Vec3 x[4], const Vec3 d[4], double separation, int max_iterations = 200);

}  // namespace leman::model
