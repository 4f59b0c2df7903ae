// The skin simulation's settings: time stepping and the membrane's material. Part of the scene
// file (its "simulation" object); read by the skin step.
#pragma once
#include "core/types.h"

namespace leman::model {

struct SimSettings {
  double fps = 24;                 ///< frames per second of the bake
  int substeps = 2;                ///< simulation steps per frame
  int iterations = 10;             ///< projective-dynamics iterations per step
  double density = 3.0;            ///< skin + fat surface density (kg/m^2)
  double stretch = 20.0;           ///< membrane stretch stiffness (N/m)
  double bend = 5.0;               ///< bending stiffness (N/m, across-edge springs)
  double tension = 0.0;            ///< rest-length shrink in [0, 0.5]: skin contracts like rubber
  double damping = 1.0;            ///< mass-proportional damping (1/s)
  double friction = 0.0;           ///< tangential velocity loss in contact, [0, 1]; 0 slides freely
  Vec3 gravity = Vec3(0, -9.81, 0);  ///< m/s^2
  int settle_steps = 24;           ///< steps run at the first posture before frame 0
  bool self_collision = false;     ///< keep the skin from passing through itself
  double self_thickness = 0;       ///< m: self-contact distance; 0 picks min(1 mm, 0.3 x mean edge)
  /// Strain limiting: no skin edge longer than this many times its rest length after a step (the
  /// free ends pulled together, Provot's correction); 0 leaves the stretch to the springs.
  double strain_limit = 0;
  bool operator==(const SimSettings& o) const {
    return fps == o.fps && substeps == o.substeps && iterations == o.iterations &&
           density == o.density && stretch == o.stretch && bend == o.bend &&
           tension == o.tension && damping == o.damping && friction == o.friction &&
           gravity == o.gravity && settle_steps == o.settle_steps &&
           self_collision == o.self_collision && self_thickness == o.self_thickness &&
           strain_limit == o.strain_limit;
  }
};

}  // namespace leman::model
