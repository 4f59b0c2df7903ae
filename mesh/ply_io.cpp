#include "mesh/ply_io.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>

#include "core/error.h"
#include "core/files.h"
#include "core/memory.h"
#include "mesh/obj_io.h"

namespace leman::mesh {
namespace {

enum class Type { i8, u8, i16, u16, i32, u32, f32, f64 };

bool parse_type(const std::string& s, Type& t) {
  static const std::pair<const char*, Type> names[] = {
      {"char", Type::i8},    {"int8", Type::i8},     {"uchar", Type::u8},   {"uint8", Type::u8},
      {"short", Type::i16},  {"int16", Type::i16},   {"ushort", Type::u16}, {"uint16", Type::u16},
      {"int", Type::i32},    {"int32", Type::i32},   {"uint", Type::u32},   {"uint32", Type::u32},
      {"float", Type::f32},  {"float32", Type::f32}, {"double", Type::f64}, {"float64", Type::f64}};
  for (const auto& [n, ty] : names)
    if (s == n) {
      t = ty;
      return true;
    }
  return false;
}

int type_size(Type t) {
  switch (t) {
    case Type::i8: case Type::u8: return 1;
    case Type::i16: case Type::u16: return 2;
    case Type::i32: case Type::u32: case Type::f32: return 4;
    case Type::f64: return 8;
  }
  return 1;
}

struct Property {
  std::string name;
  Type type = Type::f32;
  bool list = false;
  Type count_type = Type::u8;
};

struct Element {
  std::string name;
  long count = 0;
  std::vector<Property> props;
  int header_line = 0;
};

enum class Format { ascii, binary_le, binary_be };

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

// Which value of the body is read, for errors: built into words only when one is wrong (a
// body holds millions of values).
struct Where {
  const std::string& element;
  long record;
  const std::string* property = nullptr;  ///< a property's value, or else
  const char* list_part = "";             ///< " list length" or " index "
  long index = -1;
  std::string str() const {
    std::string s = excerpt(element) + " " + std::to_string(record);
    if (property) return s + " property " + excerpt(*property);
    return s + list_part + (index >= 0 ? std::to_string(index) : "");
  }
};

// Reads values one by one from the body, ascii or binary, with positions for errors.
class Body {
 public:
  Body(const std::string& bytes, size_t pos, Format f, std::string name, int line)
      : b_(bytes), pos_(pos), f_(f), name_(std::move(name)), line_(line) {}

  [[noreturn]] void fail(const std::string& what) const {
    if (f_ == Format::ascii) throw Error(name_ + ":" + std::to_string(line_) + ": " + what);
    throw Error(name_ + ": byte " + std::to_string(pos_) + ": " + what);
  }

  double read(Type t, const Where& what) {
    if (f_ == Format::ascii) return read_ascii(t, what);
    const int sz = type_size(t);
    if (pos_ + size_t(sz) > b_.size()) fail("the file ends inside " + what.str());
    unsigned char raw[8];
    std::memcpy(raw, b_.data() + pos_, size_t(sz));
    pos_ += size_t(sz);
    if (f_ == Format::binary_be) std::reverse(raw, raw + sz);
    switch (t) {
      case Type::i8: { int8_t v; std::memcpy(&v, raw, 1); return v; }
      case Type::u8: return raw[0];
      case Type::i16: { int16_t v; std::memcpy(&v, raw, 2); return v; }
      case Type::u16: { uint16_t v; std::memcpy(&v, raw, 2); return v; }
      case Type::i32: { int32_t v; std::memcpy(&v, raw, 4); return v; }
      case Type::u32: { uint32_t v; std::memcpy(&v, raw, 4); return v; }
      case Type::f32: { float v; std::memcpy(&v, raw, 4); return v; }
      case Type::f64: { double v; std::memcpy(&v, raw, 8); return v; }
    }
    return 0;
  }

  /// ascii: every record is one line.
  void end_record() {
    if (f_ != Format::ascii) return;
    skip_blank();
    if (pos_ < b_.size() && b_[pos_] != '\n') fail("more values than the header declares");
    if (pos_ < b_.size()) ++pos_;
    ++line_;
  }
  void start_record() {
    if (f_ != Format::ascii) return;
    // Skip empty lines between records.
    while (true) {
      skip_blank();
      if (pos_ < b_.size() && b_[pos_] == '\n') {
        ++pos_;
        ++line_;
        continue;
      }
      break;
    }
  }
  size_t remaining() const { return b_.size() - std::min(pos_, b_.size()); }

