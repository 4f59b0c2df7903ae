#include "formats/model_file.h"

#include <cmath>
#include <cstring>

#include "core/error.h"

namespace leman::model {
namespace {

constexpr char kMagic[8] = {'L', 'M', 'O', 'D', 'E', 'L', '0', '1'};

class Writer {
 public:
  void u64(uint64_t v) { raw(&v, sizeof v); }
  void f64(double v) { raw(&v, sizeof v); }
  void f32(float v) { raw(&v, sizeof v); }
  void i32(int32_t v) { raw(&v, sizeof v); }
  void str(const std::string& s) {
    u64(s.size());
    out_.append(s);
  }
  void mat4(const Mat4& m) {
    for (int i = 0; i < 16; ++i) f64(m.data()[i]);
  }
  void raw(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  std::string take() { return std::move(out_); }

 private:
  std::string out_;
};

// Reads what Writer wrote; a count is refused when it exceeds its budget or cannot fit in the
// bytes left (each element takes at least `min_bytes`), so a bad count never allocates.
class Reader {
 public:
  Reader(const std::string& bytes, const std::string& name) : b_(bytes), name_(name) {}
  [[noreturn]] void fail(const std::string& what) const {
    throw Error(name_ + ": the model read back is malformed: " + what);
  }
  void raw(void* p, size_t n) {
    if (b_.size() - pos_ < n) fail("it ends early");
    std::memcpy(p, b_.data() + pos_, n);
    pos_ += n;
  }
  uint64_t u64() {
    uint64_t v;
    raw(&v, sizeof v);
    return v;
  }
  int32_t i32() {
    int32_t v;
    raw(&v, sizeof v);
    return v;
  }
  double f64(const char* what) {
    double v;
    raw(&v, sizeof v);
    if (!std::isfinite(v)) non_finite(what);
    return v;
  }
  [[noreturn]] void non_finite(const char* what) const {
    throw Error(name_ + ": the file holds a non-finite number (in " + what + "); refused");
  }
  float f32(const char* what) {
    float v;
    raw(&v, sizeof v);
    if (!std::isfinite(v)) non_finite(what);
    return v;
  }
  long count(const char* what, long budget, size_t min_bytes) {
    const uint64_t n = u64();
    if (n > uint64_t(budget))
      throw Error(name_ + ": the model has too many " + what + " (" + std::to_string(n) +
                  "; at most " + std::to_string(budget) + ")");
    if (n * min_bytes > b_.size() - pos_) fail(std::string("the count of ") + what);
    return long(n);
  }
  std::string str(long budget) {
    const long n = count("characters in a name", budget, 1);
    std::string s = b_.substr(pos_, size_t(n));
    pos_ += size_t(n);
    return s;
  }
  Mat4 mat4(const char* what) {
    Mat4 m;
    for (int i = 0; i < 16; ++i) m.data()[i] = f64(what);
    return m;
  }
  bool done() const { return pos_ == b_.size(); }

