// sim/: the skin simulation - the step, its contact passes and its sparse solve; uses rig (and
// core, implicit). This header: the elastic skin: projective dynamics (implicit Euler, prefactored sparse solve) for stretch,
// bending, connective tissue and pins, then Platt & Barr reaction constraints against the
// muscles that keep the skin at its fat offset while letting it slide.
#pragma once

#include <Eigen/SparseCore>
#include <memory>
#include <vector>

#include "implicit/union_query.h"
#include "rig/rig.h"
#include "sim/self_collision.h"
#include "sim/sim_settings.h"
#include "sim/sparse_solve.h"

namespace leman::model {

/// What one step did. The step never throws: the caller reads this.
struct StepReport {
  int iterations = 0;            ///< projective-dynamics iterations run
  double residual = 0;           ///< largest vertex move in the last iteration (m)
  double max_penetration = 0;    ///< deepest free vertex inside a muscle after the step (m), 0 if none
  /// Deepest pinned vertex inside a muscle (m): pins hold the skin to a link whatever the
  /// muscles do, so a pin region that overlaps a moving muscle shows here, not as penetration.
  double max_pinned_penetration = 0;
  double max_fat_violation = 0;  ///< largest (fat - distance) after the step (m), 0 if none
  int contacts = 0;              ///< vertices the reaction constraints moved
  bool finite = true;            ///< false when the solve produced NaN/inf (the step was undone)
  double ms = 0;                 ///< wall time of the step
  double ms_forces = 0;          ///< inertia, targets and local (spring) steps
  double ms_solve = 0;           ///< global solves
  double ms_constraints = 0;     ///< reaction constraints and measurement (without self-collision)
  double ms_self = 0;            ///< self-collision, exactly 0 when it is off
  double ms_strain = 0;          ///< strain limiting, exactly 0 when it is off; the five make up nearly all of ms
  int strain_limited = 0;        ///< edge corrections the strain limiting made
  SelfCollisionReport self;      ///< what the self-collision pass did
};

/// Everything a step depends on besides the rig, the settings and the posture: enough to resume
/// a simulation exactly where it stopped.
struct SimState {
  Positions x, v, anchors_prev;
  std::vector<Aff3> muscles_prev;
};

class SkinSim {
 public:
  /// Prepares the solve for time step `dt` (s): constraint lists, masses, and the factorised
  /// system matrix. Throws Error for a non-positive dt or an empty skin.
  SkinSim(const Rig& rig, const SimSettings& settings, double dt);

  /// Places the skin rigidly with its anchors' links for `joints`, pushes it out of the muscles
  /// and zeroes the velocities.
  void reset(const std::vector<Iso3>& joints, const implicit::UnionQuery& muscles);

  /// Advances one step to the posture `joints`, with `muscles` placed for that posture.
  StepReport step(const std::vector<Iso3>& joints, const implicit::UnionQuery& muscles);

  /// A temporary spring pulling `vertex` toward `target` (world, m) with `stiffness` (N/m), as
  /// the modeler's mouse drag does; it acts until clear_drag(). Moving only the target is cheap;
  /// a new vertex or stiffness refactorises the system. Throws Error for a bad vertex.
  void set_drag(long vertex, const Vec3& target, double stiffness);
  void clear_drag();

  /// The local step's AVX2 version (on by default, where the processor has it) or its scalar
  /// one; the two give the same result bit for bit. For tests.
  void use_vector_kernels(bool on) { vector_kernels_ = on; }

  SimState state() const { return {x_, v_, anchors_prev_, muscles_prev_}; }
  /// Restores a state taken from a simulation of the same rig. Throws Error on a size mismatch.
  void set_state(const SimState& state);

  const Positions& positions() const { return x_; }
  const Positions& velocities() const { return v_; }
  double dt() const { return h_; }
  /// The self-collision contact thickness in use (m), 0 when self-collision is off.
  double self_thickness() const { return self_ ? self_options_.thickness : 0.0; }
  /// The factorised system (its size and entry count, for reports).
  const Prefactored3& solver() const { return solver_; }
  /// Elastic + tissue + pin energy (J) of positions `x` against targets for `joints` (the
  /// projective-dynamics objective without the inertia term), for tests and diagnostics.
  double elastic_energy(const Positions& x, const std::vector<Iso3>& joints) const;
  /// Its gradient (N per vertex), analytic: what the projective-dynamics iterations drive to
  /// balance the inertia term. Checked against finite differences of elastic_energy in the tests.
  void elastic_gradient(const Positions& x, const std::vector<Iso3>& joints, Positions& gradient) const;
  /// Lumped vertex masses (kg).
  const VecX& masses() const { return mass_; }

