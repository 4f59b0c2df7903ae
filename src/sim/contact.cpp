// The skin's contact passes against the muscles: sampling the union, pushing vertices out to
// their fat offset (Platt & Barr), creases where muscles overlap (Hildreth's method), velocities
// relative to the moving muscles, and the step's measurement.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <cmath>

#include "core/error.h"
#include "sim/skin_sim.h"

namespace leman::model {
namespace {

// The first-order move along the sampled gradient g that takes a point at distance d out to
// `target`. The gradient's squared length is floored at 0.25: where the interpolant is flat
// (inside a thin muscle, at a crease) a tiny gradient must not ask for a huge step.
Eigen::RowVector3d gradient_push(const Eigen::RowVector3d& g, double d, double target) {
  return g * ((target - d) / std::max(g.squaredNorm(), 0.25));
}

}  // namespace

// Sized for the arena the simulation runs in; grows (outside any parallel loop) only when a step
// runs in an arena with more threads than the last.
void SkinSim::size_near_scratch() {
  const size_t slots = size_t(std::max(1, tbb::this_task_arena::max_concurrency()));
  while (near_scratch_.size() < slots) {
    near_scratch_.emplace_back();
    near_scratch_.back().reserve(rig_->muscle_sets.size());  // a point is near at most every muscle
  }
}

std::vector<implicit::UnionSample>& SkinSim::near_scratch() {
  const int slot = tbb::this_task_arena::current_thread_index();
  check(slot >= 0 && size_t(slot) < near_scratch_.size(), "simulation: a thread outside the step's arena");
  return near_scratch_[size_t(slot)];
}

void SkinSim::lift_anchors(const implicit::UnionQuery& muscles, bool from_skin) {
  // Connective tissue ties the skin to the layer under it. When another link's muscle now covers
  // that spot (the forearm folded onto the biceps), the tissue attaches to the surface that is
  // there instead of dragging the skin into the muscle. The same passes as the skin's contacts:
  // a batch sample and a push along the nearest muscle's gradient for every anchor, then
  // crease-aware pushes for the anchors that push left inside (each pass samples only the
  // anchors the previous one moved; the others were outside and have not moved).
  if (muscles.size() == 0) return;
  keep_sides(anchors_);  // the two links' anchors stay on their sides of the joint, as the skin does
  if (from_skin) {
    // An anchor inside a muscle (say another link's, folded over it) restarts from where its skin
    // vertex is, when that vertex is outside every muscle. Pushed out from the covered point, it
    // would take the nearest way out of the muscle, which deep inside is often sideways, and a
    // different one for each neighbour: the tissue would tear the skin apart across the fold.
    // From the vertex the way out is the short one the muscle came in by, and the skin slides
    // along the muscle as it sweeps on. One sample of every anchor decides which are inside;
    // the first push then samples only the anchors within their fat (it leaves the others
    // where they are).
    sample_union(muscles, anchors_, nullptr);
    const VecX& fat = rig_->skin.fat;
    const VecXi& pinned = rig_->skin.pin_link;
    tbb::parallel_for(tbb::blocked_range<long>(0, n_, 4096), [&](const tbb::blocked_range<long>& br) {
      for (long i = br.begin(); i < br.end(); ++i) flag_[size_t(i)] = pinned[i] < 0 && which_[i] >= 0 && dist_[i] < 0;
    });
    list_flagged(n_, nullptr, lifted_next_);  // inside a muscle
    tbb::parallel_for(tbb::blocked_range<long>(0, n_, 4096), [&](const tbb::blocked_range<long>& br) {
      for (long i = br.begin(); i < br.end(); ++i)
        flag_[size_t(i)] = pinned[i] < 0 && which_[i] >= 0 && dist_[i] < fat[i] - tolerance_;
    });
    list_flagged(n_, nullptr, lift_list_);  // within the fat
    sample_union(muscles, x_, &lifted_next_);
    for (size_t k = 0; k < lifted_next_.size(); ++k)
      if (which_[long(k)] < 0 || dist_[long(k)] >= 0) anchors_.row(lifted_next_[k]) = x_.row(lifted_next_[k]);
    project_contacts(muscles, anchors_, nullptr, false, &lift_list_, lifted_);
  } else {
    project_contacts(muscles, anchors_, nullptr, false, nullptr, lifted_);
  }
  for (int pass = 1; pass < 4 && !lifted_.empty(); ++pass) {
    project_contacts(muscles, anchors_, nullptr, true, &lifted_, lifted_next_);
    lifted_.swap(lifted_next_);
  }
}

Vec3 SkinSim::contact_push(const implicit::UnionQuery& muscles, long i, const Vec3& p, double fat,
                           std::vector<implicit::UnionSample>& found) const {
  muscles.near(p, fat, found);
  // Platt & Barr 1988: move a vertex below its fat offset back onto the offset surface. Where
  // muscles overlap (a crease), every muscle the vertex is too close to is a linearised
  // constraint n_m . dx >= fat - d_m; Hildreth's iteration finds the smallest move satisfying all
  // of them, so the vertex leaves the crease instead of bouncing from one muscle into another.
  // The vertex's joint plane is one more such constraint (exact: a plane is its own
  // linearisation), so a vertex pushed out of a muscle stays on its link's side of the joint.
  size_t k = std::min<size_t>(found.size(), 8);
  Vec3 nrm[10];
  double need[10], most = 0;
  for (size_t c = 0; c < k; ++c) {
    const double gn = found[c].gradient.norm();
    nrm[c] = gn > 1e-9 ? Vec3(found[c].gradient / gn) : Vec3::Zero();
    // Aim a little outside: the trilinear distance is accurate to a fraction of a voxel, and a
    // vertex left just inside would be picked up again on every pass.
    need[c] = gn > 1e-9 ? (fat + tolerance_ - found[c].distance) / std::max(gn, 0.5) : 0.0;
    most = std::max(most, need[c]);
  }
  for (int slot = 0; i >= 0 && slot < 2; ++slot) {
    need[k] = side_need(i, slot, p, nrm[k]);
    if (need[k] > -fat && !nrm[k].isZero()) {  // a plane near enough to matter
      most = std::max(most, need[k]);
      ++k;
    }
  }
  Vec3 dx = smallest_move(nrm, need, k);
  // Nearly opposite constraints (skin pinched between two muscles) ask for a long move that the
  // linearisation does not justify: take a bounded step and re-linearise on the next pass.
  const double cap = 2.0 * most, len = dx.norm();
  if (len > cap && len > 0) dx *= cap / len;
  return dx;
}

Vec3 SkinSim::smallest_move(const Vec3* normal, const double* need, size_t count) {
  // Hildreth's iteration: cyclic projections onto the half-spaces normal_c . dx >= need_c, each
  // with its multiplier kept non-negative. A sweep that changes nothing has reached the fixed
  // point: every later one would repeat it.
  double lambda[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  Vec3 dx = Vec3::Zero();
  for (int sweep = 0; sweep < 20; ++sweep) {
    bool changed = false;
    for (size_t c = 0; c < count; ++c) {
      const double delta = std::max(-lambda[c], need[c] - normal[c].dot(dx));
      if (delta == 0) continue;
      lambda[c] += delta;
      dx += delta * normal[c];
      changed = true;
    }
    if (!changed) break;
  }
  return dx;
}

void SkinSim::sample_union(const implicit::UnionQuery& muscles, const Positions& x,
                           const std::vector<long>* only) {
  if (!only) {
    muscles.query(x, dist_, grad_, which_);
    return;
  }
  // probe_x_ and the outputs are sized for every vertex once: a subset fills their first rows.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, only->size(), 4096), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t k = br.begin(); k < br.end(); ++k) probe_x_.row(long(k)) = x.row((*only)[k]);
  });
  muscles.query_rows(probe_x_, long(only->size()), dist_, grad_, which_);
}

