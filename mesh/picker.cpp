// Embree 3: one device, a static scene, a dynamic (refit) scene, and a scene of instances, each
// the placement of a mesh's own scene.
#include "mesh/picker.h"

#include <embree3/rtcore.h>

#include <limits>
#include <string>
#include <vector>

#include "core/error.h"

namespace leman::mesh {

struct Picker::Impl {
  RTCDevice device = nullptr;
  RTCScene fixed = nullptr, moving = nullptr, placed = nullptr;
  bool fixed_dirty = false, moving_dirty = false, placed_dirty = false;
  enum class Kind { fixed, deforming, placed };
  struct Entry {
    RTCGeometry geometry;  // the triangles (for a placed mesh, inside `own`)
    Kind kind;
    unsigned id;  // Embree geometry id in its scene (the instance's, for a placed mesh)
    long vertices;
    RTCScene own = nullptr;           // a placed mesh's own scene
    RTCGeometry instance = nullptr;   // and its instance in `placed`
    Aff3 world_from_local = Aff3::Identity();  // a placed mesh's transform
  };
  std::vector<Entry> meshes;

  Impl() {
    device = rtcNewDevice(nullptr);
    check(device != nullptr, "picker: Embree could not create a device");
    fixed = rtcNewScene(device);
    moving = rtcNewScene(device);
    placed = rtcNewScene(device);
    // Robust (watertight) intersection: a click exactly on a vertex or an edge, where the mesh's
    // triangles meet, hits one of them instead of falling through to what is behind.
    rtcSetSceneFlags(fixed, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneFlags(moving, RTC_SCENE_FLAG_DYNAMIC | RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(moving, RTC_BUILD_QUALITY_LOW);
    rtcSetSceneFlags(placed, RTC_SCENE_FLAG_DYNAMIC | RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(placed, RTC_BUILD_QUALITY_LOW);
    rtcCommitScene(fixed);
    rtcCommitScene(moving);
    rtcCommitScene(placed);
  }
  ~Impl() {
    for (auto& m : meshes) {
      rtcReleaseGeometry(m.geometry);
      if (m.instance) rtcReleaseGeometry(m.instance);
      if (m.own) rtcReleaseScene(m.own);
    }
    rtcReleaseScene(fixed);
    rtcReleaseScene(moving);
    rtcReleaseScene(placed);
    rtcReleaseDevice(device);
  }
};

namespace {

// Embree asserts on coordinates that are not finite in single precision: nothing past this
// reaches it (1e30 m leaves its arithmetic room to stay finite).
constexpr double kMaxPickCoordinate = 1e30;

bool pickable(const Positions& v) {
  return v.size() == 0 || (v.allFinite() && v.cwiseAbs().maxCoeff() <= kMaxPickCoordinate);
}

void write_vertices(RTCGeometry g, const Positions& v) {
  auto* p = static_cast<float*>(rtcGetGeometryBufferData(g, RTC_BUFFER_TYPE_VERTEX, 0));
  for (long i = 0; i < v.rows(); ++i)
    for (int k = 0; k < 3; ++k) p[3 * i + k] = float(v(i, k));
}

}  // namespace

Picker::Picker() : impl_(std::make_unique<Impl>()) {}
Picker::~Picker() = default;

namespace {

RTCGeometry triangle_geometry(RTCDevice device, const Positions& v, const Triangles& f) {
  check(pickable(v), "picker: a vertex is not finite or lies more than 1e30 m from the origin");
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k)
      check(f(t, k) >= 0 && f(t, k) < v.rows(),
            "picker: triangle " + std::to_string(t) + " has an invalid vertex index");
  RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                          size_t(v.rows()));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), size_t(f.rows())));
  for (long t = 0; t < f.rows(); ++t)
    for (int k = 0; k < 3; ++k) idx[3 * t + k] = unsigned(f(t, k));
  write_vertices(g, v);
  return g;
}

}  // namespace