 private:
  struct Spring {
    int i, j;
    double rest, weight;
  };
  void targets(const std::vector<Iso3>& joints, Positions& anchors, Positions& pins) const;
  // The step's phases, in order.
  /// Inertia and damping: the iterations' start y and the right-hand side's constant part.
  void predict();
  /// The projective-dynamics iterations: local step, global solve, contacts in the loop. False
  /// when the solve produced non-finite positions.
  bool iterate(const implicit::UnionQuery& muscles, StepReport& r);
  /// Every spring's best direction at its rest length, as the system's residual in rhs_.
  void local_step();
  void limit_strain(StepReport& r);
  void update_velocities();
  /// Pinned vertices back on their pins.
  void hold_pins();
  /// Anchors and muscle placements kept for the next step's relative velocities.
  void remember_placement(const implicit::UnionQuery& muscles);
  /// The skin kept from passing through itself over the step (from prev_ to x_).
  void self_collide(StepReport& r);
  /// Smallest move taking p to at least `fat` outside every muscle near it (bounded per call).
  /// `near` is the caller's scratch for the muscles found there.
  /// Vertex i's joint plane (side_need) is one more constraint of the same solve (none for i < 0).
  /// The smallest move dx with normal[c] . dx >= need[c] for every c < count (at most 10).
  static Vec3 smallest_move(const Vec3* normal, const double* need, size_t count);
  Vec3 contact_push(const implicit::UnionQuery& muscles, long i, const Vec3& p, double fat,
                    std::vector<implicit::UnionSample>& near) const;
  /// Samples the union at the vertices `only` of x (all of them when null) into dist_, grad_
  /// and which_, in that order.
  void sample_union(const implicit::UnionQuery& muscles, const Positions& x, const std::vector<long>* only);
  /// One contact pass over the free vertices `only` of x (all when null); lists the vertices it
  /// moved. With `normals` (the skin's pass) it also records each one's push direction and muscle
  /// in contact_.
  int project_contacts(const implicit::UnionQuery& muscles, Positions& x, Positions* normals,
                       bool creases, const std::vector<long>* only, std::vector<long>& moved);
  /// The contact pass inside the solver loop: a push along the nearest muscle's gradient, for
  /// the vertices that can have reached their fat since the union was last sampled there.
  void contacts_in_loop(const implicit::UnionQuery& muscles, Positions& x, bool first);
  void react(const implicit::UnionQuery& muscles, StepReport& r);
  /// Moves tissue anchors that lie inside a muscle onto the fat offset of the union.
  /// With `from_skin` (a step, not a reset), an anchor inside a muscle whose vertex is outside
  /// every muscle starts from its vertex.
  void lift_anchors(const implicit::UnionQuery& muscles, bool from_skin);
  void measure(const implicit::UnionQuery& muscles, StepReport& r);
  /// The joint planes for `joints` (Rig::side_plane), for the step's side constraints.
  void place_planes(const std::vector<Iso3>& joints);
  /// How far p must move along `dir` (unit) for vertex i to be on its side of its joint plane
  /// `slot` (0 or 1) by its margin; <= 0 when it is (-1, with dir zero, for no plane there now).
  double side_need(long i, int slot, const Vec3& p, Vec3& dir) const {
    const int c = side_joint_(i, slot);
    if (c < 0 || !plane_ok_[size_t(c)]) {
      dir.setZero();
      return -1;
    }
    dir = side_sign_(i, slot) * plane_n_[size_t(c)];
    return side_margin_(i, slot) - dir.dot(p - plane_c_[size_t(c)]);
  }
  /// Whether p is off a side of vertex i by more than `slack`.
  bool off_side(long i, const Vec3& p, double slack) const {
    Vec3 dir;
    return side_need(i, 0, p, dir) > slack || side_need(i, 1, p, dir) > slack;
  }
  /// Every vertex that keeps to planes put on its sides (the smallest move, planes only).
  void keep_sides(Positions& x);