int SkinSim::project_contacts(const implicit::UnionQuery& muscles, Positions& x, Positions* normals,
                              bool creases, const std::vector<long>* only, std::vector<long>& moved) {
  const VecX& fat = rig_->skin.fat;
  const VecXi& pinned = rig_->skin.pin_link;
  sample_union(muscles, x, only);
  moved.clear();
  const long count = only ? long(only->size()) : n_;
  // Every vertex's push depends on its own position only: computed in parallel, applied in order.
  // The first pass pushes along the nearest muscle's gradient; the next ones resolve creases
  // between muscles exactly.
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 512), [&](const tbb::blocked_range<long>& br) {
    std::vector<implicit::UnionSample>& scratch = near_scratch();
    for (long k = br.begin(); k < br.end(); ++k) {
      const long i = only ? (*only)[size_t(k)] : k;
      const Vec3 p = x.row(i);
      const bool sided = off_side(i, p, 0);  // on the wrong side of a joint plane
      if (pinned[i] >= 0 || ((which_[k] < 0 || dist_[k] >= fat[i] - tolerance_) && !sided)) {
        push_.row(k).setZero();
        continue;
      }
      const Vec3 dx = creases || sided ? contact_push(muscles, i, p, fat[i], scratch)
                                       : Vec3(gradient_push(grad_.row(k), dist_[k], fat[i] + tolerance_).transpose());
      push_.row(k) = dx.transpose();
    }
  });
  tbb::parallel_for(tbb::blocked_range<long>(0, count, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long k = br.begin(); k < br.end(); ++k) {
      const long i = only ? (*only)[size_t(k)] : k;
      const Vec3 dx = push_.row(k).transpose();
      const double len = dx.norm();
      flag_[size_t(k)] = len > 0;
      if (len <= 0) continue;
      x.row(i) += dx.transpose();
      if (normals) {
        normals->row(i) = (dx / len).transpose();
        contact_[i] = which_[k];
      }
    }
  });
  list_flagged(count, only, moved);
  return int(moved.size());
}

