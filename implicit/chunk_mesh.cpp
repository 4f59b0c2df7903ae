// Surface nets over a level set's block table, one 8^3 block at a time.
#include "implicit/chunk_mesh.h"

#include <array>

#include "core/error.h"

namespace leman::implicit {
namespace {

constexpr int kCells = 9;  // cells -1 .. 7 along each axis: the block's own and the layer below

int cell_code(int x, int y, int z) { return ((x + 1) * kCells + (y + 1)) * kCells + (z + 1); }

// The surface-nets vertex of a cell from its eight corners (trilinear_at's order: bit 0 is x,
// bit 1 y, bit 2 z), as an offset in the cell: the mean of the crossings on its edges. False
// when the surface does not cross it.
bool cell_vertex(const float* s, float iso, float at[3]) {
  int inside = 0;
  for (int n = 0; n < 8; ++n) inside |= int(s[n] < iso) << n;
  if (inside == 0 || inside == 255) return false;
  float sum[3] = {0, 0, 0};
  int count = 0;
  for (int n = 0; n < 8; ++n)
    for (int a = 0; a < 3; ++a) {
      const int bit = 1 << a, m = n | bit;
      if ((n & bit) || !(((inside >> n) ^ (inside >> m)) & 1)) continue;
      const float t = (iso - s[n]) / (s[m] - s[n]);
      for (int b = 0; b < 3; ++b) sum[b] += b == a ? t : float((n >> b) & 1);
      ++count;
    }
  for (int b = 0; b < 3; ++b) at[b] = sum[b] / float(count);
  return true;
}

}  // namespace

ChunkedMesh::ChunkedMesh(const LevelSet& level_set, double iso)
    : dx_(level_set.voxel_size()), iso_(iso) {
  const BlockTable& t = block_table(level_set);
  for (unsigned x = 0; x < t.blocks(0); ++x)
    for (unsigned y = 0; y < t.blocks(1); ++y)
      for (unsigned z = 0; z < t.blocks(2); ++z)
        mesh_block(t, {t.origin(0) + int(x), t.origin(1) + int(y), t.origin(2) + int(z)});
  last_meshed_ = chunks_.size();
}

void ChunkedMesh::update(const LevelSet& level_set, const SculptChange& change) {
  last_meshed_ = 0;
  if (change.empty()) return;
  check(level_set.voxel_size() == dx_, "mesh: the level set's voxel size differs from the mesh's");
  const BlockTable& t = block_table(level_set);
  // Cells with a changed corner have min corners lo - 1 .. hi; the edges whose quads use them
  // start at lo - 1 .. hi + 1.
  const Eigen::Vector3i b0 =
      (change.lo - Eigen::Vector3i::Ones()).unaryExpr([](int v) { return v >> 3; });
  const Eigen::Vector3i b1 =
      (change.hi + Eigen::Vector3i::Ones()).unaryExpr([](int v) { return v >> 3; });
  for (int x = b0.x(); x <= b1.x(); ++x)
    for (int y = b0.y(); y <= b1.y(); ++y)
      for (int z = b0.z(); z <= b1.z(); ++z) {
        mesh_block(t, {x, y, z});
        ++last_meshed_;
      }
}

void ChunkedMesh::mesh_block(const BlockTable& t, const BlockCoord& b) {
  if (!t.stored(b[0], b[1], b[2])) {  // one constant value: no surface in it
    chunks_.erase(b);
    return;
  }
  const int ox = b[0] * 8, oy = b[1] * 8, oz = b[2] * 8;
  const float iso = float(iso_);
  // Every cell's vertex, the layer below included (those belong to the neighbouring blocks,
  // which compute the very same ones; here they shape the split of the quads).
  std::array<float, kCells * kCells * kCells * 3> pos;
  std::array<bool, kCells * kCells * kCells> has{};
  for (int x = -1; x < 8; ++x)
    for (int y = -1; y < 8; ++y)
      for (int z = -1; z < 8; ++z) {
        const float* s = t.stencil(ox + x, oy + y, oz + z);
        float at[3];
        const int c = cell_code(x, y, z);
        if (!s || !cell_vertex(s, iso, at)) continue;
        has[size_t(c)] = true;
        pos[size_t(3 * c)] = float((ox + x + at[0]) * dx_);
        pos[size_t(3 * c + 1)] = float((oy + y + at[1]) * dx_);
        pos[size_t(3 * c + 2)] = float((oz + z + at[2]) * dx_);
      }
  Chunk ch;
  ch.own.assign(512, -1);
  for (int x = 0; x < 8; ++x)
    for (int y = 0; y < 8; ++y)
      for (int z = 0; z < 8; ++z) {
        const int c = cell_code(x, y, z);
        if (!has[size_t(c)]) continue;
        ch.own[size_t((x << 6) | (y << 3) | z)] = int16_t(ch.positions.size() / 3);
        ch.positions.insert(ch.positions.end(), pos.begin() + 3 * c, pos.begin() + 3 * c + 3);
      }
  // A quad around each crossed edge from a voxel of the block, facing from inside to outside.
  const auto d2 = [&](int p, int q) {
    float s = 0;
    for (int a = 0; a < 3; ++a)
      s += (pos[size_t(3 * p + a)] - pos[size_t(3 * q + a)]) *
           (pos[size_t(3 * p + a)] - pos[size_t(3 * q + a)]);
    return s;
  };
  for (int x = 0; x < 8; ++x)
    for (int y = 0; y < 8; ++y)
      for (int z = 0; z < 8; ++z) {
        const float* s = t.stencil(ox + x, oy + y, oz + z);
        if (!s) continue;
        const int v[3] = {x, y, z};
        for (int a = 0; a < 3; ++a) {
          const bool in0 = s[0] < iso, in1 = s[1 << a] < iso;
          if (in0 == in1) continue;
          // The cells around the edge, counter-clockwise about +a (b, c follow a cyclically).
          const int bb = (a + 1) % 3, cc = (a + 2) % 3;
          int q[4][3];
          for (int n = 0; n < 4; ++n) {
            for (int e = 0; e < 3; ++e) q[n][e] = v[e];
            if (n == 1 || n == 2) --q[n][bb];
            if (n == 2 || n == 3) --q[n][cc];
          }
          int code[4];
          bool ok = true;
          for (int n = 0; n < 4; ++n) {
            code[n] = cell_code(q[n][0], q[n][1], q[n][2]);
            ok = ok && has[size_t(code[n])];
          }
          if (!ok) continue;
          if (!in0) std::swap(code[1], code[3]);  // outside at v: the surface faces -a
          const int tri[2][3] = {{code[0], code[1], code[2]}, {code[0], code[2], code[3]}};
          const int alt[2][3] = {{code[0], code[1], code[3]}, {code[1], code[2], code[3]}};
          const auto& use = d2(code[0], code[2]) <= d2(code[1], code[3]) ? tri : alt;
          for (const auto& t3 : use)
            for (int e : t3) ch.corners.push_back(uint16_t(e));
        }
      }
  if (ch.positions.empty() && ch.corners.empty()) {
    chunks_.erase(b);
  } else {
    chunks_[b] = std::move(ch);
  }
}

size_t ChunkedMesh::triangles() const {
  size_t n = 0;
  for (const auto& [b, c] : chunks_) n += c.corners.size() / 3;
  return n;
}

void ChunkedMesh::assemble(Positions& vertices, Triangles& triangles) const {
  // Each vertex belongs to the block of its cell; a block's triangles reach into the blocks
  // below it (x, y or z one less) for the cells of its lower layer.
  std::map<BlockCoord, long> first;
  long nv = 0, nt = 0;
  for (const auto& [b, c] : chunks_) {
    first[b] = nv;
    nv += long(c.positions.size() / 3);
    nt += long(c.corners.size() / 3);
  }
  vertices.resize(nv, 3);
  triangles.resize(nt, 3);
  long t = 0;
  for (const auto& [b, c] : chunks_) {
    const long f = first.at(b);
    for (size_t i = 0; i < c.positions.size() / 3; ++i)
      vertices.row(f + long(i)) =
          Vec3(c.positions[3 * i], c.positions[3 * i + 1], c.positions[3 * i + 2]);
    const Chunk* owner[8];
    long owner_first[8];
    for (int n = 0; n < 8; ++n) {
      const BlockCoord nb{b[0] - (n >> 2), b[1] - ((n >> 1) & 1), b[2] - (n & 1)};
      const auto it = chunks_.find(nb);
      owner[n] = it == chunks_.end() ? nullptr : &it->second;
      owner_first[n] = it == chunks_.end() ? 0 : first.at(nb);
    }
    for (size_t i = 0; i < c.corners.size(); i += 3) {
      bool ok = true;
      for (int e = 0; e < 3; ++e) {
        const int code = c.corners[i + size_t(e)];
        const int x = code / 81 - 1, y = (code / 9) % 9 - 1, z = code % 9 - 1;
        const int n = (int(x < 0) << 2) | (int(y < 0) << 1) | int(z < 0);
        const int idx =
            owner[n] ? owner[n]->own[size_t(((x & 7) << 6) | ((y & 7) << 3) | (z & 7))] : -1;
        ok = ok && idx >= 0;  // a neighbour meshed from the same snapshot always has it
        triangles(t, e) = int(owner_first[n] + idx);
      }
      t += ok ? 1 : 0;
    }
  }
  triangles.conservativeResize(t, 3);
}

}  // namespace leman::implicit
