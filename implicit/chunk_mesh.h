// A muscle's triangle mesh kept per 8^3 block of its level set, so that a sculpt re-meshes only
// the blocks it touched. Surface nets: a vertex in each cell the surface crosses, at the mean of
// the crossings on its edges, and a quad around each crossed edge. Reads the level set's block
// table only (no grid needed, so a sculpt snapshot meshes without making its grid).
#pragma once
#include <map>
#include <vector>

#include "implicit/block_table.h"
#include "implicit/level_set.h"
#include "implicit/sculpt_session.h"

namespace leman::implicit {

class ChunkedMesh {
 public:
  ChunkedMesh() = default;
  /// Meshes every block of `level_set` at `iso` (m).
  explicit ChunkedMesh(const LevelSet& level_set, double iso = 0.0);
  /// Re-meshes the blocks whose triangles `change` may alter, from `level_set` (a snapshot of
  /// the same level set taken after the change).
  void update(const LevelSet& level_set, const SculptChange& change);
  /// The whole mesh in the level set's frame: vertices shared across blocks (a closed surface
  /// is watertight), triangles facing outward, each quad split along its shorter diagonal.
  void assemble(Positions& vertices, Triangles& triangles) const;
  size_t blocks() const { return chunks_.size(); }
  size_t triangles() const;
  /// Blocks meshed by the constructor or the last update.
  size_t last_meshed() const { return last_meshed_; }

 private:
  struct Chunk {
    std::vector<float> positions;  // 3 per vertex of the block's own cells (m)
    std::vector<int16_t> own;      // 512: the vertex of own cell (x, y, z), or -1
    std::vector<uint16_t>
        corners;  // 3 per triangle: cells (x+1)*81 + (y+1)*9 + (z+1), x, y, z in -1 .. 7
  };
  void mesh_block(const BlockTable& table, const BlockCoord& b);
  std::map<BlockCoord, Chunk> chunks_;
  double dx_ = 0, iso_ = 0;
  size_t last_meshed_ = 0;
};

}  // namespace leman::implicit
