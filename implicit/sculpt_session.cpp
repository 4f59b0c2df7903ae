// The sculpt session: dense boxes read from and written to the working grid around each dab,
// snapshots published by patching the previous one's block table.
#include "implicit/sculpt_session.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>

#include "core/error.h"
#include "implicit/dab_kernels.h"
#include "implicit/vdb_impl.h"

namespace leman::implicit {
namespace {

constexpr int kLeaf = 8;  // OpenVDB leaves and table blocks are 8^3 voxels
// Voxels read around the box a dab writes: the renormalisation's projections reach three voxels
// from a written one, and their gradients two more.
constexpr int kReadPad = 5;
static_assert(FloatLeaf::DIM == kLeaf && BlockTable::kDim == kLeaf,
              "leaves and blocks must coincide");

long box_count(const Vec3i& lo, const Vec3i& hi) {
  const Eigen::Vector3d d = (hi - lo + Vec3i::Ones()).cast<double>().cwiseMax(0.0);
  return d.x() * d.y() * d.z() > 9e18 ? std::numeric_limits<long>::max()
                                      : long(d.x() * d.y() * d.z());
}

// The box of voxels within r of c (voxel index space).
void sphere_box(const Vec3& c, double r, Vec3i& lo, Vec3i& hi) {
  // Voxel indices are ints (OpenVDB's too): a dab beyond a billion voxels from the level set's
  // origin is refused before a conversion could overflow (NaN is refused the same way).
  constexpr double kFar = 1e9;
  for (int a = 0; a < 3; ++a) {
    const double l = std::floor(c[a] - r), h = std::ceil(c[a] + r);
    check(l > -kFar && h < kFar, "a dab reaches beyond 1e9 voxels from the muscle's origin; keep the brush on the muscle");
    lo[a] = int(l);
    hi[a] = int(h);
  }
}

void extend(Vec3i& lo, Vec3i& hi, const Vec3i& l, const Vec3i& h) {
  lo = lo.cwiseMin(l);
  hi = hi.cwiseMax(h);
}

// Copies the values of tree over r's box into r, leaf by leaf.
void read_region(const openvdb::FloatTree& tree, Region& r) {
  openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(tree);
  for (int bx = r.lo.x() >> 3; bx <= r.hi.x() >> 3; ++bx)
    for (int by = r.lo.y() >> 3; by <= r.hi.y() >> 3; ++by)
      for (int bz = r.lo.z() >> 3; bz <= r.hi.z() >> 3; ++bz) {
        const openvdb::Coord o(bx * kLeaf, by * kLeaf, bz * kLeaf);
        const int i0 = std::max(r.lo.x(), o.x()), i1 = std::min(r.hi.x(), o.x() + kLeaf - 1);
        const int j0 = std::max(r.lo.y(), o.y()), j1 = std::min(r.hi.y(), o.y() + kLeaf - 1);
        const int k0 = std::max(r.lo.z(), o.z()), k1 = std::min(r.hi.z(), o.z() + kLeaf - 1);
        const FloatLeaf* leaf = acc.probeConstLeaf(o);
        const float tile = leaf ? 0.0f : acc.getValue(o);
        for (int i = i0; i <= i1; ++i)
          for (int j = j0; j <= j1; ++j) {
            float* dst = r.v.data() + r.index(i, j, k0);
            if (leaf) {
              const float* src =
                  leaf->buffer().data() + (((i & 7) << 6) | ((j & 7) << 3) | (k0 & 7));
              std::copy(src, src + (k1 - k0 + 1), dst);
            } else {
              std::fill(dst, dst + (k1 - k0 + 1), tile);
            }
          }
      }
}

}  // namespace

Box3 SculptChange::bounds(double voxel_size) const {
  Box3 b;
  if (empty()) return b;
  b.extend((lo - Vec3i::Ones()).cast<double>() * voxel_size);
  b.extend((hi + Vec3i::Ones()).cast<double>() * voxel_size);
  return b;
}

struct SculptSession::State {
  SculptLimits limits;
  LevelSet start, published;
  double dx = 0;
  float background = 0;
  double band = 0;                         // voxels kept a true distance each side of the surface
  openvdb::FloatGrid::ConstPtr base_grid;  // the start's grid: snapshots make theirs from it
  openvdb::FloatGrid::Ptr grid;            // the working copy the dabs edit
  std::map<BlockCoord, std::shared_ptr<const FloatLeaf>> leaf_copies;  // as of the last snapshot
  std::set<BlockCoord> dirty_leaves, dirty_blocks;                     // since the last snapshot
  Vec3i active_lo, active_hi, surface_lo, surface_hi;  // voxels written since the last snapshot
  SculptChange change;
  long written = 0;
  bool finished = false;

