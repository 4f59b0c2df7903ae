// Wyvill soft objects ("blobby" muscles) in the muscle's own frame: plain math, no OpenVDB.
#pragma once
#include <vector>

#include "core/types.h"

namespace leman::implicit {

/// One key of a soft object: centre (m, muscle frame), radius of influence R (m), weight.
struct BlobKey {
  Vec3 centre = Vec3::Zero();
  double radius = 0.05;
  double weight = 1.0;
  bool operator==(const BlobKey& o) const {
    return centre == o.centre && radius == o.radius && weight == o.weight;
  }
};

/// A soft object: the surface where the summed field equals `threshold`; inside where it is larger.
struct Blobby {
  std::vector<BlobKey> keys;
  double threshold = 0.5;
};

/// Wyvill falloff C(r) = 1 - 4/9 (r/R)^6 + 17/9 (r/R)^4 - 22/9 (r/R)^2 for r < R, else 0.
double soft_falloff(double r, double radius);

/// Summed field sum_i w_i C(|p - c_i|, R_i) and its gradient.
double blobby_field(const Blobby& b, const Vec3& p, Vec3* gradient = nullptr);

/// Signed seed field, negative inside, ~ distance near the surface: (T - F) / |grad F|, clamped to
/// +-`clamp` where the gradient vanishes. Rebuilding a level set from it gives the true distance.
double blobby_seed(const Blobby& b, const Vec3& p, double clamp);

/// Radius r at which a single key of weight w and radius R reaches the threshold T (the surface
/// of a one-key blob); 0 when w <= T.
double single_key_radius(double radius, double weight, double threshold);

/// Bounds of every key's sphere of influence (the surface lies inside).
Box3 blobby_bounds(const Blobby& b);

}  // namespace leman::implicit
