// Building and patching block tables, and the slot store their blocks live in.
#include "implicit/block_table.h"

#include <algorithm>
#include <cstring>
#include <set>

#include "core/error.h"
#include "core/memory.h"

namespace leman::implicit {

// --- BlockStore ---

BlockStore::BlockStore(size_t capacity) : capacity_(capacity) {
  // Entries and the union query's kernels address values with 32-bit offsets.
  check(double(capacity) * BlockTable::kStride < 2147483647.0,
        "level set: too many blocks for the block table (" + std::to_string(capacity) + ")");
  // Not value-initialised: the pages of slots never written are never committed.
  values_.reset(new float[std::max<size_t>(capacity, 1) * BlockTable::kStride]);
  refs_.reset(new std::atomic<uint32_t>[std::max<size_t>(capacity, 1)]);
}

long BlockStore::take() {
  std::lock_guard<std::mutex> lock(mutex_);
  uint32_t slot;
  if (!free_.empty()) {
    slot = free_.back();
    free_.pop_back();
  } else if (next_ < capacity_) {
    slot = uint32_t(next_++);
  } else {
    return -1;
  }
  refs_[slot].store(1, std::memory_order_relaxed);
  return long(slot) * BlockTable::kStride;
}

long BlockStore::constant(float value) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (const auto it = constants_.find(value); it != constants_.end())
    return long(it->second) * BlockTable::kStride;
  uint32_t slot;
  if (!free_.empty()) {
    slot = free_.back();
    free_.pop_back();
  } else if (next_ < capacity_) {
    slot = uint32_t(next_++);
  } else {
    return -1;
  }
  refs_[slot].store(1, std::memory_order_relaxed);  // the store's own reference: never released
  std::fill_n(values_.get() + size_t(slot) * BlockTable::kStride, BlockTable::kStride, value);
  constants_.emplace(value, slot);
  return long(slot) * BlockTable::kStride;
}

void BlockStore::retain(uint32_t first) {
  refs_[first / BlockTable::kStride].fetch_add(1, std::memory_order_relaxed);
}

void BlockStore::release(uint32_t first) {
  const uint32_t slot = first / BlockTable::kStride;
  // The last table using the slot is gone: its readers are done with it (they held the table).
  if (refs_[slot].fetch_sub(1, std::memory_order_acq_rel) == 1) {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(slot);
  }
}

size_t BlockStore::used() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return next_ - free_.size();
}

size_t BlockStore::available() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return capacity_ - next_ + free_.size();
}

// --- BlockTable ---