  // The stroke under way.
  bool stroking = false;
  BrushSettings brush;
  Symmetry symmetry;
  openvdb::FloatGrid::Ptr stroke_base;  // grab, add, subtract: the field at the stroke's start
  openvdb::FloatGrid::Ptr spheres;      // add, subtract: the union of the stroke's spheres
  bool grab_started = false;
  Vec3 grab_start = Vec3::Zero();  // grab: the stroke's first centre (m, snapped)
  std::vector<GrabTrace> grab;  // per mirror image: what the last dab carried, over the box it wrote

  // Buffers kept from dab to dab.
  Region in, base, out, result, united, united_before, probe;
  std::vector<uint8_t> changed;
  RenormaliseScratch scratch;

  void reset_written() {
    active_lo = surface_lo = Vec3i::Constant(std::numeric_limits<int>::max());
    active_hi = surface_hi = Vec3i::Constant(std::numeric_limits<int>::min());
  }
  bool needs_base() const {
    return brush.brush == Brush::grab || brush.brush == Brush::add ||
           brush.brush == Brush::subtract;
  }
  DabKernel kernel_for(const Dab& d) const;
  double reach(const DabKernel& k) const;
  int margin(const DabKernel& k) const;
  void snap(const openvdb::FloatGrid& g, Vec3& c, double radius);
  long region_bound(const Dab& d, size_t image) const;
  void apply(const Dab& d, size_t image, const Vec3& grab_from);
  void write_back(const Vec3i& lo, const Vec3i& hi);
};

DabKernel SculptSession::State::kernel_for(const Dab& d) const {
  DabKernel k;
  k.brush = brush.brush;
  k.falloff = brush.falloff;
  k.centre = d.centre / dx;
  k.radius = brush.radius / dx;
  k.amplitude = dab_amplitude(brush, d.pressure) / dx;
  k.fraction = dab_fraction(brush, d.pressure);
  k.dx = dx;
  k.background = background;
  k.band = band;
  if (brush.brush == Brush::add || brush.brush == Brush::subtract) {
    k.sphere_radius = brush.strength * d.pressure * k.radius;
    k.blend = kSphereBlend * k.radius;
  }
  if (brush.brush == Brush::grab) k.grab_by = d.displacement / dx * (brush.strength * d.pressure);
  return k;
}

// Voxels beyond the brush that the renormalisation may change: two, or as far as the surface
// moves in one dab.
int SculptSession::State::margin(const DabKernel& k) const {
  const bool reaches_plane =
      k.brush == Brush::flatten || k.brush == Brush::pinch || k.brush == Brush::crease;
  return std::max(2,
                  int(std::ceil(k.amplitude + (reaches_plane ? k.fraction * k.radius : 0.0))) + 1);
}

// How far from its centre a dab may change voxels (voxels): its radius and margin; the spheres
// reach the band beyond themselves, so the band grows with them.
double SculptSession::State::reach(const DabKernel& k) const {
  if (k.brush == Brush::add || k.brush == Brush::subtract)
    return k.sphere_radius + std::max(k.blend, band) + margin(k);
  return k.radius + margin(k);
}

void SculptSession::State::snap(const openvdb::FloatGrid& g, Vec3& c, double radius) {
  const Vec3i r = Vec3i::Constant(int(std::ceil(radius)) + 3);
  const Vec3i at = c.array().floor().cast<int>();
  probe.reset(at - r, at + r);
  read_region(g.constTree(), probe);
  const double v = probe.sample(c, nullptr);
  if (!(std::abs(v) < std::min(double(background), radius * dx)))
    return;  // no surface within the radius
  Vec3 p = c;
  if (project_to_surface(probe, p, radius, dx)) c = p;
}

// An upper bound on the voxels the dab reads for this image, before snapping moves it.
long SculptSession::State::region_bound(const Dab& d, size_t image) const {
  const DabKernel k = kernel_for(d);
  const double slack = brush.snap_to_surface ? k.radius : 0;
  Vec3i lo, hi;
  sphere_box(k.centre, reach(k) + slack + kReadPad, lo, hi);
  if (brush.brush == Brush::grab) {
    const Region& last = grab[image].last;
    Vec3 from = k.centre;
    if (grab_started)
      from = mirror_point(grab_start, mirror_masks(symmetry)[image], symmetry.centre) / dx;
    for (const Vec3& c : {from, Vec3(from + k.grab_by)}) {
      Vec3i l2, h2;
      sphere_box(c, reach(k) + slack + kReadPad, l2, h2);
      extend(lo, hi, l2, h2);
    }
    if (last.hi.x() >= last.lo.x())
      extend(lo, hi, last.lo - Vec3i::Constant(kReadPad), last.hi + Vec3i::Constant(kReadPad));
  }
  return box_count(lo, hi);
}

void SculptSession::State::apply(const Dab& d, size_t image, const Vec3& grab_from) {
  DabKernel k = kernel_for(d);
  const bool spheres_brush = brush.brush == Brush::add || brush.brush == Brush::subtract;
  if (brush.brush == Brush::grab) k.centre = k.grab_from = grab_from / dx;
  const Vec3 c = k.centre;

  // The box the dab may write and, around it, the box it reads (stencils, projections).
  const int m = margin(k);
  Vec3i lo, hi;
  sphere_box(c, reach(k), lo, hi);
  if (brush.brush == Brush::grab) {
    Vec3i l2, h2;
    sphere_box(c + k.grab_by, k.radius + m, l2, h2);
    extend(lo, hi, l2, h2);
    const Region& last = grab[image].last;
    if (last.hi.x() >= last.lo.x()) extend(lo, hi, last.lo, last.hi);  // restore what it moved
  }
  const Vec3i pad = Vec3i::Constant(kReadPad);
  const Vec3i rlo = lo - pad, rhi = hi + pad;
  const long n = box_count(rlo, rhi);
  check(n <= limits.max_region_voxels,
        "sculpt: a dab would read " + std::to_string(n) + " voxels (limit " +
            std::to_string(limits.max_region_voxels) + "); use a smaller brush");

  in.reset(rlo, rhi);
  read_region(grid->constTree(), in);
  if (needs_base()) {
    base.reset(rlo, rhi);
    read_region(stroke_base->constTree(), base);
  }
  if (spheres_brush) {
    united.reset(lo, hi);
    read_region(spheres->constTree(), united);
    united_before = united;
  }
  const bool any = apply_dab(k, in, needs_base() ? &base : nullptr,
                             spheres_brush ? &united : nullptr,
                             brush.brush == Brush::grab ? &grab[image] : nullptr, lo, hi,
                             out, changed);
  if (spheres_brush) {
    auto acc = spheres->getAccessor();
    for (int i = lo.x(); i <= hi.x(); ++i)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int l = lo.z(); l <= hi.z(); ++l)
          if (united.at(i, j, l) != united_before.at(i, j, l))
            acc.setValueOn(openvdb::Coord(i, j, l), united.at(i, j, l));
  }
  if (!any) return;
  dilate(in, changed, m, lo, hi);
  renormalise(k, out, changed, lo, hi, result, scratch);
  write_back(lo, hi);
}

