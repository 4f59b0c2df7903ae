// OpenVDB side of sculpting and sidecar files.
#include "implicit/sculpt.h"

#include <openvdb/io/File.h>
#include <openvdb/tools/GridOperators.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "core/error.h"
#include "implicit/sculpt_session.h"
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
  if (in.exterior_width() >= band - 1e-12) return in;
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

void write_vdb(const std::string& path, const std::map<std::string, LevelSet>& sets) {
  ensure_openvdb();
  openvdb::GridPtrVec grids;
  for (const auto& [name, ls] : sets) {
    check(ls.valid(), path + ": level set '" + name + "' is empty");
    auto g = ls.impl().grid().deepCopy();
    g->setName(name);
    grids.push_back(g);
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  try {
    openvdb::io::File file(tmp);
    file.write(grids);
    file.close();
  } catch (const std::exception& e) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot write level sets (" + e.what() + ")");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot move the written file into place");
  }
}

std::map<std::string, LevelSet> read_vdb(const std::string& path) {
  ensure_openvdb();
  std::map<std::string, LevelSet> out;
  try {
    openvdb::io::File file(path);
    file.open(false);  // no delayed loading: read everything now, so a bad file fails here
    for (auto it = file.beginName(); it != file.endName(); ++it) {
      auto base = file.readGrid(it.gridName());
      auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
      check(grid != nullptr, path + ": grid '" + it.gridName() + "' is not a float grid");
      check(grid->getGridClass() == openvdb::GRID_LEVEL_SET,
            path + ": grid '" + it.gridName() + "' is not a level set");
      const auto vs = grid->voxelSize();
      check(vs[0] > 0 && vs[0] == vs[1] && vs[1] == vs[2],
            path + ": grid '" + it.gridName() + "' does not have cubic voxels");
      out[it.gridName()] = wrap_grid(grid);
    }
    file.close();
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(path + ": not a readable .vdb file (" + e.what() + ")");
  }
  return out;
}

}  // namespace leman::implicit