namespace {

using Entry = BlockTable::Entry;
constexpr int kDim = BlockTable::kDim, kPad = BlockTable::kPad, kLog = BlockTable::kLog;

// One block's values: a leaf's buffer, or the constant value of a tile or of the background.
struct Source {
  const float* leaf;
  float value;
};

// The eight sources a block's stencils read: the block itself and its neighbours towards +x, +y
// and +z; source n is block (bx + (n >> 2), by + ((n >> 1) & 1), bz + (n & 1)).
struct Sources {
  Source s[8];
  bool constant() const {
    for (int n = 0; n < 8; ++n)
      if (s[n].leaf || s[n].value != s[0].value) return false;
    return true;
  }
};

Sources sources_of(const BlockSource& source, int bx, int by, int bz) {
  Sources out;
  for (int n = 0; n < 8; ++n) {
    Source& s = out.s[n];
    s.leaf = source.leaf(bx + (n >> 2), by + ((n >> 1) & 1), bz + (n & 1), s.value);
    if (s.leaf) s.value = 0;
  }
  return out;
}

// Writes one block's stencils (BlockTable's layout) and its sub-cell bounds.
void write_block(const Sources& src, float outside, float* out, float lower[8]) {
  // The block's 9^3 values, x major, z minor; then written out stencil by stencil.
  float cube[kPad * kPad * kPad];
  for (int x = 0; x < kPad; ++x)
    for (int y = 0; y < kPad; ++y)
      for (int z = 0; z < kPad; ++z) {
        const Source& s = src.s[((x >> kLog) << 2) | ((y >> kLog) << 1) | (z >> kLog)];
        cube[(x * kPad + y) * kPad + z] =
            s.leaf ? s.leaf[((x & 7) << 6) | ((y & 7) << 3) | (z & 7)] : s.value;
      }
  const auto at = [&](int x, int y, int z) { return cube[(x * kPad + y) * kPad + z]; };
  for (int x = 0; x < kDim; ++x)
    for (int y = 0; y < kDim; ++y)
      for (int z = 0; z < kPad; ++z) {
        float* q = out + (x * kDim + y) * BlockTable::kColumn + 4 * z;
        q[0] = at(x, y, z);
        q[1] = at(x + 1, y, z);
        q[2] = at(x, y + 1, z);
        q[3] = at(x + 1, y + 1, z);
      }
  // Sub-cell bases 4c .. 4c + 3 along an axis read values 4c .. 4c + 4.
  for (int c = 0; c < 8; ++c) {
    const int x0 = (c >> 2) * 4, y0 = ((c >> 1) & 1) * 4, z0 = (c & 1) * 4;
    float least = at(x0, y0, z0), largest = 0;
    for (int x = x0; x <= x0 + 4; ++x)
      for (int y = y0; y <= y0 + 4; ++y)
        for (int z = z0; z <= z0 + 4; ++z) {
          const float v = at(x, y, z);
          least = std::min(least, v);
          largest = std::max(largest, std::abs(v));
        }
    // Each of the interpolation's seven blends rounds by at most an ulp or two of the largest
    // corner; the margin is far above their sum and far below a voxel. Stencils of the
    // background alone interpolate it exactly, and keep it as their bound: the union skips a
    // muscle whose bound is not below the far distance.
    lower[c] = least >= outside ? least : least - largest * 0x1p-16f;
  }
}

void set_constant(Entry& e, long first, float value) {
  check(first >= 0, "level set: the block store is full");
  e.first = uint32_t(first);
  std::fill_n(e.lower, 8, value);
}

// The table's layout over blocks lo .. hi: one block lower than the content, since bases at the
// top of a block read the next one.
void layout(const BlockCoord& lo, const BlockCoord& hi, int origin[3], unsigned blocks[3]) {
  for (int a = 0; a < 3; ++a) {
    origin[a] = lo[a] - 1;
    blocks[a] = unsigned(hi[a] - origin[a] + 1);
  }
  // The eight-wide kernel indexes entries with 32-bit lanes.
  check(double(blocks[0]) * blocks[1] * blocks[2] < 2147483647.0,
        "level set: too many blocks for the block table");
}

}  // namespace

BlockTable::~BlockTable() {
  if (!store_) return;
  for (size_t e = 0; e < entries_.size(); ++e)
    if (own_[e]) store_->release(entries_[e].first);
}

