#include "formats/bvh.h"

#include <nlohmann/json.hpp>

#include <charconv>
#include <cmath>
#include <sstream>
#include <unordered_set>

#include "core/error.h"
#include "core/files.h"
#include "document/scene_io.h"

namespace leman::model {
namespace {

// Whitespace tokens with their line numbers.
class Tokens {
 public:
  Tokens(const std::string& text, const std::string& name) : name_(name) {
    int line = 1;
    size_t i = 0;
    while (i < text.size()) {
      if (text[i] == '\n') ++line;
      if (std::isspace(static_cast<unsigned char>(text[i]))) {
        ++i;
        continue;
      }
      const size_t start = i;
      while (i < text.size() && !std::isspace(static_cast<unsigned char>(text[i]))) ++i;
      tok_.push_back({text.substr(start, i - start), line});
    }
  }
  bool done() const { return pos_ >= tok_.size(); }
  size_t remaining() const { return tok_.size() - std::min(pos_, tok_.size()); }
  const std::string& name() const { return name_; }
  int line() const { return done() ? (tok_.empty() ? 1 : tok_.back().line) : tok_[pos_].line; }
  [[noreturn]] void fail(const std::string& what) const {
    throw Error(name_ + ":" + std::to_string(line()) + ": " + what);
  }
  const std::string& peek() const {
    if (done()) fail("unexpected end of file");
    return tok_[pos_].text;
  }
  std::string next() {
    const std::string t = peek();
    ++pos_;
    return t;
  }
  void expect(const std::string& word) {
    if (done()) fail("expected '" + word + "', found the end of the file");
    if (peek() != word) fail("expected '" + word + "', found '" + excerpt(peek()) + "'");
    ++pos_;
  }
  double number(const std::string& what) {
    if (done()) fail("expected " + what + ", found the end of the file");
    const std::string& t = peek();
    double v = 0;
    const char* b = t.data();
    const char* e = t.data() + t.size();
    if (*b == '+') ++b;
    auto [p, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || p != e || !std::isfinite(v)) fail("expected " + what + ", found '" + excerpt(t) + "'");
    ++pos_;
    return v;
  }
  int integer(const std::string& what, int lo, int hi) {
    const int l = line();
    const double v = number(what);
    if (v != std::floor(v) || v < lo || v > hi)
      throw Error(name_ + ":" + std::to_string(l) + ": " + what + " must be an integer within [" +
                  std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return int(v);
  }

 private:
  struct Tok {
    std::string text;
    int line;
  };
  std::vector<Tok> tok_;
  size_t pos_ = 0;
  std::string name_;
};

bool is_channel(const std::string& c) {
  return c == "Xposition" || c == "Yposition" || c == "Zposition" || c == "Xrotation" ||
         c == "Yrotation" || c == "Zrotation";
}

// One joint's header: '{', OFFSET and (unless an End Site) CHANNELS; appended to b.joints.
void parse_joint_header(Tokens& t, Bvh& b, int parent, bool end_site, const std::string& name) {
  BvhJoint j;
  j.name = name;
  j.parent = parent;
  j.end_site = end_site;
  t.expect("{");
  t.expect("OFFSET");
  for (int k = 0; k < 3; ++k) j.offset[k] = t.number("an OFFSET coordinate");
  if (!end_site) {
    t.expect("CHANNELS");
    const int line = t.line();
    const int n = t.integer("the channel count", 0, 6);
    for (int k = 0; k < n; ++k) {
      if (t.done() || !is_channel(t.peek()))
        throw Error(t.name() + ":" + std::to_string(line) + ": joint '" + excerpt(name) + "' declares " +
                    std::to_string(n) + " channels but lists " + std::to_string(k) +
                    (t.done() ? "" : " ('" + excerpt(t.peek()) + "' is not a channel name)"));
      j.channels.push_back(t.next());
    }
    j.first_channel = b.channel_count;
    b.channel_count += n;
  }
  b.joints.push_back(j);
}

// The hierarchy from ROOT's name on, read with an explicit stack of open joints: a file nested
// any depth deep costs memory in proportion to its size, never the call stack.
void parse_hierarchy(Tokens& t, Bvh& b, const std::string& root) {
  parse_joint_header(t, b, -1, false, root);
  std::vector<int> open{0};
  while (!open.empty()) {
    const int self = open.back();
    if (t.done()) t.fail("expected JOINT, End Site or '}', found the end of the file");
    const std::string kw = t.next();
    if (kw == "}") {
      open.pop_back();
    } else if (kw == "JOINT") {
      parse_joint_header(t, b, self, false, t.next());
      open.push_back(int(b.joints.size()) - 1);
    } else if (kw == "End") {
      t.expect("Site");
      parse_joint_header(t, b, self, true, b.joints[size_t(self)].name + "_end");
      open.push_back(int(b.joints.size()) - 1);
    } else {
      t.fail("expected JOINT, End Site or '}', found '" + excerpt(kw) + "'");
    }
    check(b.joints.size() <= kMaxBvhJoints, t.name() + ":" + std::to_string(t.line()) + ": more than " +
                                                std::to_string(kMaxBvhJoints) + " joints");
  }
}

}  // namespace

Bvh parse_bvh(const std::string& text, const std::string& name) {
  Tokens t(text, name);
  Bvh b;
  t.expect("HIERARCHY");
  t.expect("ROOT");
  parse_hierarchy(t, b, t.next());
  t.expect("MOTION");
  t.expect("Frames:");
  b.frames = t.integer("the frame count", 1, 10'000'000);
  t.expect("Frame");
  t.expect("Time:");
  b.frame_time = t.number("the frame time");
  if (b.frame_time <= 0) t.fail("the frame time must be positive");
  const long values = long(b.frames) * b.channel_count;
  if (values > 200'000'000L) t.fail("the motion is too large (" + std::to_string(values) + " values)");
  b.motion.resize(b.frames, b.channel_count);
  for (int f = 0; f < b.frames; ++f)
    for (int c = 0; c < b.channel_count; ++c) {
      if (t.done())
        t.fail("the motion ends at frame " + std::to_string(f + 1) + " of " +
               std::to_string(b.frames) + " (truncated file?)");
      b.motion(f, c) = t.number("a channel value");
    }
  if (!t.done()) {
    const size_t extra = t.remaining();
    if (b.channel_count == 0 || extra % size_t(b.channel_count) != 0)
      t.fail("more motion values than Frames x channels (" + std::to_string(b.frames) + " x " +
             std::to_string(b.channel_count) + "), and not a whole number of frames");
    b.warnings.push_back(t.name() + ":" + std::to_string(t.line()) + ": " +
                         std::to_string(extra / size_t(b.channel_count)) +
                         " frame(s) past the declared Frames: " + std::to_string(b.frames) +
                         " ignored");
  }
  return b;
}

Bvh read_bvh(const std::string& path) { return parse_bvh(read_file(path), path); }

namespace {

constexpr double kMaxLimit = 7200;  // the scene reader's DOF limit range, degrees

// XYZ Euler angles (degrees, R = Rx Ry Rz) of the rotation taking local z onto `dir`.
Vec3 euler_for_z(const Vec3& dir) {
  const Mat3 R = Eigen::Quaterniond::FromTwoVectors(Vec3::UnitZ(), dir.normalized()).toRotationMatrix();
  return R.eulerAngles(0, 1, 2) * 180.0 / M_PI;
}

}  // namespace

Scene scene_from_bvh(const Bvh& bvh, const BvhImport& opt, const std::string& name) {
  check(opt.scale > 0 && std::isfinite(opt.scale), "import-bvh: --scale must be positive");
  check(opt.every >= 1, "import-bvh: --every must be at least 1");
  Scene s;
  s.name = name;
  // Joints: rotation channels become DOFs in the file's order (BVH composes them intrinsically,
  // as LEMAN does); position channels become the root translation.
  for (const auto& bj : bvh.joints) {
    Joint j;
    j.name = bj.name;
    j.parent = bj.parent;
    j.offset = bj.offset * opt.scale;
    for (size_t c = 0; c < bj.channels.size(); ++c) {
      const std::string& ch = bj.channels[c];
      const auto col = bvh.motion.col(bj.first_channel + int(c));
      // Limits: the range the motion uses (a degree of slack), so keys never fall outside.
      if (ch[1] == 'r') {
        const double lo = std::floor(col.minCoeff()) - 1, hi = std::ceil(col.maxCoeff()) + 1;
        check(lo >= -kMaxLimit && hi <= kMaxLimit, "import-bvh: joint '" + bj.name + "' channel " +
                                                       ch + " turns more than 20 times");
        j.dofs.push_back({char(std::tolower(ch[0])), lo, hi});
        continue;
      }
      if (bj.parent < 0) j.translate = true;
      else throw Error("import-bvh: joint '" + bj.name + "' has a position channel; only the root may translate");
    }
    check(j.dofs.size() <= 3, "import-bvh: joint '" + bj.name + "' has more than 3 rotation channels");
    s.skeleton.joints.push_back(j);
  }
  // Names must be unique; End Sites named after their joint may collide with a real joint. One
  // hash set of the names taken, so a root with 100 000 children stays linear.
  {
    std::unordered_set<std::string> taken;
    for (size_t i = 0; i < s.skeleton.joints.size(); ++i) {
      std::string& n = s.skeleton.joints[i].name;
      if (!taken.insert(n).second) {
        n += "_" + std::to_string(i);
        for (int extra = 0; !taken.insert(n).second; ++extra) n += "_" + std::to_string(extra);
      }
    }
  }
  // Key postures from every `every`-th frame, and always the last one.
  for (int f = 0; f < bvh.frames; f += opt.every) {
    KeyPosture k;
    k.time = f * bvh.frame_time;
    for (size_t ji = 0; ji < bvh.joints.size(); ++ji) {
      const auto& bj = bvh.joints[ji];
      std::vector<double> vals;
      Vec3 root = Vec3::Zero();
      for (size_t c = 0; c < bj.channels.size(); ++c) {
        const double v = bvh.motion(f, bj.first_channel + int(c));
        if (bj.channels[c][1] == 'r') vals.push_back(v);
        else root[bj.channels[c][0] - 'X'] = v * opt.scale;
      }
      if (!vals.empty()) k.joints[s.skeleton.joints[ji].name] = vals;
      if (s.skeleton.joints[ji].translate) k.root = root;
    }
    s.animation.keys.push_back(k);
    if (f + opt.every >= bvh.frames && f != bvh.frames - 1) f = bvh.frames - 1 - opt.every;
  }
  // One ellipsoid per bone, on the parent's link, so a skin can be generated over the figure.
  {
    for (size_t i = 0; i < s.skeleton.joints.size(); ++i) {
      const Joint& j = s.skeleton.joints[i];
      if (j.parent < 0) continue;
      const double len = j.offset.norm();
      if (len < 1e-6) continue;
      Muscle m;
      m.name = s.skeleton.joints[size_t(j.parent)].name + "_to_" + j.name;
      m.link = s.skeleton.joints[size_t(j.parent)].name;
      const double r = std::max(0.22 * len, 0.015);
      m.shape.axes = Vec3(r, r, 0.5 * len + 0.6 * r);
      m.position = 0.5 * j.offset;
      m.rotation = euler_for_z(j.offset);
      s.muscles.push_back(m);
    }
    check(!s.muscles.empty(), "import-bvh: the skeleton has no bones to put muscles on");
  }
  const double height = [&] {
    Box3 b;
    for (const auto& w : s.skeleton.forward(s.skeleton.rest_pose())) b.extend(w.translation());
    return (b.max - b.min).maxCoeff();
  }();
  s.implicit.voxel_size = std::clamp(height / 200.0, 1e-3, 0.05);
  s.skin.edge_length = std::clamp(height / 90.0, 2e-3, 0.1);
  s.fat.thickness = std::clamp(height / 300.0, 1e-3, 0.05);
  s.pose = s.skeleton.rest_pose();
  // Through the scene reader: the same checks as a file, and limits for every value.
  return parse_scene(scene_to_json(s), "import-bvh (" + name + ")", "");
}

namespace {

// World transforms of the BVH joints at a frame (file units), rotation channels composed in the
// file's order, as the scene import does.
std::vector<Iso3> bvh_world(const Bvh& bvh, int frame) {
  std::vector<Iso3> w(bvh.joints.size());
  for (size_t i = 0; i < bvh.joints.size(); ++i) {
    const BvhJoint& j = bvh.joints[i];
    Iso3 local = Iso3::Identity();
    Vec3 t = j.offset;
    Mat3 r = Mat3::Identity();
    for (size_t c = 0; c < j.channels.size(); ++c) {
      const double v = frame < 0 ? 0.0 : bvh.motion(frame, j.first_channel + int(c));
      const std::string& ch = j.channels[c];
      if (ch[1] == 'r') r = r * axis_rotation_deg(char(std::tolower(ch[0])), v);
      else t[ch[0] - 'X'] = frame < 0 ? j.offset[ch[0] - 'X'] : v;
    }
    local.translation() = t;
    local.linear() = r;
    w[i] = j.parent < 0 ? local : w[size_t(j.parent)] * local;
  }
  return w;
}

// DOF values (degrees, within limits) whose rotation product is closest to R, from `start`.
std::vector<double> fit_dofs(const Joint& j, const Mat3& R, std::vector<double> theta) {
  auto rot = [&](const std::vector<double>& th) {
    Mat3 r = Mat3::Identity();
    for (size_t k = 0; k < j.dofs.size(); ++k) r = r * axis_rotation_deg(j.dofs[k].axis, th[k]);
    return r;
  };
  auto residual = [&](const std::vector<double>& th) -> Eigen::Matrix<double, 9, 1> {
    const Mat3 d = rot(th) - R;
    return Eigen::Map<const Eigen::Matrix<double, 9, 1>>(d.data());  // copied before d goes
  };
  const size_t n = j.dofs.size();
  // Three distinct axes: the two closed-form Euler solutions, each turned by whole turns to lie
  // nearest the previous values, are the starting points; Gauss-Newton then polishes within limits.
  if (n == 3 && j.dofs[0].axis != j.dofs[1].axis && j.dofs[1].axis != j.dofs[2].axis) {
    auto idx = [](char a) { return a == 'x' ? 0 : a == 'y' ? 1 : 2; };
    const Vec3 e = R.eulerAngles(idx(j.dofs[0].axis), idx(j.dofs[1].axis), idx(j.dofs[2].axis)) * (180.0 / M_PI);
    const bool tait_bryan = j.dofs[0].axis != j.dofs[2].axis;
    const Vec3 alt = tait_bryan ? Vec3(e[0] + 180, 180 - e[1], e[2] + 180) : Vec3(e[0] + 180, -e[1], e[2] + 180);
    std::vector<double> best = theta;
    double best_cost = 1e300;
    for (const Vec3& c : {e, alt}) {
      std::vector<double> cand(3);
      double cost = 0;
      for (int k = 0; k < 3; ++k) {
        // The whole-turn copy within the limits nearest the previous value (or the least outside).
        double best_v = c[k], best_c = 1e300;
        for (int turns = -3; turns <= 3; ++turns) {
          const double v = c[k] + 360.0 * turns;
          const double over = std::max({0.0, j.dofs[size_t(k)].min_deg - v, v - j.dofs[size_t(k)].max_deg});
          const double cv = 1e3 * over + std::abs(v - theta[size_t(k)]);
          if (cv < best_c) {
            best_c = cv;
            best_v = v;
          }
        }
        cand[size_t(k)] = best_v;
        cost += best_c;
      }
      if (cost < best_cost) {
        best_cost = cost;
        best = cand;
      }
    }
    for (size_t k = 0; k < 3; ++k) best[k] = std::clamp(best[k], j.dofs[k].min_deg, j.dofs[k].max_deg);
    theta = best;
  }
  for (int it = 0; it < 20; ++it) {
    const Eigen::Matrix<double, 9, 1> r0 = residual(theta);
    if (r0.norm() < 1e-10) break;
    Eigen::MatrixXd J(9, long(n));
    for (size_t k = 0; k < n; ++k) {
      std::vector<double> a = theta, b = theta;
      a[k] += 1e-3;
      b[k] -= 1e-3;
      J.col(long(k)) = (residual(a) - residual(b)) / 2e-3;
    }
    const Eigen::VectorXd step =
        (J.transpose() * J + 1e-9 * Eigen::MatrixXd::Identity(long(n), long(n))).ldlt().solve(-J.transpose() * r0);
    std::vector<double> next = theta;
    for (size_t k = 0; k < n; ++k)
      next[k] = std::clamp(theta[k] + std::clamp(step[long(k)], -45.0, 45.0), j.dofs[k].min_deg, j.dofs[k].max_deg);
    if (residual(next).norm() >= r0.norm() - 1e-12) break;
    theta = next;
  }
  return theta;
}

}  // namespace

RetargetMap parse_retarget_map(const std::string& text, const std::string& name) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, or out_of_range for a huge number
    throw Error(name + ": malformed JSON (" + std::string(e.what()) + ")");
  }
  if (!j.is_object()) throw Error(name + ": a map is a JSON object with a \"joints\" object");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (it.key() != "joints" && it.key() != "scale" && it.key() != "every")
      throw Error(name + ": " + it.key() + ": unknown key (expected joints, scale, every)");
  RetargetMap m;
  if (!j.contains("joints") || !j["joints"].is_object() || j["joints"].empty())
    throw Error(name + ": joints: expected an object mapping BVH joint names to scene joint names");
  for (auto it = j["joints"].begin(); it != j["joints"].end(); ++it) {
    if (!it->is_string()) throw Error(name + ": joints." + it.key() + ": expected a scene joint name");
    m.joints.emplace_back(it.key(), it->get<std::string>());
  }
  if (j.contains("scale")) {
    if (!j["scale"].is_number() || !(j["scale"].get<double>() > 0))
      throw Error(name + ": scale: expected a positive number of metres per BVH unit");
    m.scale = j["scale"];
  }
  if (j.contains("every")) {
    if (!j["every"].is_number_integer() || j["every"].get<long>() < 1 || j["every"].get<long>() > 100000)
      throw Error(name + ": every: expected an integer within [1, 100000]");
    m.every = j["every"];
  }
  return m;
}