 private:
  void skip_blank() {
    while (pos_ < b_.size() && (b_[pos_] == ' ' || b_[pos_] == '\t' || b_[pos_] == '\r')) ++pos_;
  }
  double read_ascii(Type t, const Where& what) {
    skip_blank();
    size_t end = pos_;
    while (end < b_.size() && !std::isspace(static_cast<unsigned char>(b_[end]))) ++end;
    if (end == pos_) fail("the record ends before " + what.str());
    double v = 0;
    auto [ptr, ec] = std::from_chars(b_.data() + pos_, b_.data() + end, v);
    if (ec != std::errc() || ptr != b_.data() + end || !std::isfinite(v))
      fail("bad number '" + excerpt(std::string_view(b_).substr(pos_, end - pos_)) + "' for " + what.str());
    if (t != Type::f32 && t != Type::f64 && v != std::floor(v))
      fail("'" + excerpt(std::string_view(b_).substr(pos_, end - pos_)) + "' is not an integer (" + what.str() + ")");
    // A text integer must fit its declared type, as a binary one does by construction.
    static const std::pair<double, double> range[] = {{-128.0, 127.0}, {0.0, 255.0}, {-32768.0, 32767.0}, {0.0, 65535.0},
                                                      {-2147483648.0, 2147483647.0}, {0.0, 4294967295.0}};
    if (t != Type::f32 && t != Type::f64 && (v < range[int(t)].first || v > range[int(t)].second))
      fail("'" + excerpt(std::string_view(b_).substr(pos_, end - pos_)) + "' is out of range for its integer type (" +
           what.str() + ")");
    pos_ = end;
    return v;
  }
  const std::string& b_;
  size_t pos_;
  Format f_;
  std::string name_;
  int line_;
};

void append_raw(std::string& out, const void* p, size_t n) {
  out.append(static_cast<const char*>(p), n);
}

}  // namespace

PlyMesh parse_ply(const std::string& bytes, const std::string& name) {
  // Header: lines up to "end_header".
  size_t pos = 0;
  int lineno = 0;
  auto next_line = [&](std::string& line) {
    if (pos >= bytes.size()) return false;
    size_t e = bytes.find('\n', pos);
    if (e == std::string::npos) e = bytes.size();
    line = bytes.substr(pos, e - pos);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    pos = std::min(bytes.size(), e + 1);
    ++lineno;
    return true;
  };
  auto fail = [&](const std::string& what) -> void {
    throw Error(name + ":" + std::to_string(lineno) + ": " + what);
  };
  std::string line;
  if (!next_line(line) || line != "ply") {
    lineno = 1;
    fail("not a PLY file (the first line must be 'ply')");
  }
  PlyMesh out;
  Format format = Format::ascii;
  bool have_format = false, ended = false;
  std::vector<Element> elements;
  while (next_line(line)) {
    const auto tok = split(line);
    if (tok.empty()) continue;
    if (tok[0] == "end_header") {
      ended = true;
      break;
    }
    if (tok[0] == "comment" || tok[0] == "obj_info") {
      if (tok[0] == "comment") out.comments.push_back(line.size() > 8 ? line.substr(8) : "");
      continue;
    }
    if (tok[0] == "format") {
      if (tok.size() != 3 || tok[2] != "1.0") fail("expected 'format <ascii|binary_little_endian|binary_big_endian> 1.0'");
      if (tok[1] == "ascii") format = Format::ascii;
      else if (tok[1] == "binary_little_endian") format = Format::binary_le;
      else if (tok[1] == "binary_big_endian") format = Format::binary_be;
      else fail("unknown format '" + excerpt(tok[1]) + "'");
      have_format = true;
    } else if (tok[0] == "element") {
      if (tok.size() != 3) fail("expected 'element <name> <count>'");
      Element e;
      e.name = tok[1];
      e.header_line = lineno;
      auto [ptr, ec] = std::from_chars(tok[2].data(), tok[2].data() + tok[2].size(), e.count);
      if (ec != std::errc() || ptr != tok[2].data() + tok[2].size() || e.count < 0)
        fail("bad element count '" + excerpt(tok[2]) + "'");
      elements.push_back(e);
    } else if (tok[0] == "property") {
      if (elements.empty()) fail("a property before any element");
      Property p;
      if (tok.size() == 5 && tok[1] == "list") {
        p.list = true;
        if (!parse_type(tok[2], p.count_type) || !parse_type(tok[3], p.type))
          fail("unknown property type in '" + excerpt(line) + "'");
        if (p.count_type == Type::f32 || p.count_type == Type::f64) fail("a list count must be an integer type");
        p.name = tok[4];
      } else if (tok.size() == 3) {
        if (!parse_type(tok[1], p.type)) fail("unknown property type '" + excerpt(tok[1]) + "'");
        p.name = tok[2];
      } else {
        fail("expected 'property <type> <name>' or 'property list <type> <type> <name>'");
      }
      elements.back().props.push_back(p);
    } else {
      fail("unknown header keyword '" + excerpt(tok[0]) + "'");
    }
  }
  if (!ended) fail("the header has no 'end_header'");
  if (!have_format) throw Error(name + ": the header has no 'format' line");

  const Element* vert = nullptr;
  const Element* face = nullptr;
  for (const auto& e : elements) {
    if (e.name == "vertex") vert = &e;
    if (e.name == "face") face = &e;
  }
  if (!vert || !face) throw Error(name + ": a mesh needs 'vertex' and 'face' elements");
  int ix = -1, iy = -1, iz = -1, iface = -1;
  for (size_t k = 0; k < vert->props.size(); ++k) {
    const auto& p = vert->props[k];
    if (p.list)
      throw Error(name + ":" + std::to_string(vert->header_line) + ": list property '" + excerpt(p.name) +
                  "' on vertices is not supported");
    if (p.name == "x") ix = int(k);
    if (p.name == "y") iy = int(k);
    if (p.name == "z") iz = int(k);
  }
  if (ix < 0 || iy < 0 || iz < 0) throw Error(name + ": the vertex element needs x, y and z properties");
  for (size_t k = 0; k < face->props.size(); ++k)
    if (face->props[k].list && (face->props[k].name == "vertex_indices" || face->props[k].name == "vertex_index"))
      iface = int(k);
  if (iface < 0) throw Error(name + ": the face element needs a 'vertex_indices' list");

  // Counts the data cannot hold are refused before allocating: each record needs at least one
  // byte per property (binary) or two characters (ascii).
  const size_t body = bytes.size() - pos;
  for (const auto& e : elements) {
    const size_t per = std::max<size_t>(1, e.props.size()) * (format == Format::ascii ? 2 : 1);
    if (double(e.count) * double(per) > double(body))
      throw Error(name + ":" + std::to_string(e.header_line) + ": element '" + e.name + "' declares " +
                  std::to_string(e.count) + " records but the file is only " +
                  std::to_string(bytes.size()) + " bytes");
  }

  // Sizes LEMAN takes, and the memory they need, before anything is allocated.
  if (size_t(vert->count) > kMaxMeshVertices)
    throw Error(name + ":" + std::to_string(vert->header_line) + ": " + std::to_string(vert->count) +
                " vertices is more than the " + std::to_string(kMaxMeshVertices) + " a mesh may have");
  if (size_t(face->count) > kMaxMeshTriangles)
    throw Error(name + ":" + std::to_string(face->header_line) + ": " + std::to_string(face->count) +
                " faces is more than the " + std::to_string(kMaxMeshTriangles) + " a mesh may have");
  check_memory(double(vert->count) * 8 * double(3 + vert->props.size()) + double(face->count) * 2 * 12,
               name + ": " + std::to_string(vert->count) + " vertices and " + std::to_string(face->count) + " faces",
               "use a smaller mesh");
  Body in(bytes, pos, format, name, lineno + 1);
  out.mesh.vertices.resize(vert->count, 3);
  std::vector<VecX*> extra(vert->props.size(), nullptr);
  for (size_t k = 0; k < vert->props.size(); ++k) {
    const auto& pn = vert->props[k].name;
    if (int(k) == ix || int(k) == iy || int(k) == iz || pn == "nx" || pn == "ny" || pn == "nz") continue;
    VecX& v = out.properties[pn];
    v.resize(vert->count);
    extra[k] = &v;
  }
  std::vector<Eigen::RowVector3i> tris;
  std::vector<int> idx;
  for (const auto& e : elements) {
    for (long r = 0; r < e.count; ++r) {
      in.start_record();
      const Where at{e.name, r};
      for (size_t k = 0; k < e.props.size(); ++k) {
        const Property& p = e.props[k];
        if (!p.list) {
          const Where value{e.name, r, &p.name};
          const double v = in.read(p.type, value);
          if (&e == vert) {
            if (!std::isfinite(v)) in.fail(value.str() + " is not finite");
            if ((int(k) == ix || int(k) == iy || int(k) == iz) && std::abs(v) > kMaxCoordinate)
              in.fail(value.str() + " is more than 1e9 m from the origin");
            if (int(k) == ix) out.mesh.vertices(r, 0) = v;
            else if (int(k) == iy) out.mesh.vertices(r, 1) = v;
            else if (int(k) == iz) out.mesh.vertices(r, 2) = v;
            else if (extra[k]) (*extra[k])[r] = v;
          }
          continue;
        }
        const double cnt = in.read(p.count_type, Where{e.name, r, nullptr, " list length"});
        if (!(cnt >= 0) || cnt != std::floor(cnt) || double(in.remaining()) < cnt) {
          char shown[32];  // the count as read: it may be past any integer type
          std::snprintf(shown, sizeof shown, "%.6g", cnt);
          in.fail(at.str() + ": list length " + shown +
                  (cnt >= 0 && cnt == std::floor(cnt) ? " is more than the file holds" : " is not a count"));
        }
        const long c = long(cnt);
        const bool faces = &e == face && int(k) == iface;
        idx.clear();
        for (long q = 0; q < c; ++q) {
          const double v = in.read(p.type, Where{e.name, r, nullptr, " index ", q});
          if (faces) {
            if (v < 0 || v >= double(vert->count) || v != std::floor(v))
              in.fail(at.str() + ": vertex index " + std::to_string(v) + " is out of range [0, " +
                      std::to_string(vert->count) + ")");
            idx.push_back(int(v));
          }
        }
        if (faces) {
          if (idx.size() < 3) in.fail(at.str() + ": a face needs at least 3 vertices");
          if (tris.size() + idx.size() > kMaxMeshTriangles)
            in.fail(at.str() + ": more than " + std::to_string(kMaxMeshTriangles) + " triangles");
          for (size_t q = 1; q + 1 < idx.size(); ++q) tris.emplace_back(idx[0], idx[q], idx[q + 1]);
        }
      }
      in.end_record();
    }
  }
  if (vert->count == 0 || tris.empty()) throw Error(name + ": no vertices or faces found");
  out.mesh.triangles.resize(long(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) out.mesh.triangles.row(long(i)) = tris[i];
  return out;
}

PlyMesh read_ply(const std::string& path) { return parse_ply(read_file(path), path); }

std::string ply_bytes(const PlyMesh& m) {
  const long n = m.mesh.vertices.rows();
  for (const auto& [k, v] : m.properties)
    check(v.size() == n, "ply: property '" + k + "' has " + std::to_string(v.size()) +
                             " values for " + std::to_string(n) + " vertices");
  std::string out = "ply\nformat binary_little_endian 1.0\n";
  for (const auto& c : m.comments) out += "comment " + c + "\n";
  out += "element vertex " + std::to_string(n) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  for (const auto& [k, v] : m.properties) out += "property double " + k + "\n";
  out += "element face " + std::to_string(m.mesh.triangles.rows()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + size_t(n) * 8 * (3 + m.properties.size()) + size_t(m.mesh.triangles.rows()) * 13);
  for (long i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) {
      const double x = m.mesh.vertices(i, k);
      append_raw(out, &x, 8);
    }
    for (const auto& [k, v] : m.properties) {
      const double x = v[i];
      append_raw(out, &x, 8);
    }
  }
  for (long t = 0; t < m.mesh.triangles.rows(); ++t) {
    const unsigned char three = 3;
    append_raw(out, &three, 1);
    for (int k = 0; k < 3; ++k) {
      const int32_t i = m.mesh.triangles(t, k);
      append_raw(out, &i, 4);
    }
  }
  return out;
}

void write_ply(const std::string& path, const PlyMesh& m) { write_file_atomic(path, ply_bytes(m)); }

TriMesh read_mesh(const std::string& path) {
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == ".obj") return read_obj(path);
  if (ext == ".ply") return read_ply(path).mesh;
  throw Error(path + ": unknown mesh format (expected .obj or .ply)");
}

}  // namespace leman::mesh
