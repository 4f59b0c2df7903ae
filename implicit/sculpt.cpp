// OpenVDB side of sculpting and sidecar files.
#include "implicit/sculpt.h"

#include <openvdb/io/Stream.h>
#include <openvdb/tools/GridOperators.h>
#include <openvdb/tools/LevelSetRebuild.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "implicit/sculpt_session.h"
#include "core/files.h"
#include "implicit/vdb_impl.h"

namespace leman::implicit {
namespace {

// A true signed distance with a filled interior, from any grid whose zero level is the surface.
openvdb::FloatGrid::Ptr rebuild(const openvdb::FloatGrid& g, double dx, double band) {
  auto out =
      openvdb::tools::levelSetRebuild(g, 0.0f, float(band / dx), std::numeric_limits<float>::max());
  out->setGridClass(openvdb::GRID_LEVEL_SET);
  return out;
}

}  // namespace

LevelSet sculpt(const LevelSet& in, const BrushStroke& s) {
  check(in.valid(), "sculpt: the muscle has no level set");
  BrushSettings b;
  b.brush = s.brush;
  b.radius = s.radius;
  b.strength = s.strength;
  b.falloff = s.falloff;
  b.snap_to_surface = s.snap_to_surface;
  SculptSession session(in);
  session.begin_stroke(b);
  session.dab({s.centre, Vec3::Zero(), 1.0});
  session.end_stroke();
  return session.finish();
}

LevelSet with_band(const LevelSet& in, double band) {
  // OpenVDB keeps the band as a float (its half-width in voxels times the voxel), a few 1e-10 m
  // short of the double it was built from: a band that short is the band asked for. Rebuilding
  // it anyway remade every sculpted muscle from its mesh whenever it was read (each `leman`
  // command, each stroke after the first), which moved its whole surface inwards by a fiftieth
  // of a voxel (2.2 cm^3 of the arm's biceps) and undid the promise that a stroke changes only
  // the voxels it reaches.
  if (in.exterior_width() >= band - 1e-3 * in.voxel_size()) return in;
  return wrap_grid(rebuild(in.impl().grid(), in.voxel_size(), band));
}

bool identical(const LevelSet& a, const LevelSet& b) {
  if (!a.valid() || !b.valid()) return a.valid() == b.valid();
  const auto& ga = a.impl().grid();
  const auto& gb = b.impl().grid();
  if (ga.voxelSize() != gb.voxelSize() || ga.background() != gb.background()) return false;
  if (ga.activeVoxelCount() != gb.activeVoxelCount()) return false;
  auto acc = gb.getConstAccessor();
  for (auto it = ga.cbeginValueOn(); it; ++it)
    if (!acc.isValueOn(it.getCoord()) || acc.getValue(it.getCoord()) != *it) return false;
  return true;
}

double mean_abs_curvature(const LevelSet& ls) {
  const auto& g = ls.impl().grid();
  auto k = openvdb::tools::meanCurvature(g);
  auto ka = k->getConstAccessor();
  const double dx = ls.voxel_size();
  double sum = 0;
  long n = 0;
  for (auto it = g.cbeginValueOn(); it; ++it) {
    if (std::abs(*it) > dx) continue;
    sum += std::abs(ka.getValue(it.getCoord()));
    ++n;
  }
  return n ? sum / double(n) : 0.0;
}

std::string vdb_bytes(const std::map<std::string, LevelSet>& sets, const std::string& name) {
  ensure_openvdb();
  openvdb::GridPtrVec grids;
  for (const auto& [grid_name, ls] : sets) {
    check(ls.valid(), name + ": level set '" + grid_name + "' is empty");
    auto g = ls.impl().grid().deepCopy();
    g->setName(grid_name);
    grids.push_back(g);
  }
  std::ostringstream out;
  try {
    openvdb::io::Stream(out).write(grids);
  } catch (const std::exception& e) {
    throw Error(name + ": cannot write level sets (" + e.what() + ")");
  }
  return std::move(out).str();
}

void write_vdb(const std::string& path, const std::map<std::string, LevelSet>& sets) {
  write_file_atomic(path, vdb_bytes(sets, path));  // a temporary beside it, fsync, rename
}

namespace {

// A level set a sidecar may hold: a pure scale of the index space (the muscle frame is the
// scene's), a plausible voxel, a finite positive band, finite values everywhere, within reach.
void check_sidecar_grid(const openvdb::FloatGrid& grid, const std::string& where) {
  const auto vs = grid.voxelSize();
  check(vs[0] > 0 && vs[0] == vs[1] && vs[1] == vs[2], where + " does not have cubic voxels");
  const double dx = vs[0];
  check(dx >= 1e-4 && dx <= 1.0, where + ": a voxel of " + std::to_string(dx) + " m is outside [0.0001, 1] m");
  const auto& t = grid.transform();
  const openvdb::Mat4d m = t.baseMap()->getAffineMap()->getMat4();
  bool scale = t.isLinear();
  for (int r = 0; r < 4 && scale; ++r)
    for (int c = 0; c < 4 && scale; ++c)
      scale = std::abs(m(r, c) - (r != c ? 0.0 : r == 3 ? 1.0 : dx)) <= 1e-9 * std::max(1.0, dx);
  check(scale, where + ": its transform is not a plain voxel scale (LEMAN places muscles itself)");
  const float bg = grid.background();
  check(std::isfinite(bg) && bg > 0, where + ": its background (exterior band) " + std::to_string(bg) +
                                         " is not a positive finite distance");
  for (auto it = grid.cbeginValueAll(); it; ++it)
    if (!std::isfinite(*it)) {
      const auto c = it.getCoord();
      throw Error(where + ": the value at voxel (" + std::to_string(c.x()) + ", " + std::to_string(c.y()) + ", " +
                  std::to_string(c.z()) + ") is not finite; the sidecar is damaged");
    }
  const auto bb = grid.evalActiveVoxelBoundingBox();
  for (int a = 0; a < 3; ++a)
    check(std::abs(double(bb.min()[a]) * dx) <= 1e4 && std::abs(double(bb.max()[a]) * dx) <= 1e4,
          where + ": its voxels reach more than 10 km from the muscle's centre");
}

}  // namespace

std::map<std::string, LevelSet> parse_vdb(const std::string& bytes, const std::string& name) {
  ensure_openvdb();
  std::map<std::string, LevelSet> out;
  try {
    std::istringstream in(bytes);
    openvdb::io::Stream file(in, false);  // no delayed loading: everything is read now
    const openvdb::GridPtrVecPtr grids = file.getGrids();
    check(grids != nullptr, name + ": holds no grids");
    for (const auto& base : *grids) {
      const std::string where = name + ": grid '" + excerpt(base->getName()) + "'";
      auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
      check(grid != nullptr, where + " is not a float grid");
      check(grid->getGridClass() == openvdb::GRID_LEVEL_SET, where + " is not a level set");
      check_sidecar_grid(*grid, where);
      try {
        out[base->getName()] = wrap_grid(grid);
      } catch (const Error& e) {
        throw Error(where + ": " + e.what());
      }
    }
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(name + ": not a readable .vdb file (" + excerpt(e.what(), 200) + ")");
  }
  return out;
}

std::map<std::string, LevelSet> read_vdb(const std::string& path) { return parse_vdb(read_file(path), path); }

}  // namespace leman::implicit
