// The union query's data for one level set: its values cut into 8^3 blocks of interpolation
// stencils, held in slots of a BlockStore. The tables of one sculpting session share a store, so a
// snapshot's table copies only its entries and the blocks a sculpt changed. No OpenVDB here.
#pragma once
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "core/kernel.h"

namespace leman::implicit {

/// Block coordinates: a voxel's index shifted right by BlockTable::kLog on each axis.
using BlockCoord = std::array<int, 3>;

/// Fixed-capacity storage of block slots (BlockTable::kStride floats each) for the tables of one
/// lineage of level sets (a sculpt session's snapshots). Values never move, so a table addresses
/// them by 32-bit offsets from one base; slots are reference counted by the tables using them and
/// recycled when the last one is destroyed. Taking slots is for one thread (the sculpting one);
/// releasing them is safe from any thread (a snapshot may die on the simulation's).
class BlockStore {
 public:
  /// Reserves `capacity` slots; memory is committed only for the slots written.
  explicit BlockStore(size_t capacity);
  BlockStore(const BlockStore&) = delete;
  BlockStore& operator=(const BlockStore&) = delete;

  size_t capacity() const { return capacity_; }
  const float* data() const { return values_.get(); }
  float* data() { return values_.get(); }
  /// A free slot's first float, its reference count one (the caller's), or -1 when full.
  long take();
  /// The permanent slot whose every value is `value` (made on first use), or -1 when full.
  long constant(float value);
  void retain(uint32_t first);
  void release(uint32_t first);
  /// Slots neither free nor never used.
  size_t used() const;
  /// Slots that take() can still hand out.
  size_t available() const;

 private:
  size_t capacity_;
  std::unique_ptr<float[]> values_;
  std::unique_ptr<std::atomic<uint32_t>[]> refs_;
  mutable std::mutex mutex_;
  std::vector<uint32_t> free_;  // slot numbers
  size_t next_ = 0;             // first slot never handed out
  std::map<float, uint32_t> constants_;
};

/// Where a table's values come from, block by block: the 8^3 values of the leaf at block
/// (bx, by, bz) (x major, z minor), or null and the one value of the tile or background there.
class BlockSource {
 public:
  virtual ~BlockSource() = default;
  virtual const float* leaf(int bx, int by, int bz, float& value) const = 0;
  /// Blocks holding every leaf and every tile that is not the background (inclusive); false
  /// when there is none.
  virtual bool extent(BlockCoord& lo, BlockCoord& hi) const = 0;
  virtual float background() const = 0;
};

/// The level set cut into 8^3 blocks of stencil bases. Each block keeps its own values plus one
/// layer of its +x, +y and +z neighbours', laid out so that the 2x2x2 stencil of any base is
/// eight consecutive floats: for each (x, y) column of bases, for z = 0 .. 8, the four values
/// (x, y, z), (x+1, y, z), (x, y+1, z), (x+1, y+1, z). A stencil is then one 32-byte read that
/// lies in one cache line three times in four, with no edge case at the block's faces. Each block
/// also keeps a lower bound on what the stencils of each of its eight 4^3 sub-cells of bases
/// interpolate: the least value they read (the interpolant is a convex combination of its
/// corners), less 2^-16 of the largest magnitude they read, which covers the rounding of the
/// interpolation in single precision. One table read gives a union query both a bound, which may
/// rule the muscle out before any value is read, and the values to sample if not. A table never
/// changes once built: a sculpt makes a new one (the patch constructor) sharing the slots of the
/// blocks it did not touch.
class BlockTable {
 public:
  static constexpr int kLog = 3, kDim = 1 << kLog, kPad = kDim + 1;
  /// Floats from one (x, y) column of stencils to the next: nine z layers of four values.
  static constexpr int kColumn = 4 * kPad;
  /// Floats in one block's slot: 8 x 8 columns, a whole number of 64-byte lines.
  static constexpr int kStride = kDim * kDim * kColumn;
  struct Entry {
    uint32_t first;  ///< index in values() of the block's first stencil
    float lower[8];  ///< lower bound over the stencils of each sub-cell (see sub_cell)
  };

  BlockTable() = default;
  BlockTable(const BlockTable&) = delete;
  BlockTable& operator=(const BlockTable&) = delete;
  ~BlockTable();
  /// Every block of `source`, in a store of its own sized to fit.
  explicit BlockTable(const BlockSource& source);
  /// `previous` with the blocks `dirty` read anew from `source` (and the table grown to hold
  /// them): the other blocks share previous's slots. When previous's store is full the blocks are
  /// copied into a new, larger store. Blocks of `dirty` may repeat.
  BlockTable(const BlockTable& previous, const BlockSource& source,
             const std::vector<BlockCoord>& dirty);