// Writes the flagged voxels of `result` that differ from the grid's, leaf by leaf (a leaf is
// made only where a value changes), and records what changed.
void SculptSession::State::write_back(const Vec3i& lo, const Vec3i& hi) {
  auto acc = grid->getAccessor();
  const float dxf = float(dx);
  Vec3i clo = Vec3i::Constant(std::numeric_limits<int>::max()),
        chi = Vec3i::Constant(std::numeric_limits<int>::min());
  for (int bx = lo.x() >> 3; bx <= hi.x() >> 3; ++bx)
    for (int by = lo.y() >> 3; by <= hi.y() >> 3; ++by)
      for (int bz = lo.z() >> 3; bz <= hi.z() >> 3; ++bz) {
        const openvdb::Coord o(bx * kLeaf, by * kLeaf, bz * kLeaf);
        const int i0 = std::max(lo.x(), o.x()), i1 = std::min(hi.x(), o.x() + kLeaf - 1);
        const int j0 = std::max(lo.y(), o.y()), j1 = std::min(hi.y(), o.y() + kLeaf - 1);
        const int k0 = std::max(lo.z(), o.z()), k1 = std::min(hi.z(), o.z() + kLeaf - 1);
        FloatLeaf* leaf = nullptr;
        unsigned readers = 0;  // bit s: block (bx, by, bz) less the axes of s reads a changed voxel
        for (int i = i0; i <= i1; ++i)
          for (int j = j0; j <= j1; ++j)
            for (int l = k0; l <= k1; ++l) {
              const long at = in.index(i, j, l);
              if (!changed[size_t(at)]) continue;
              const float v = result.v[size_t(at)];
              if (v == in.v[size_t(at)]) continue;
              if (!leaf) leaf = acc.touchLeaf(o);
              const openvdb::Index off = openvdb::Index(((i & 7) << 6) | ((j & 7) << 3) | (l & 7));
              if (v >= background) {
                leaf->setValueOff(off, background);
              } else {
                leaf->setValueOn(off, v);
                active_lo = active_lo.cwiseMin(Vec3i(i, j, l));
                active_hi = active_hi.cwiseMax(Vec3i(i, j, l));
                if (v <= dxf) {
                  surface_lo = surface_lo.cwiseMin(Vec3i(i, j, l));
                  surface_hi = surface_hi.cwiseMax(Vec3i(i, j, l));
                }
              }
              clo = clo.cwiseMin(Vec3i(i, j, l));
              chi = chi.cwiseMax(Vec3i(i, j, l));
              ++written;
              // The table block holding the voxel, and, for a voxel on a low face of its block,
              // the blocks below that read it as padding.
              const int face = int((i & 7) == 0) | (int((j & 7) == 0) << 1) | (int((l & 7) == 0) << 2);
              for (int sub = face;; sub = (sub - 1) & face) {
                readers |= 1u << sub;
                if (sub == 0) break;
              }
            }
        if (!leaf) continue;
        dirty_leaves.insert({bx, by, bz});
        for (int sub = 0; sub < 8; ++sub)
          if (readers & (1u << sub)) dirty_blocks.insert({bx - (sub & 1), by - ((sub >> 1) & 1), bz - (sub >> 2)});
      }
  if ((chi.array() < clo.array()).any()) return;
  if (change.empty()) {
    change.lo = clo;
    change.hi = chi;
  } else {
    extend(change.lo, change.hi, clo, chi);
  }
}

