#include "rig/animation.h"

#include <algorithm>
#include <cmath>

namespace leman::model {

double ease(double u, double a, double b) {
  u = std::clamp(u, 0.0, 1.0);
  const double s = a + b;
  if (s <= 0) return u;
  if (s > 1) {
    a /= s;
    b /= s;
  }
  // Parent, "Computer Animation", sec. 3.2: constant acceleration, cruise, constant deceleration.
  const double v0 = 2.0 / (2.0 - a - b);
  if (u < a) return v0 * u * u / (2.0 * a);
  if (u <= 1.0 - b) return v0 * (a / 2.0 + (u - a));
  const double r = u - (1.0 - b);
  return v0 * (a / 2.0 + (1.0 - a - b) + r - r * r / (2.0 * b));
}

double evaluate_channel(const std::vector<ChannelKey>& k, double t) {
  const size_t n = k.size();
  if (n == 0) return 0.0;
  if (n == 1 || t <= k.front().time) return k.front().value;
  if (t >= k.back().time) return k.back().value;
  size_t i = 0;
  while (i + 1 < n && k[i + 1].time <= t) ++i;
  const ChannelKey &p0 = k[i], &p1 = k[i + 1];
  const double dt = p1.time - p0.time;
  // Kochanek & Bartels 1984: outgoing tangent at key i and incoming tangent at key i+1, scaled for
  // uneven key spacing; ends use a zero difference beyond the last key.
  auto tangents = [&](size_t j, double& incoming, double& outgoing) {
    const ChannelKey& c = k[j];
    const double dprev = j > 0 ? c.value - k[j - 1].value : 0.0;
    const double dnext = j + 1 < n ? k[j + 1].value - c.value : 0.0;
    const double tprev = j > 0 ? c.time - k[j - 1].time : (j + 1 < n ? k[j + 1].time - c.time : 1);
    const double tnext = j + 1 < n ? k[j + 1].time - c.time : tprev;
    const double t1 = 1 - c.tension;
    const double out_raw = t1 * (1 + c.continuity) * (1 + c.bias) / 2 * dprev +
                           t1 * (1 - c.continuity) * (1 - c.bias) / 2 * dnext;
    const double in_raw = t1 * (1 - c.continuity) * (1 + c.bias) / 2 * dprev +
                          t1 * (1 + c.continuity) * (1 - c.bias) / 2 * dnext;
    outgoing = out_raw * 2 * tnext / (tprev + tnext);
    incoming = in_raw * 2 * tprev / (tprev + tnext);
  };
  double in0, out0, in1, out1;
  tangents(i, in0, out0);
  tangents(i + 1, in1, out1);
  const double u = ease((t - p0.time) / dt, p0.ease_out, p1.ease_in);
  const double u2 = u * u, u3 = u2 * u;
  const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2,
               h11 = u3 - u2;
  return h00 * p0.value + h10 * out0 + h01 * p1.value + h11 * in1;
}

Pose evaluate(const Skeleton& skeleton, const Animation& animation, double t,
              const Pose* fallback) {
  Pose pose = fallback ? *fallback : skeleton.rest_pose();
  int k = 0;
  std::vector<ChannelKey> channel;
  for (const auto& joint : skeleton.joints) {
    for (size_t d = 0; d < joint.dofs.size(); ++d, ++k) {
      channel.clear();
      for (const auto& key : animation.keys) {
        auto it = key.joints.find(joint.name);
        if (it == key.joints.end() || d >= it->second.size()) continue;
        channel.push_back({key.time, it->second[d], key.tension, key.continuity, key.bias,
                           key.ease_in, key.ease_out});
      }
      if (!channel.empty()) pose.dofs[k] = evaluate_channel(channel, t);
    }
  }
  for (int axis = 0; axis < 3; ++axis) {
    channel.clear();
    for (const auto& key : animation.keys)
      if (key.root)
        channel.push_back({key.time, (*key.root)[axis], key.tension, key.continuity, key.bias,
                           key.ease_in, key.ease_out});
    if (!channel.empty()) pose.root[axis] = evaluate_channel(channel, t);
  }
  skeleton.clamp(pose);
  return pose;
}

}  // namespace leman::model