  const Rig* rig_;
  SimSettings s_;
  double h_;
  long n_;
  std::vector<Spring> springs_;  // stretch edges then bending pairs
  size_t stretch_edges_ = 0;     // how many of springs_ are edges
  std::vector<double> edge_rest_;  // each edge's length in the rest skin (before any tension)
  VecX inv_mass_;                // 0 at pinned vertices
  // Strain limiting (with a limit only): each vertex's edges (CSR), the stamps that keep an edge
  // or a vertex once in a pass, and the vertices the last pass moved.
  std::vector<int> vertex_edge_start_, vertex_edges_, edge_stamp_, vertex_stamp_;
  std::vector<int> strain_moved_, strain_next_;
  int stamp_base_ = 0;
  // Each vertex's springs (CSR): the vertex at the other end, weight x rest length, and weight.
  std::vector<int> vertex_spring_start_, spring_other_;
  std::vector<double> spring_pull_, spring_weight_;
  VecX mass_, w_tissue_, c_tissue_, w_pin_;
  VecX diag_;  // the system matrix's diagonal less its springs (and any drag spring)
  Eigen::SparseMatrix<double> system_;  // without any drag spring
  Prefactored3 solver_;
  Positions x_, v_, anchors_prev_;
  std::vector<Aff3> muscles_prev_;
  std::vector<Aff3> motion_;  // step scratch: each muscle's motion over the step, backwards
  // Step scratch, allocated once.
  Positions anchors_, pins_, y_, xk_, prev_;
  Positions rhs_, base_;
  VecX dist_;
  Positions grad_;
  VecXi which_;
  VecXi contact_;             // muscle a vertex touched this step, -1 if none
  Positions contact_normal_;  // direction it was pushed
  std::vector<implicit::UnionSample> near_;
  // One crease list per thread slot of the arena, each reserved for every muscle up front (a
  // list made the first time a thread helps would be an allocation inside a step).
  std::vector<std::vector<implicit::UnionSample>> near_scratch_;
  void size_near_scratch();
  std::vector<implicit::UnionSample>& near_scratch();
  std::vector<int> ring_start_, ring_;  // one-ring neighbours (CSR)
  // Where the in-loop pass last sampled each vertex, and how far it may move from there before
  // it can be inside its fat; the vertices to sample, and their samples.
  Positions probe_at_;
  VecX probe_clear_;
  std::vector<long> probe_;
  // Per vertex (or per entry of a subset) of a pass: whether it goes on the pass's list.
  std::vector<char> flag_;
  /// out = the flagged entries k < count in order: k itself, or (*only)[k].
  void list_flagged(long count, const std::vector<long>* only, std::vector<long>& out) const;
  Positions probe_x_, push_;
  std::vector<long> moved_, moved_next_;
  std::vector<long> lifted_, lifted_next_, lift_list_;  // anchors a lift pass moved
  std::vector<long> stuck_;
  std::vector<int> stuck_which_;  // vertices still inside their fat after the full passes
  // The reaction pass's full sample of the union, kept for the step's measurement: only the
  // vertices moved since (pushed, or put back on their pins) are sampled again.
  VecX final_dist_;
  VecXi final_which_;
  std::vector<long> resample_, pinned_;
  double tolerance_ = 0;
  bool vector_kernels_ = true;
  // Joint planes: each vertex's joint (-1 for none), the sign of its side and its margin; the
  // vertices with a plane; the planes of this step's posture (per joint).
  Eigen::Matrix<int, Eigen::Dynamic, 2> side_joint_;
  Eigen::Matrix<double, Eigen::Dynamic, 2> side_sign_, side_margin_;
  std::vector<long> sided_;
  std::vector<Vec3> plane_c_, plane_n_;
  std::vector<char> plane_ok_;
  std::unique_ptr<SelfCollision> self_;
  SelfCollisionOptions self_options_;
  long drag_vertex_ = -1;
  Vec3 drag_target_ = Vec3::Zero();
  double drag_stiffness_ = 0;      // contact slack (m): a vertex this far inside its fat is left alone
};

}  // namespace leman::model