BlockTable::BlockTable(const BlockSource& source) : outside_(source.background()) {
  BlockCoord lo, hi;
  if (!source.extent(lo, hi)) return;
  layout(lo, hi, origin_, blocks_);
  const unsigned nx = blocks_[0], ny = blocks_[1], nz = blocks_[2];
  // The table is dense over the blocks spanning every stored value: a grid whose few voxels lie
  // far apart asks for a huge one. Its entries and their sources are sized before any is made.
  const double blocks = double(nx) * ny * nz;
  const std::string span = std::to_string(nx) + " x " + std::to_string(ny) + " x " + std::to_string(nz) +
                           " blocks of 8^3 voxels";
  // The eight-wide kernel indexes entries and values with 32-bit lanes.
  check(blocks < 2147483647.0, "level set: its values spread over " + span +
                                   ", too many for the block table; the grid's voxels lie too far apart");
  check_memory(blocks * (sizeof(Entry) + sizeof(long)) + (double(nx) + 1) * (ny + 1) * (nz + 1) * sizeof(Source),
               "level set: a block table over " + span, "its voxels lie too far apart; keep the level set compact");
  // The source of each block, one more along each axis for the padding layers.
  const unsigned sx = nx + 1, sy = ny + 1, sz = nz + 1;
  std::vector<Source> src(size_t(sx) * sy * sz);
  for (unsigned bx = 0; bx < sx; ++bx)
    for (unsigned by = 0; by < sy; ++by)
      for (unsigned bz = 0; bz < sz; ++bz) {
        Source& s = src[(size_t(bx) * sy + by) * sz + bz];
        s.leaf =
            source.leaf(origin_[0] + int(bx), origin_[1] + int(by), origin_[2] + int(bz), s.value);
        if (s.leaf) s.value = 0;
      }
  const auto sources = [&](unsigned bx, unsigned by, unsigned bz) {
    Sources out;
    for (int n = 0; n < 8; ++n)
      out.s[n] = src[(size_t(bx + unsigned(n >> 2)) * sy + by + unsigned((n >> 1) & 1)) * sz + bz +
                     unsigned(n & 1)];
    return out;
  };
  // A block whose own and padding values all come from tiles of one value shares a constant
  // block; every other block is stored.
  entries_.resize(size_t(nx) * ny * nz);
  own_.assign(entries_.size(), false);
  std::set<float> constants;
  for (unsigned bx = 0; bx < nx; ++bx)
    for (unsigned by = 0; by < ny; ++by)
      for (unsigned bz = 0; bz < nz; ++bz) {
        const Sources s = sources(bx, by, bz);
        const size_t e = (size_t(bx) * ny + by) * nz + bz;
        own_[e] = !s.constant();
        if (own_[e])
          ++stored_;
        else
          constants.insert(s.s[0].value);
      }
  store_ = std::make_shared<BlockStore>(stored_ + constants.size());
  values_ = store_->data();
  // Stored blocks first, in table order (the order the union query walks), then the constants.
  for (unsigned bx = 0; bx < nx; ++bx)
    for (unsigned by = 0; by < ny; ++by)
      for (unsigned bz = 0; bz < nz; ++bz) {
        const size_t e = (size_t(bx) * ny + by) * nz + bz;
        if (!own_[e]) continue;
        entries_[e].first = uint32_t(store_->take());
        write_block(sources(bx, by, bz), outside_, store_->data() + entries_[e].first,
                    entries_[e].lower);
      }
  for (unsigned bx = 0; bx < nx; ++bx)
    for (unsigned by = 0; by < ny; ++by)
      for (unsigned bz = 0; bz < nz; ++bz) {
        const size_t e = (size_t(bx) * ny + by) * nz + bz;
        if (own_[e]) continue;
        const float v = src[(size_t(bx) * sy + by) * sz + bz].value;
        set_constant(entries_[e], store_->constant(v), v);
      }
}