void SkinSim::contacts_in_loop(const implicit::UnionQuery& muscles, Positions& x, bool first) {
  const VecX& fat = rig_->skin.fat;
  const VecXi& pinned = rig_->skin.pin_link;
  if (first) {
    probe_at_ = x;
    probe_clear_ = VecX::Zero(n_);
  }
  // The union's value is a distance: it changes by at most as much as the point moves (the
  // trilinear interpolant of a sampled distance slightly more, hence the margin). A vertex that
  // has moved less than its clearance since it was last sampled is still outside its fat.
  constexpr double kLipschitz = 1.25;
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 4096), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i)
      flag_[size_t(i)] = pinned[i] < 0 && (first || (x.row(i) - probe_at_.row(i)).squaredNorm() >=
                                                         probe_clear_[i] * probe_clear_[i]);
  });
  list_flagged(n_, nullptr, probe_);
  sample_union(muscles, x, &probe_);
  // Each sampled vertex is updated from its own sample only: in parallel.
  tbb::parallel_for(tbb::blocked_range<size_t>(0, probe_.size(), 2048), [&](const tbb::blocked_range<size_t>& br) {
    for (size_t k = br.begin(); k < br.end(); ++k) {
      const long i = probe_[k];
      const double d = dist_[long(k)];
      if (which_[long(k)] < 0 || d >= fat[i] - tolerance_) {
        probe_at_.row(i) = x.row(i);
        probe_clear_[i] = (d - (fat[i] - tolerance_)) / kLipschitz;
        continue;
      }
      x.row(i) += gradient_push(grad_.row(long(k)), d, fat[i] + tolerance_);
      contact_[i] = which_[long(k)];
      probe_at_.row(i) = x.row(i);
      probe_clear_[i] = 0;  // sample it again next time
    }
  });
  keep_sides(x);  // a vertex moved off its plane here is sampled again when it has moved far enough
}