SculptSession::SculptSession(const LevelSet& start, const SculptLimits& limits)
    : s_(std::make_unique<State>()) {
  check(start.valid(), "sculpt: the muscle has no level set");
  check(limits.max_radius_voxels > 0 && limits.max_region_voxels > 0,
        "sculpt: the limits must be positive");
  ensure_openvdb();
  State& s = *s_;
  s.limits = limits;
  s.start = s.published = start;
  s.dx = start.voxel_size();
  s.base_grid = start.impl().grid_ptr();
  s.grid = s.base_grid->deepCopy();
  s.background = s.grid->background();
  s.band = std::max(1.0, double(s.background) / s.dx);
  s.reset_written();
}

SculptSession::~SculptSession() = default;

void SculptSession::begin_stroke(const BrushSettings& brush, const Symmetry& symmetry) {
  State& s = *s_;
  check(!s.finished, "sculpt: the session is finished");
  check(!s.stroking, "sculpt: a stroke is already under way");
  check_settings(brush);
  check(brush.radius <= s.limits.max_radius_voxels * s.dx,
        "sculpt: the brush radius " + std::to_string(brush.radius) + " m is over " +
            std::to_string(long(s.limits.max_radius_voxels)) + " voxels");
  check(symmetry.centre.allFinite(), "sculpt: the symmetry centre is not finite");
  s.brush = brush;
  s.symmetry = symmetry;
  s.grab.assign(mirror_masks(symmetry).size(), GrabTrace{});
  s.grab_started = false;
  s.stroke_base.reset();
  s.spheres.reset();
  if (s.needs_base()) s.stroke_base = s.grid->deepCopy();
  if (brush.brush == Brush::add || brush.brush == Brush::subtract)
    s.spheres = openvdb::FloatGrid::create(std::numeric_limits<float>::max());
  s.stroking = true;
}

