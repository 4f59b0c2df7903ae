// Key postures and their interpolation: per-channel Kochanek-Bartels cubics (Catmull-Rom by
// default) with ease in / ease out, clamped to the joint limits.
#pragma once
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "rig/skeleton.h"

namespace leman::model {

/// A key posture: a time and values for some or all joints. A channel (one DOF) is interpolated
/// through the keys that give it a value.
struct KeyPosture {
  double time = 0;                                      ///< seconds
  std::map<std::string, std::vector<double>> joints;    ///< joint name -> DOF values (degrees)
  std::optional<Vec3> root;                             ///< root translation (m)
  std::map<std::string, double> activations;            ///< spanning muscle name -> [0, 1]
  double tension = 0, continuity = 0, bias = 0;         ///< Kochanek-Bartels, each in [-1, 1]
  double ease_in = 0, ease_out = 0;                     ///< fractions of the adjacent segment, [0, 1]
  bool operator==(const KeyPosture& o) const {
    return time == o.time && joints == o.joints && root == o.root &&
           activations == o.activations && tension == o.tension &&
           continuity == o.continuity && bias == o.bias && ease_in == o.ease_in &&
           ease_out == o.ease_out;
  }
};

struct Animation {
  std::vector<KeyPosture> keys;  ///< sorted by time, times distinct
  double duration() const { return keys.empty() ? 0.0 : keys.back().time; }
  bool operator==(const Animation& o) const { return keys == o.keys; }
};

/// One channel's key: time, value and the key's shape parameters.
struct ChannelKey {
  double time, value, tension, continuity, bias, ease_in, ease_out;
};

/// Kochanek-Bartels value at time t through `keys` (sorted); holds the end values outside.
double evaluate_channel(const std::vector<ChannelKey>& keys, double t);

/// Constant-acceleration ease curve on [0, 1]: accelerates over `a`, decelerates over `b`
/// (a + b <= 1; both 0 gives the identity).
double ease(double u, double a, double b);

/// The posture at time t; channels without keys take the rest value. Clamped to limits.
Pose evaluate(const Skeleton& skeleton, const Animation& animation, double t,
              const Pose* fallback = nullptr);

}  // namespace leman::model