 private:
  const std::string& b_;
  std::string name_;
  size_t pos_ = 0;
};

void write_mesh(Writer& w, const ModelMesh& m) {
  w.str(m.name);
  w.u64(uint64_t(m.vertices.rows()));
  for (long i = 0; i < m.vertices.rows(); ++i)
    for (int k = 0; k < 3; ++k) w.f64(m.vertices(i, k));
  w.u64(uint64_t(m.triangles.rows()));
  for (long i = 0; i < m.triangles.rows(); ++i)
    for (int k = 0; k < 3; ++k) w.i32(m.triangles(i, k));
  w.u64(m.bones.size());
  for (const ModelBone& b : m.bones) {
    w.i32(b.node);
    w.mat4(b.offset);
    w.u64(b.weights.size());
    for (const auto& [v, x] : b.weights) {
      w.i32(v);
      w.f32(x);
    }
  }
}

template <class V>
void write_keys(Writer& w, const std::vector<TimedKey<V>>& keys) {
  w.u64(keys.size());
  for (const auto& k : keys) {
    w.f64(k.time);
    for (int i = 0; i < k.value.size(); ++i) w.f64(k.value[i]);
  }
}

ModelMesh read_mesh(Reader& r, const ModelBudget& budget, long& vertices, long& triangles,
                    long& weights, long nodes) {
  ModelMesh m;
  m.name = r.str(budget.name_bytes);
  const long nv = r.count("vertices", budget.vertices - vertices, 24);
  vertices += nv;
  m.vertices.resize(nv, 3);
  for (long i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) m.vertices(i, k) = r.f64("a vertex");
  const long nt = r.count("triangles", budget.triangles - triangles, 12);
  triangles += nt;
  m.triangles.resize(nt, 3);
  for (long i = 0; i < nt; ++i)
    for (int k = 0; k < 3; ++k) {
      const int v = r.i32();
      if (v < 0 || v >= nv) r.fail("a triangle of mesh '" + m.name + "' names a vertex out of range");
      m.triangles(i, k) = v;
    }
  const long nb = r.count("bones", budget.nodes, 4 + 128 + 8);
  m.bones.resize(size_t(nb));
  for (ModelBone& b : m.bones) {
    b.node = r.i32();
    if (b.node < 0 || b.node >= nodes) r.fail("a bone of mesh '" + m.name + "' names no node");
    b.offset = r.mat4("a bone's offset matrix");
    const long nw = r.count("bone weights", budget.weights - weights, 8);
    weights += nw;
    b.weights.resize(size_t(nw));
    for (auto& [v, x] : b.weights) {
      v = r.i32();
      if (v < 0 || v >= nv) r.fail("a bone weight of mesh '" + m.name + "' names a vertex out of range");
      x = r.f32("a bone weight");
    }
  }
  return m;
}

template <int N>
std::vector<TimedKey<Eigen::Matrix<double, N, 1>>> read_keys(Reader& r, long& keys, long budget) {
  const long n = r.count("animation keys", budget - keys, 8 * (1 + N));
  keys += n;
  std::vector<TimedKey<Eigen::Matrix<double, N, 1>>> out(static_cast<size_t>(n));
  for (auto& k : out) {
    k.time = r.f64("a key time");
    for (int i = 0; i < N; ++i) k.value[i] = r.f64("an animation key");
  }
  return out;
}

}  // namespace

std::string model_bytes(const ModelFile& model) {
  Writer w;
  w.raw(kMagic, sizeof kMagic);
  w.f64(model.unit_scale);
  w.str(model.unit_source);
  w.u64(model.nodes.size());
  for (const ModelNode& n : model.nodes) {
    w.str(n.name);
    w.i32(n.parent);
    w.mat4(n.local);
    w.u64(n.meshes.size());
    for (int m : n.meshes) w.i32(m);
  }
  w.u64(model.meshes.size());
  for (const ModelMesh& m : model.meshes) write_mesh(w, m);
  w.u64(model.animations.size());
  for (const ModelAnimation& a : model.animations) {
    w.str(a.name);
    w.f64(a.duration);
    w.f64(a.ticks_per_second);
    w.u64(a.channels.size());
    for (const ModelChannel& c : a.channels) {
      w.i32(c.node);
      write_keys(w, c.position);
      write_keys(w, c.rotation);
      write_keys(w, c.scaling);
    }
  }
  return w.take();
}

ModelFile parse_model_bytes(const std::string& bytes, const std::string& name,
                            const ModelBudget& budget) {
  Reader r(bytes, name);
  char magic[sizeof kMagic];
  r.raw(magic, sizeof magic);
  if (std::memcmp(magic, kMagic, sizeof kMagic) != 0) r.fail("not a model (bad tag)");
  ModelFile out;
  out.unit_scale = r.f64("the unit scale");
  if (out.unit_scale < 0) r.fail("a negative unit scale");
  out.unit_source = r.str(budget.name_bytes);
  const long nn = r.count("nodes", budget.nodes, 8 + 4 + 128 + 8);
  if (nn == 0) r.fail("no nodes");
  out.nodes.resize(size_t(nn));
  long mesh_refs = 0;
  for (long i = 0; i < nn; ++i) {
    ModelNode& n = out.nodes[size_t(i)];
    n.name = r.str(budget.name_bytes);
    n.parent = r.i32();
    if ((i == 0) != (n.parent < 0) || n.parent >= i) r.fail("node '" + n.name + "' has a bad parent");
    n.local = r.mat4("a node transform");
    const long k = r.count("mesh references", budget.nodes - mesh_refs, 4);
    mesh_refs += k;
    n.meshes.resize(size_t(k));
    for (int& m : n.meshes) m = r.i32();
  }
  long vertices = 0, triangles = 0, weights = 0, keys = 0;
  const long nm = r.count("meshes", budget.nodes, 8 * 4);
  for (long i = 0; i < nm; ++i) out.meshes.push_back(read_mesh(r, budget, vertices, triangles, weights, nn));
  for (const ModelNode& n : out.nodes)
    for (int m : n.meshes)
      if (m < 0 || m >= nm) r.fail("node '" + n.name + "' names a mesh out of range");
  const long na = r.count("animations", budget.nodes, 8 * 4);
  out.animations.resize(size_t(na));
  for (ModelAnimation& a : out.animations) {
    a.name = r.str(budget.name_bytes);
    a.duration = r.f64("an animation's duration");
    a.ticks_per_second = r.f64("an animation's rate");
    if (a.duration < 0 || a.ticks_per_second < 0) r.fail("animation '" + a.name + "' has a negative length or rate");
    const long nc = r.count("animation channels", budget.nodes, 4 + 24);
    a.channels.resize(size_t(nc));
    for (ModelChannel& c : a.channels) {
      c.node = r.i32();
      if (c.node < 0 || c.node >= nn) r.fail("a channel of animation '" + a.name + "' names no node");
      c.position = read_keys<3>(r, keys, budget.keys);
      c.rotation = read_keys<4>(r, keys, budget.keys);
      c.scaling = read_keys<3>(r, keys, budget.keys);
    }
  }
  if (!r.done()) r.fail("bytes past its end");
  return out;
}

}  // namespace leman::model