int Picker::add_mesh(const Positions& v, const Triangles& f, bool deforming) {
  RTCGeometry g = triangle_geometry(impl_->device, v, f);
  // A deforming mesh keeps its tree topology and only refits its boxes on update.
  if (deforming) rtcSetGeometryBuildQuality(g, RTC_BUILD_QUALITY_REFIT);
  rtcCommitGeometry(g);
  RTCScene scene = deforming ? impl_->moving : impl_->fixed;
  const unsigned id = rtcAttachGeometry(scene, g);
  (deforming ? impl_->moving_dirty : impl_->fixed_dirty) = true;
  impl_->meshes.push_back({g, deforming ? Impl::Kind::deforming : Impl::Kind::fixed, id, long(v.rows())});
  return int(impl_->meshes.size()) - 1;
}

int Picker::add_placed_mesh(const Positions& v, const Triangles& f) {
  RTCGeometry g = triangle_geometry(impl_->device, v, f);
  rtcCommitGeometry(g);
  RTCScene own = rtcNewScene(impl_->device);
  rtcSetSceneFlags(own, RTC_SCENE_FLAG_ROBUST);
  rtcAttachGeometry(own, g);
  rtcCommitScene(own);
  RTCGeometry inst = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_INSTANCE);
  rtcSetGeometryInstancedScene(inst, own);
  const float identity[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
  rtcSetGeometryTransform(inst, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, identity);
  rtcCommitGeometry(inst);
  const unsigned id = rtcAttachGeometry(impl_->placed, inst);
  impl_->placed_dirty = true;
  Impl::Entry e{g, Impl::Kind::placed, id, long(v.rows())};
  e.own = own;
  e.instance = inst;
  impl_->meshes.push_back(e);
  return int(impl_->meshes.size()) - 1;
}

void Picker::set_transform(int mesh, const Aff3& t) {
  check(mesh >= 0 && mesh < int(impl_->meshes.size()), "picker: no mesh " + std::to_string(mesh));
  auto& m = impl_->meshes[size_t(mesh)];
  check(m.kind == Impl::Kind::placed, "picker: mesh " + std::to_string(mesh) + " is not a placed mesh");
  check(t.matrix().allFinite() && t.matrix().cwiseAbs().maxCoeff() <= kMaxPickCoordinate,
        "picker: a placement must be finite (and within 1e30)");
  float x[12];
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 3; ++r) x[3 * c + r] = float(t.matrix()(r, c));
  rtcSetGeometryTransform(m.instance, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, x);
  rtcCommitGeometry(m.instance);
  m.world_from_local = t;
  impl_->placed_dirty = true;
}

void Picker::update(int mesh, const Positions& v) {
  check(mesh >= 0 && mesh < int(impl_->meshes.size()), "picker: no mesh " + std::to_string(mesh));
  auto& m = impl_->meshes[size_t(mesh)];
  check(m.kind != Impl::Kind::placed, "picker: mesh " + std::to_string(mesh) + " is placed: move it with set_transform");
  check(v.rows() == m.vertices, "picker: mesh " + std::to_string(mesh) + " has " +
                                    std::to_string(m.vertices) + " vertices, got " +
                                    std::to_string(v.rows()));
  if (!pickable(v)) return;  // a skin gone non-finite keeps its last pickable positions
  write_vertices(m.geometry, v);
  rtcUpdateGeometryBuffer(m.geometry, RTC_BUFFER_TYPE_VERTEX, 0);
  rtcCommitGeometry(m.geometry);
  (m.kind == Impl::Kind::deforming ? impl_->moving_dirty : impl_->fixed_dirty) = true;
}