void SculptSession::dab(const Dab& d) {
  State& s = *s_;
  check(s.stroking, "sculpt: a dab outside a stroke (call begin_stroke first)");
  check(d.centre.allFinite() && d.displacement.allFinite(),
        "sculpt: the dab's centre or displacement is not finite");
  check(d.pressure > 0 && d.pressure <= 1,
        "sculpt: the pressure must be within (0, 1], got " + std::to_string(d.pressure));
  // The dab's centre onto the surface (the stroke's starting one for the brushes that build on
  // it; for grab, the stroke's first centre only). Its mirror images are mirrored from the
  // snapped centre, as Blender's symmetry mirrors the stroke, so mirrored strokes on a
  // symmetric shape give mirrored voxels exactly.
  // Refuse before anything changes (or is allocated); the bound allows for the snap.
  const std::vector<Dab> unsnapped = mirrored(d, s.symmetry);
  for (size_t i = 0; i < unsnapped.size(); ++i) {
    const long n = s.region_bound(unsnapped[i], i);
    check(n <= s.limits.max_region_voxels,
          "sculpt: a dab of radius " + std::to_string(s.brush.radius) + " m would read about " +
              std::to_string(n) + " voxels (limit " + std::to_string(s.limits.max_region_voxels) +
              "); use a smaller brush");
  }
  Dab primary = d;
  const double radius = s.brush.radius / s.dx;
  if (s.brush.brush == Brush::grab) {
    if (!s.grab_started) {
      Vec3 c = d.centre / s.dx;
      if (s.brush.snap_to_surface) s.snap(*s.stroke_base, c, radius);
      s.grab_start = c * s.dx;
      s.grab_started = true;
    }
  } else if (s.brush.snap_to_surface) {
    Vec3 c = d.centre / s.dx;
    s.snap(
        s.brush.brush == Brush::add || s.brush.brush == Brush::subtract ? *s.stroke_base : *s.grid,
        c, radius);
    primary.centre = c * s.dx;
  }
  const std::vector<Dab> images = mirrored(primary, s.symmetry);
  const std::vector<int> masks = mirror_masks(s.symmetry);
  for (size_t i = 0; i < images.size(); ++i)
    s.apply(images[i], i, mirror_point(s.grab_start, masks[i], s.symmetry.centre));
}

void SculptSession::dabs(const std::vector<Dab>& ds) {
  for (const Dab& d : ds) dab(d);
}

void SculptSession::end_stroke() {
  State& s = *s_;
  s.stroking = false;
  s.stroke_base.reset();
  s.spheres.reset();
}

bool SculptSession::in_stroke() const { return s_->stroking; }

LevelSet SculptSession::publish() {
  State& s = *s_;
  check(!s.finished, "sculpt: the session is finished");
  if (s.dirty_blocks.empty() && s.dirty_leaves.empty()) return s.published;
  const auto& tree = s.grid->constTree();
  for (const BlockCoord& b : s.dirty_leaves) {
    const FloatLeaf* leaf =
        tree.probeConstLeaf(openvdb::Coord(b[0] * kLeaf, b[1] * kLeaf, b[2] * kLeaf));
    if (leaf) s.leaf_copies[b] = std::make_shared<const FloatLeaf>(*leaf);
  }
  auto delta = std::make_shared<GridDelta>();
  delta->base = s.base_grid;
  delta->leaves.reserve(s.leaf_copies.size());
  for (const auto& [b, leaf] : s.leaf_copies) delta->leaves.push_back(leaf);
  const std::vector<BlockCoord> dirty(s.dirty_blocks.begin(), s.dirty_blocks.end());
  auto impl =
      std::make_shared<LevelSet::Impl>(s.published.impl(), *s.grid, dirty, std::move(delta));
  // Bounds grow with what was written (they never shrink during a session).
  if (s.active_hi.x() >= s.active_lo.x()) {
    impl->bounds.extend(s.active_lo.cast<double>() * s.dx);
    impl->bounds.extend(s.active_hi.cast<double>() * s.dx);
  }
  if (s.surface_hi.x() >= s.surface_lo.x()) {
    impl->surface.extend((s.surface_lo - Vec3i::Ones()).cast<double>() * s.dx);
    impl->surface.extend((s.surface_hi + Vec3i::Ones()).cast<double>() * s.dx);
  }
  s.published = LevelSet::from_impl(impl);
  s.dirty_blocks.clear();
  s.dirty_leaves.clear();
  s.reset_written();
  return s.published;
}

SculptChange SculptSession::take_change() {
  SculptChange c = s_->change;
  s_->change = SculptChange{};
  return c;
}

LevelSet SculptSession::finish() {
  State& s = *s_;
  check(!s.finished, "sculpt: the session is finished");
  end_stroke();
  s.finished = true;
  s.grid->tree().prune();
  bool surface = false;
  for (auto it = s.grid->cbeginValueOn(); it && !surface; ++it) surface = *it <= 0;
  check(surface, "sculpt: the strokes leave nothing of the muscle");
  return wrap_grid(s.grid);
}

const LevelSet& SculptSession::start() const { return s_->start; }
double SculptSession::voxel_size() const { return s_->dx; }
long SculptSession::voxels_written() const { return s_->written; }

}  // namespace leman::implicit