Scene retarget_bvh(const Bvh& bvh, const Scene& target, const RetargetMap& map) {
  const Skeleton& sk = target.skeleton;
  check(!map.joints.empty(), "retarget: the map names no joints");
  check(bvh.frames > 0, "retarget: the BVH has no frames");
  std::vector<int> source(sk.joints.size(), -1);  // BVH joint driving each scene joint
  for (const auto& [b, t] : map.joints) {
    int bi = -1;
    for (size_t i = 0; i < bvh.joints.size(); ++i)
      if (bvh.joints[i].name == b && !bvh.joints[i].end_site) bi = int(i);
    check(bi >= 0, "retarget: the BVH has no joint '" + b + "'");
    const int ti = sk.find(t);
    check(ti >= 0, "retarget: the scene has no joint '" + t + "'");
    check(source[size_t(ti)] < 0, "retarget: scene joint '" + t + "' is mapped twice");
    source[size_t(ti)] = bi;
  }
  const std::vector<Iso3> bvh_rest = bvh_world(bvh, -1);
  const Pose base = sk.rest_pose();  // the pose that corresponds to the BVH's zero pose
  const std::vector<Iso3> rest = sk.forward(base);
  // The root's travel: BVH units to metres from the two hip (root) heights unless given.
  double scale = map.scale;
  if (!(scale > 0)) {
    const double bvh_h = bvh_rest[0].translation().y() - [&] {
      double lo = 1e300;
      for (const auto& w : bvh_rest) lo = std::min(lo, w.translation().y());
      return lo;
    }();
    double lo = 1e300;
    for (const auto& w : rest) lo = std::min(lo, w.translation().y());
    const double t_h = rest[0].translation().y() - lo;
    scale = bvh_h > 1e-9 && t_h > 1e-9 ? t_h / bvh_h : 1.0;
  }
  Scene out = target;
  out.animation.keys.clear();
  Pose pose = base;
  const Vec3 root0 = bvh_world(bvh, 0)[0].translation();
  for (int f = 0; f < bvh.frames; f += map.every) {
    const std::vector<Iso3> bw = bvh_world(bvh, f);
    std::vector<Iso3> world(sk.joints.size());
    // Parents first: each mapped joint takes its BVH joint's turn from rest, in the world.
    for (size_t i = 0; i < sk.joints.size(); ++i) {
      const Joint& j = sk.joints[i];
      const int off = j.dofs.empty() ? 0 : sk.dof_offset(int(i));
      if (source[i] >= 0 && !j.dofs.empty()) {
        const Mat3 turn = bw[size_t(source[i])].linear() * bvh_rest[size_t(source[i])].linear().transpose();
        const Mat3 want_world = turn * rest[i].linear();
        const Mat3 parent = j.parent < 0 ? Mat3::Identity() : Mat3(world[size_t(j.parent)].linear());
        const Mat3 local = euler_xyz_deg(j.rest_rotation).transpose() * parent.transpose() * want_world;
        std::vector<double> th(j.dofs.size());
        for (size_t d = 0; d < j.dofs.size(); ++d) th[d] = pose.dofs[off + long(d)];
        th = fit_dofs(j, local, th);
        for (size_t d = 0; d < j.dofs.size(); ++d) pose.dofs[off + long(d)] = th[d];
      }
      Iso3 l = Iso3::Identity();
      l.translation() = j.offset + (j.translate ? pose.root : Vec3::Zero());
      Mat3 r = euler_xyz_deg(j.rest_rotation);
      for (size_t d = 0; d < j.dofs.size(); ++d) r = r * axis_rotation_deg(j.dofs[d].axis, pose.dofs[off + long(d)]);
      l.linear() = r;
      world[i] = j.parent < 0 ? l : world[size_t(j.parent)] * l;
    }
    if (sk.joints[0].translate) pose.root = base.root + scale * (bw[0].translation() - root0);
    KeyPosture k;
    k.time = f * bvh.frame_time;
    for (size_t i = 0; i < sk.joints.size(); ++i) {
      if (sk.joints[i].dofs.empty()) continue;
      std::vector<double> v;
      for (size_t d = 0; d < sk.joints[i].dofs.size(); ++d) v.push_back(pose.dofs[sk.dof_offset(int(i)) + long(d)]);
      k.joints[sk.joints[i].name] = v;
    }
    if (sk.joints[0].translate) k.root = pose.root;
    out.animation.keys.push_back(k);
    if (f + map.every >= bvh.frames && f != bvh.frames - 1) f = bvh.frames - 1 - map.every;
  }
  // Through the scene reader: every key within the target's limits and counts.
  Scene checked = parse_scene(scene_to_json(out), "retarget", target.directory, false);
  for (size_t i = 0; i < checked.muscles.size(); ++i) {
    checked.muscles[i].sculpted = target.muscles[i].sculpted;
    checked.muscles[i].sculpt_file = target.muscles[i].sculpt_file;
    checked.muscles[i].sculpt_digest = target.muscles[i].sculpt_digest;
  }
  checked.skin_layers = target.skin_layers;
  return checked;
}

}  // namespace leman::model