namespace {

// A ray Embree can take: finite, within the coordinates meshes may have, with a direction.
bool pickable_ray(const Vec3& origin, const Vec3& direction) {
  return origin.allFinite() && direction.allFinite() && origin.cwiseAbs().maxCoeff() <= kMaxPickCoordinate &&
         direction.cwiseAbs().maxCoeff() <= kMaxPickCoordinate && direction.squaredNorm() != 0;
}

// The nearest hit in `scene` closer than `tfar`, or false.
bool intersect(RTCScene scene, const Vec3& origin, const Vec3& direction, float tfar, RTCRayHit& rh) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  rh = RTCRayHit{};
  rh.ray.org_x = float(origin.x());
  rh.ray.org_y = float(origin.y());
  rh.ray.org_z = float(origin.z());
  rh.ray.dir_x = float(direction.x());
  rh.ray.dir_y = float(direction.y());
  rh.ray.dir_z = float(direction.z());
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = tfar;
  rh.ray.mask = ~0u;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene, &ctx, &rh);
  return rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
}

// The hit of world ray (origin, direction) on `mesh` as Embree reported it.
PickHit hit_of(const RTCRayHit& rh, int mesh, const Vec3& origin, const Vec3& direction) {
  PickHit h;
  h.mesh = mesh;
  h.triangle = int(rh.hit.primID);
  h.u = rh.hit.u;
  h.v = rh.hit.v;
  h.distance = rh.ray.tfar;
  h.point = origin + h.distance * direction;
  return h;
}

}  // namespace

std::optional<PickHit> Picker::pick(const Vec3& origin, const Vec3& direction) {
  if (!pickable_ray(origin, direction)) return std::nullopt;  // a ray Embree could not take hits nothing
  if (impl_->fixed_dirty) rtcCommitScene(impl_->fixed);
  if (impl_->moving_dirty) rtcCommitScene(impl_->moving);
  if (impl_->placed_dirty) rtcCommitScene(impl_->placed);
  impl_->fixed_dirty = impl_->moving_dirty = impl_->placed_dirty = false;
  std::optional<PickHit> best;
  for (const Impl::Kind kind : {Impl::Kind::fixed, Impl::Kind::deforming, Impl::Kind::placed}) {
    RTCScene scene = kind == Impl::Kind::fixed ? impl_->fixed : kind == Impl::Kind::deforming ? impl_->moving : impl_->placed;
    RTCRayHit rh;
    if (!intersect(scene, origin, direction, best ? float(best->distance) : std::numeric_limits<float>::infinity(), rh))
      continue;
    const unsigned id = kind == Impl::Kind::placed ? rh.hit.instID[0] : rh.hit.geomID;
    int mesh = -1;
    for (size_t i = 0; i < impl_->meshes.size(); ++i)
      if (impl_->meshes[i].kind == kind && impl_->meshes[i].id == id) mesh = int(i);
    best = hit_of(rh, mesh, origin, direction);
  }
  return best;
}

std::optional<PickHit> Picker::pick_mesh(int mesh, const Vec3& origin, const Vec3& direction) {
  check(mesh >= 0 && mesh < int(impl_->meshes.size()), "picker: no mesh " + std::to_string(mesh));
  const auto& m = impl_->meshes[size_t(mesh)];
  check(m.kind == Impl::Kind::placed, "picker: mesh " + std::to_string(mesh) + " is not a placed mesh");
  check(m.world_from_local.matrix().determinant() != 0, "picker: mesh " + std::to_string(mesh) + " has a singular placement");
  // The ray in the mesh's own frame: an affine map keeps the ray's parameter t, so the hit's
  // distance is the world one.
  const Aff3 local_from_world = m.world_from_local.inverse();
  const Vec3 o = local_from_world * origin, d = local_from_world.linear() * direction;
  if (!pickable_ray(origin, direction) || !pickable_ray(o, d)) return std::nullopt;
  RTCRayHit rh;
  if (!intersect(m.own, o, d, std::numeric_limits<float>::infinity(), rh)) return std::nullopt;
  return hit_of(rh, mesh, origin, direction);
}

}  // namespace leman::mesh