BlockTable::BlockTable(const BlockTable& previous, const BlockSource& source,
                       const std::vector<BlockCoord>& dirty)
    : outside_(source.background()) {
  check(previous.entries_.empty() || previous.outside_ == outside_,
        "level set: a patched block table must keep its background");
  // The new extent: the previous one and every dirty block.
  BlockCoord lo{0, 0, 0}, hi{0, 0, 0};
  bool any = !previous.entries_.empty();
  for (int a = 0; a < 3; ++a) {
    lo[a] = previous.origin_[a] + 1;  // undo layout()'s lower layer
    hi[a] = previous.origin_[a] + int(previous.blocks_[a]) - 1;
  }
  for (const BlockCoord& d : dirty) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = any ? std::min(lo[a], d[a]) : d[a];
      hi[a] = any ? std::max(hi[a], d[a]) : d[a];
    }
    any = true;
  }
  if (!any) return;
  layout(lo, hi, origin_, blocks_);
  const unsigned nx = blocks_[0], ny = blocks_[1], nz = blocks_[2];
  const auto index_of = [&](int bx, int by, int bz) {
    return (size_t(bx - origin_[0]) * ny + size_t(by - origin_[1])) * nz + size_t(bz - origin_[2]);
  };

  // The dirty blocks inside the new layout (its lowest layer holds no content: a dirty block
  // there only reads its neighbours above, which the table covers), each read once.
  std::vector<BlockCoord> todo(dirty);
  std::sort(todo.begin(), todo.end());
  todo.erase(std::unique(todo.begin(), todo.end()), todo.end());
  std::vector<bool> is_dirty(size_t(nx) * ny * nz, false);
  std::vector<Sources> fresh(todo.size());
  std::set<float> new_constants;
  for (size_t i = 0; i < todo.size(); ++i) {
    is_dirty[index_of(todo[i][0], todo[i][1], todo[i][2])] = true;
    fresh[i] = sources_of(source, todo[i][0], todo[i][1], todo[i][2]);
    if (fresh[i].constant()) new_constants.insert(fresh[i].s[0].value);
  }
  new_constants.insert(outside_);  // blocks new to the layout

  // Share the previous store while it has room for the new blocks; else copy every block into a
  // new store with room to spare (its free slots then serve the next patches).
  const bool share =
      previous.store_ && previous.store_->available() >= todo.size() + new_constants.size();
  if (share) {
    store_ = previous.store_;
  } else {
    const size_t live = previous.stored_ + todo.size();
    store_ = std::make_shared<BlockStore>(2 * live + 64);
  }
  values_ = store_->data();

  entries_.resize(size_t(nx) * ny * nz);
  own_.assign(entries_.size(), false);
  const long outside_slot = store_->constant(outside_);
  for (Entry& e : entries_) set_constant(e, outside_slot, outside_);
  // The previous blocks, at their place in the new layout.
  for (unsigned px = 0; px < previous.blocks_[0]; ++px)
    for (unsigned py = 0; py < previous.blocks_[1]; ++py)
      for (unsigned pz = 0; pz < previous.blocks_[2]; ++pz) {
        const size_t pe = (size_t(px) * previous.blocks_[1] + py) * previous.blocks_[2] + pz;
        const size_t e = index_of(previous.origin_[0] + int(px), previous.origin_[1] + int(py),
                                  previous.origin_[2] + int(pz));
        if (is_dirty[e]) continue;
        const Entry& from = previous.entries_[pe];
        Entry& to = entries_[e];
        if (!previous.own_[pe]) {
          set_constant(to, share ? long(from.first) : store_->constant(from.lower[0]),
                       from.lower[0]);
          continue;
        }
        to = from;
        own_[e] = true;
        if (share) {
          store_->retain(from.first);
        } else {
          const long first = store_->take();
          check(first >= 0, "level set: the block store is full");
          to.first = uint32_t(first);
          std::memcpy(store_->data() + first, previous.values_ + from.first,
                      sizeof(float) * kStride);
        }
      }
  // The dirty blocks, read anew.
  for (size_t i = 0; i < todo.size(); ++i) {
    const size_t e = index_of(todo[i][0], todo[i][1], todo[i][2]);
    Entry& to = entries_[e];
    if (fresh[i].constant()) {
      set_constant(to, store_->constant(fresh[i].s[0].value), fresh[i].s[0].value);
      continue;
    }
    const long first = store_->take();
    check(first >= 0, "level set: the block store is full");
    to.first = uint32_t(first);
    own_[e] = true;
    write_block(fresh[i], outside_, store_->data() + first, to.lower);
  }
  stored_ = size_t(std::count(own_.begin(), own_.end(), true));
}

size_t BlockTable::shared_blocks(const BlockTable& other) const {
  if (!shares_store(other)) return 0;
  size_t n = 0;
  for (unsigned bx = 0; bx < blocks_[0]; ++bx)
    for (unsigned by = 0; by < blocks_[1]; ++by)
      for (unsigned bz = 0; bz < blocks_[2]; ++bz) {
        const size_t e = (size_t(bx) * blocks_[1] + by) * blocks_[2] + bz;
        if (!own_[e]) continue;
        // Block coordinates may be negative: scaled, not shifted.
        const int x = (origin_[0] + int(bx)) * kDim, y = (origin_[1] + int(by)) * kDim,
                  z = (origin_[2] + int(bz)) * kDim;
        const long oe = other.index(x, y, z);
        if (oe >= 0 && other.own_[size_t(oe)] &&
            other.entries_[size_t(oe)].first == entries_[e].first)
          ++n;
      }
  return n;
}

}  // namespace leman::implicit