void SkinSim::list_flagged(long count, const std::vector<long>* only, std::vector<long>& out) const {
  out.clear();
  for (long k = 0; k < count; ++k)
    if (flag_[size_t(k)]) out.push_back(only ? (*only)[size_t(k)] : k);
}

void SkinSim::react(const implicit::UnionQuery& muscles, StepReport& r) {
  if (muscles.size() == 0) return;
  contact_.setConstant(-1);
  // First a push along the nearest muscle's gradient for everyone, then crease-aware passes for
  // the few vertices that landed inside another muscle. Only a vertex that a pass moved can be
  // inside after it: the others were sampled outside and have not moved since.
  project_contacts(muscles, x_, &contact_normal_, false, nullptr, moved_);
  // Every later move of this step is of a vertex in moved_ or of a pinned one (put back on its
  // pin after this): the rest of this sample still holds when the step is measured.
  final_dist_ = dist_;
  final_which_ = which_;
  resample_.assign(moved_.begin(), moved_.end());
  resample_.insert(resample_.end(), pinned_.begin(), pinned_.end());
  for (int pass = 1; pass < 3 && !moved_.empty(); ++pass) {
    project_contacts(muscles, x_, &contact_normal_, true, &moved_, moved_next_);
    moved_.swap(moved_next_);
  }
  // Vertices still short of their fat sit in deep creases: keep walking just those out, each pass
  // re-linearising on the muscles around them (a bounded step per pass).
  const VecX& fat = rig_->skin.fat;
  stuck_.clear();
  stuck_which_.clear();
  sample_union(muscles, x_, &moved_);
  for (size_t k = 0; k < moved_.size(); ++k) {
    const long i = moved_[k];
    if (which_[long(k)] >= 0 && dist_[long(k)] < fat[i] - tolerance_) {
      stuck_.push_back(i);
      stuck_which_.push_back(which_[long(k)]);
    }
  }
  for (int pass = 0; pass < 32 && !stuck_.empty(); ++pass) {
    size_t keep = 0;
    for (size_t k = 0; k < stuck_.size(); ++k) {
      const long i = stuck_[k];
      const Vec3 dx = contact_push(muscles, i, Vec3(x_.row(i)), fat[i] - tolerance_, near_);
      const double len = dx.norm();
      if (len <= 0) continue;  // outside every muscle's offset now
      x_.row(i) += dx.transpose();
      contact_normal_.row(i) = (dx / len).transpose();
      if (contact_[i] < 0) contact_[i] = stuck_which_[k];
      stuck_which_[keep] = stuck_which_[k];
      stuck_[keep++] = i;
    }
    stuck_.resize(keep);
    stuck_which_.resize(keep);
  }
  // Still short after all that: the vertex is wedged where the linearisation keeps failing (a
  // deep crease between three muscles), or pinched where two muscles leave less room than its
  // fat on both sides. Its ring of neighbours is outside, so restart it from their centre and
  // push from there: to its fat offset, and where that fails, at least out of every muscle (the
  // fat gives way; the muscles do not).
  for (const long i : stuck_) {
    Vec3 centre = Vec3::Zero();
    const int a = ring_start_[size_t(i)], b = ring_start_[size_t(i) + 1];
    if (b == a) continue;
    for (int k = a; k < b; ++k) centre += Vec3(x_.row(ring_[size_t(k)]));
    centre /= double(b - a);
    Vec3 p = centre;
    bool out = false;
    for (int attempt = 0; attempt < 2; ++attempt) {
      // The last resort gives up the fat and the joint plane: the muscles do not give way.
      const double target = attempt == 0 ? fat[i] - tolerance_ : 0.0;
      p = centre;
      for (int pass = 0; pass < 8 && !out; ++pass) {
        const Vec3 dx = contact_push(muscles, attempt == 0 ? i : -1, p, target, near_);
        if (dx.norm() <= 0)
          out = true;
        else
          p += dx;
      }
      if (out) break;
    }
    const Vec3 dx = p - Vec3(x_.row(i));
    if (dx.norm() > 0) contact_normal_.row(i) = dx.normalized().transpose();
    x_.row(i) = p.transpose();
  }
  // Velocity: remove the inward normal component relative to the muscle's own motion, keep the
  // tangential component scaled by (1 - friction) so the skin slides over the muscle. A point
  // on muscle m now was at motion[m] * p a step ago.
  motion_.clear();
  for (size_t m = 0; m < muscles.size(); ++m)
    motion_.push_back(m < muscles_prev_.size() ? Aff3(muscles_prev_[m] * muscles.placed(m).world_from_local.inverse())
                                               : Aff3::Identity());
  tbb::parallel_for(tbb::blocked_range<long>(0, n_, 2048), [&](const tbb::blocked_range<long>& br) {
    for (long i = br.begin(); i < br.end(); ++i) {
      const int m = contact_[i];
      if (m < 0) continue;
      const Vec3 p = x_.row(i);
      const Eigen::RowVector3d vm = ((p - motion_[size_t(m)] * p) / h_).transpose();
      const Eigen::RowVector3d nrm = contact_normal_.row(i);
      Eigen::RowVector3d vr = v_.row(i) - vm;
      double vn = vr.dot(nrm);
      if (vn < 0) vn = 0;
      const Eigen::RowVector3d vt = vr - vr.dot(nrm) * nrm;
      v_.row(i) = vm + vn * nrm + (1.0 - s_.friction) * vt;
    }
  });
  // A vertex held on its side of a joint plane does not keep moving into it.
  for (const long i : sided_)
    for (int slot = 0; slot < 2; ++slot) {
      Vec3 dir;
      if (side_need(i, slot, Vec3(x_.row(i)), dir) < -tolerance_ || dir.isZero()) continue;
      const double vn = v_.row(i).dot(dir.transpose());
      if (vn < 0) v_.row(i) -= vn * dir.transpose();
    }
  r.contacts = int((contact_.array() >= 0).count());
}