  /// Index in entries() of the block holding stencil base (x, y, z), or -1 outside the table,
  /// where every value a stencil reads is the background.
  LEMAN_INLINE long index(int x, int y, int z) const {
    const unsigned bx = unsigned((x >> kLog) - origin_[0]);
    const unsigned by = unsigned((y >> kLog) - origin_[1]);
    const unsigned bz = unsigned((z >> kLog) - origin_[2]);
    if (bx >= blocks_[0] || by >= blocks_[1] || bz >= blocks_[2]) return -1;
    return long((size_t(bx) * blocks_[1] + by) * blocks_[2] + bz);
  }
  /// Offset of stencil base (x, y, z) in its block's values.
  static LEMAN_INLINE int offset(int x, int y, int z) {
    return ((x & 7) * kDim + (y & 7)) * kColumn + 4 * (z & 7);
  }
  /// Which 4^3 sub-cell of its block base (x, y, z) lies in.
  static LEMAN_INLINE int sub_cell(int x, int y, int z) {
    return ((x & 4) >> 0) | ((y & 4) >> 1) | ((z & 4) >> 2);
  }

  /// The stencil around index point (x, y, z): its block's entry, its first corner and the
  /// point's fractions in it. False outside the table.
  struct Stencil {
    const Entry* entry;
    const float* corner;
    int sub;
    float u, v, w;
  };
  LEMAN_INLINE bool find(double x, double y, double z, Stencil& s) const {
    const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
    const int cx = int(fx), cy = int(fy), cz = int(fz);
    const long e = index(cx, cy, cz);
    if (e < 0) return false;
    s.entry = &entries_[size_t(e)];
    s.corner = values_ + s.entry->first + offset(cx, cy, cz);
    s.sub = sub_cell(cx, cy, cz);
    s.u = float(x - fx);
    s.v = float(y - fy);
    s.w = float(z - fz);
    return true;
  }
  /// The eight corners of the stencil based at voxel (x, y, z) (trilinear_at's order), or null
  /// outside the table (every corner is then the background).
  LEMAN_INLINE const float* stencil(int x, int y, int z) const {
    const long e = index(x, y, z);
    return e < 0 ? nullptr : values_ + entries_[size_t(e)].first + offset(x, y, z);
  }
  /// The value of voxel (x, y, z).
  LEMAN_INLINE float voxel(int x, int y, int z) const {
    const float* s = stencil(x, y, z);
    return s ? s[0] : outside_;
  }

  /// Whether block (bx, by, bz) (voxel >> 3) has values of its own (else it is one constant).
  bool stored(int bx, int by, int bz) const {
    const long e = index(bx * kDim, by * kDim, bz * kDim);  // block coordinates may be negative
    return e >= 0 && own_[size_t(e)];
  }
  float outside() const { return outside_; }
  /// Blocks stored with their own values (the rest share one constant block per value).
  size_t stored_blocks() const { return stored_; }
  /// Bytes the table holds.
  size_t memory_bytes() const { return entries_.size() * sizeof(Entry) + stored_ * kStride * sizeof(float); }
  /// Whether `other` keeps its blocks in the same store as this table.
  bool shares_store(const BlockTable& other) const { return store_ && store_ == other.store_; }
  /// Blocks of this table whose values are the very slot `other` uses for the same block.
  size_t shared_blocks(const BlockTable& other) const;
  /// Slots in use in this table's store (by it and the tables sharing the store).
  size_t store_slots_used() const { return store_ ? store_->used() : 0; }
  /// The layout, for kernels that compute indices themselves: block coordinates (voxel >> 3) of
  /// entry 0 and the table's extent in blocks along each axis, x major.
  int origin(int axis) const { return origin_[axis]; }
  unsigned blocks(int axis) const { return blocks_[axis]; }
  const Entry* entries() const { return entries_.data(); }
  const float* values() const { return values_; }

 private:
  int origin_[3] = {0, 0, 0};
  unsigned blocks_[3] = {0, 0, 0};
  std::vector<Entry> entries_;
  std::vector<bool> own_;  // entries whose block has a slot of its own (released with the table)
  std::shared_ptr<BlockStore> store_;
  const float* values_ = nullptr;  // store_->data()
  size_t stored_ = 0;
  float outside_ = 0;
};

class LevelSet;
/// The block table of a level set: what union queries and the chunked mesher read.
const BlockTable& block_table(const LevelSet& level_set);

}  // namespace leman::implicit