void SkinSim::measure(const implicit::UnionQuery& muscles, StepReport& r) {
  r.max_penetration = 0;
  r.max_pinned_penetration = 0;
  r.max_fat_violation = 0;
  if (muscles.size() == 0) return;
  sample_union(muscles, x_, &resample_);
  for (size_t k = 0; k < resample_.size(); ++k) {
    final_dist_[resample_[k]] = dist_[long(k)];
    final_which_[resample_[k]] = which_[long(k)];
  }
  // The largest of each over the skin (a maximum does not depend on the order it is taken in).
  struct Most {
    double free = 0, pinned = 0, fat = 0;
  };
  const VecX& fat = rig_->skin.fat;
  const VecXi& pin = rig_->skin.pin_link;
  const Most most = tbb::parallel_reduce(
      tbb::blocked_range<long>(0, n_, 4096), Most(),
      [&](const tbb::blocked_range<long>& br, Most m) {
        for (long i = br.begin(); i < br.end(); ++i) {
          if (final_which_[i] < 0) continue;
          if (pin[i] >= 0) {
            m.pinned = std::max(m.pinned, -final_dist_[i]);
            continue;
          }
          m.free = std::max(m.free, -final_dist_[i]);
          m.fat = std::max(m.fat, fat[i] - final_dist_[i]);
        }
        return m;
      },
      [](Most a, const Most& b) {
        a.free = std::max(a.free, b.free);
        a.pinned = std::max(a.pinned, b.pinned);
        a.fat = std::max(a.fat, b.fat);
        return a;
      });
  r.max_penetration = most.free;
  r.max_pinned_penetration = most.pinned;
  r.max_fat_violation = most.fat;
}

}  // namespace leman::model
