// Scene renderer: GLSL 330 core shaders, CPU-built bone/joint/grid geometry, cached GL buffers
// re-filled every frame (grown only when a frame needs more room).
#include "ui/renderer.h"

#define GL_GLEXT_PROTOTYPES
#include <GL/gl.h>
#include <GL/glext.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

#include "core/error.h"

namespace leman::ui {
namespace {

// Lighting in eye space: a warm key from the upper left, a cool fill from the right, a sky/ground
// hemisphere ambient and a view-dependent rim, so silhouettes separate from the background.
// Colours are treated as sRGB: lit in linear space, re-encoded on output.
constexpr double kPi = 3.14159265358979323846;

const char* kMeshVertex = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
uniform mat4 u_view;
uniform mat4 u_projection;
out vec3 v_normal;
out vec3 v_eye_position;
void main() {
  vec4 p = u_view * vec4(a_position, 1.0);
  v_eye_position = p.xyz;
  v_normal = mat3(u_view) * a_normal;
  gl_Position = u_projection * p;
}
)";

const char* kMeshFragment = R"(#version 330 core
in vec3 v_normal;
in vec3 v_eye_position;
uniform vec4 u_color;
uniform vec3 u_up;
uniform float u_rim;
uniform int u_unlit;
out vec4 frag_color;
const vec3 kKeyDir = normalize(vec3(-0.45, 0.60, 0.66));
const vec3 kFillDir = normalize(vec3(0.75, 0.05, 0.45));
void main() {
  if (u_unlit != 0) { frag_color = u_color; return; }
  vec3 n = normalize(v_normal);
  if (!gl_FrontFacing) n = -n;
  vec3 v = normalize(-v_eye_position);
  vec3 albedo = pow(u_color.rgb, vec3(2.2));
  float hemi = 0.5 + 0.5 * dot(n, u_up);
  vec3 ambient = mix(vec3(0.05, 0.045, 0.04), vec3(0.16, 0.18, 0.21), hemi);
  float key = max(dot(n, kKeyDir), 0.0);
  float fill = max(dot(n, kFillDir), 0.0);
  vec3 diffuse = key * vec3(1.0, 0.96, 0.90) * 0.95 + fill * vec3(0.70, 0.80, 1.0) * 0.30;
  float spec_key = pow(max(dot(n, normalize(kKeyDir + v)), 0.0), 40.0) * key;
  float spec_fill = pow(max(dot(n, normalize(kFillDir + v)), 0.0), 24.0) * fill;
  float facing = max(dot(n, v), 0.0);
  float rim = pow(1.0 - facing, 3.0) * u_rim;
  vec3 c = albedo * (ambient + diffuse) + vec3(0.22 * spec_key + 0.06 * spec_fill)
         + rim * mix(vec3(0.55, 0.65, 0.80), albedo, 0.35);
  float alpha = u_color.a;
  if (alpha < 1.0) alpha = clamp(alpha + (1.0 - alpha) * 0.55 * pow(1.0 - facing, 2.0), 0.0, 1.0);
  frag_color = vec4(pow(c, vec3(1.0 / 2.2)), alpha);
}
)";

// Coloured lines and triangles (grid, contact shadow), faded with distance from a centre.
const char* kColorVertex = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec4 a_color;
uniform mat4 u_view_projection;
out vec4 v_color;
out vec3 v_world;
void main() {
  v_color = a_color;
  v_world = a_position;
  gl_Position = u_view_projection * vec4(a_position, 1.0);
}
)";

const char* kColorFragment = R"(#version 330 core
in vec4 v_color;
in vec3 v_world;
uniform vec3 u_fade_center;
uniform vec2 u_fade_radii;
out vec4 frag_color;
void main() {
  float d = length(v_world.xz - u_fade_center.xz);
  float fade = 1.0 - smoothstep(u_fade_radii.x, u_fade_radii.y, d);
  frag_color = vec4(v_color.rgb, v_color.a * fade);
}
)";

struct MeshVertex {
  float position[3];
  float normal[3];
};

struct ColorVertex {
  float position[3];
  float color[4];
};

struct MeshData {
  std::vector<MeshVertex> vertices;
  std::vector<GLuint> indices;
};

void add_vertex(MeshData& m, const Vec3& p, const Vec3& n) {
  m.vertices.push_back(
      {{float(p.x()), float(p.y()), float(p.z())}, {float(n.x()), float(n.y()), float(n.z())}});
}

void add_color_vertex(std::vector<ColorVertex>& out, const Vec3& p, const Eigen::Vector4f& c) {
  out.push_back({{float(p.x()), float(p.y()), float(p.z())}, {c[0], c[1], c[2], c[3]}});
}

// Area-weighted vertex normals: the unnormalised face cross product is twice the face area.
MeshData smooth_mesh(const DrawMesh& mesh, const char* what) {
  const Positions& v = mesh.vertices;
  const Triangles& f = mesh.triangles;
  MeshData out;
  if (v.rows() == 0 || f.rows() == 0) return out;
  check(f.minCoeff() >= 0 && f.maxCoeff() < v.rows(), std::string("renderer: ") + what +
                                                          " has a triangle index outside [0, " +
                                                          std::to_string(v.rows()) + ")");
  Positions normals = Positions::Zero(v.rows(), 3);
  for (Eigen::Index t = 0; t < f.rows(); ++t) {
    const Vec3 a = v.row(f(t, 0)), b = v.row(f(t, 1)), c = v.row(f(t, 2));
    const Vec3 n = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k) normals.row(f(t, k)) += n.transpose();
  }
  out.vertices.reserve(size_t(v.rows()));
  for (Eigen::Index i = 0; i < v.rows(); ++i) {
    const Vec3 n = normals.row(i);
    const double len = n.norm();
    add_vertex(out, v.row(i), len > 0 ? Vec3(n / len) : Vec3::UnitY());
  }
  out.indices.assign(f.data(), f.data() + f.size());
  return out;
}

// Any unit vector perpendicular to d.
Vec3 perpendicular(const Vec3& d) {
  const Vec3 axis = std::abs(d.y()) < 0.9 ? Vec3::UnitY() : Vec3::UnitX();
  return d.cross(axis).normalized();
}

// Octahedral bones (the classic rigging-tool shape): a square ring at 12% of the length, tapering
// to points at both joints; flat shaded so the facets read.
MeshData bone_mesh(const std::vector<std::pair<Vec3, Vec3>>& bones, double max_half_width) {
  MeshData out;
  for (const auto& [head, tail] : bones) {
    const Vec3 axis = tail - head;
    const double length = axis.norm();
    if (length <= 0) continue;
    const Vec3 d = axis / length;
    const Vec3 u = perpendicular(d), w = d.cross(u);
    const double r = std::min(0.085 * length, max_half_width);
    const Vec3 mid = head + 0.12 * axis;
    const Vec3 ring[4] = {mid + r * u, mid + r * w, mid - r * u, mid - r * w};
    for (int k = 0; k < 4; ++k) {
      const Vec3& p = ring[k];
      const Vec3& q = ring[(k + 1) % 4];
      for (const Vec3* tip : {&head, &tail}) {
        // Order each face counter-clockwise seen from outside.
        const bool to_tail = tip == &tail;
        const Vec3& a = to_tail ? p : q;
        const Vec3& b = to_tail ? q : p;
        const Vec3 n = (b - a).cross(*tip - a).normalized();
        const GLuint base = GLuint(out.vertices.size());
        add_vertex(out, a, n);
        add_vertex(out, b, n);
        add_vertex(out, *tip, n);
        out.indices.insert(out.indices.end(), {base, base + 1, base + 2});
      }
    }
  }
  return out;
}

// Unit icosphere, one subdivision: 80 faces, round enough at joint size.
MeshData unit_sphere() {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3> p = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                         {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<int, 3>> faces = {
      {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
      {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
      {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  std::vector<std::array<int, 3>> fine;
  for (const auto& f : faces) {
    int m[3];
    for (int k = 0; k < 3; ++k) {
      m[k] = int(p.size());
      p.push_back(0.5 * (p[size_t(f[k])] + p[size_t(f[(k + 1) % 3])]));
    }
    fine.push_back({f[0], m[0], m[2]});
    fine.push_back({f[1], m[1], m[0]});
    fine.push_back({f[2], m[2], m[1]});
    fine.push_back({m[0], m[1], m[2]});
  }
  MeshData out;
  for (const Vec3& q : p) add_vertex(out, q.normalized(), q.normalized());
  for (const auto& f : fine)
    out.indices.insert(out.indices.end(), {GLuint(f[0]), GLuint(f[1]), GLuint(f[2])});
  return out;
}

MeshData joint_mesh(const std::vector<Vec3>& joints, double radius, const MeshData& sphere) {
  MeshData out;
  for (const Vec3& c : joints) {
    const GLuint base = GLuint(out.vertices.size());
    for (const MeshVertex& s : sphere.vertices) {
      const Vec3 n(s.normal[0], s.normal[1], s.normal[2]);
      add_vertex(out, c + radius * n, n);
    }
    for (GLuint i : sphere.indices) out.indices.push_back(base + i);
  }
  return out;
}

// A "nice" grid spacing (1, 2 or 5 times a power of ten) of at least `step`.
double nice_step(double step) {
  const double p = std::pow(10.0, std::floor(std::log10(step)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (m * p >= step) return m * p;
  }
  return 10 * p;
}

struct Grid {
  std::vector<ColorVertex> lines;
  Vec3 center;
  double extent = 0;  // half-size, world units
};

// Floor lines on y = floor_y around the scene's footprint, aligned with the world origin; every
// fifth line is brighter and the world x / z axes are tinted when they cross the grid.
Grid floor_grid(const Box3& scene, double floor_y) {
  Grid g;
  const Vec3 size = scene.max - scene.min;
  const double radius = std::max(0.5 * size.norm(), 1e-6);
  const double spacing = nice_step(radius / 6);
  const double major = 5 * spacing;
  const Vec3 mid = 0.5 * (scene.min + scene.max);
  g.center =
      Vec3(std::round(mid.x() / major) * major, floor_y, std::round(mid.z() / major) * major);
  const int half = int(std::ceil(1.6 * radius / spacing));
  g.extent = half * spacing;
  const Eigen::Vector4f minor_color(0.55f, 0.57f, 0.60f, 0.16f);
  const Eigen::Vector4f major_color(0.62f, 0.64f, 0.68f, 0.34f);
  const Eigen::Vector4f x_axis(0.80f, 0.32f, 0.30f, 0.60f), z_axis(0.32f, 0.48f, 0.85f, 0.60f);
  for (int i = -half; i <= half; ++i) {
    const double x = g.center.x() + i * spacing, z = g.center.z() + i * spacing;
    const bool is_major = (std::abs(i) % 5) == 0;
    const Eigen::Vector4f& base = is_major ? major_color : minor_color;
    const bool on_z_axis = std::abs(x) < 1e-3 * spacing;  // the line x = 0 is the z axis
    const bool on_x_axis = std::abs(z) < 1e-3 * spacing;
    add_color_vertex(g.lines, Vec3(x, floor_y, g.center.z() - g.extent), on_z_axis ? z_axis : base);
    add_color_vertex(g.lines, Vec3(x, floor_y, g.center.z() + g.extent), on_z_axis ? z_axis : base);
    add_color_vertex(g.lines, Vec3(g.center.x() - g.extent, floor_y, z), on_x_axis ? x_axis : base);
    add_color_vertex(g.lines, Vec3(g.center.x() + g.extent, floor_y, z), on_x_axis ? x_axis : base);
  }
  return g;
}

// Soft contact shadow: a dark ellipse under the scene footprint fading to nothing at its rim.
std::vector<ColorVertex> contact_shadow(const Box3& scene, double floor_y) {
  std::vector<ColorVertex> tris;
  const Vec3 mid = 0.5 * (scene.min + scene.max);
  const double rx = 0.75 * (scene.max.x() - scene.min.x()) + 1e-6;
  const double rz = 0.75 * (scene.max.z() - scene.min.z()) + 1e-6;
  const double y = floor_y + 1e-4 * std::max(rx, rz);
  const Eigen::Vector4f dark(0.0f, 0.0f, 0.0f, 0.32f), clear(0.0f, 0.0f, 0.0f, 0.0f);
  const int segments = 48;
  for (int k = 0; k < segments; ++k) {
    const double a0 = 2 * kPi * k / segments, a1 = 2 * kPi * (k + 1) / segments;
    add_color_vertex(tris, Vec3(mid.x(), y, mid.z()), dark);
    add_color_vertex(tris, Vec3(mid.x() + rx * std::cos(a1), y, mid.z() + rz * std::sin(a1)),
                     clear);
    add_color_vertex(tris, Vec3(mid.x() + rx * std::cos(a0), y, mid.z() + rz * std::sin(a0)),
                     clear);
  }
  return tris;
}

Box3 scene_box(const SceneView& view) {
  Box3 box;
  auto add_mesh = [&](const DrawMesh& m) {
    for (Eigen::Index i = 0; i < m.vertices.rows(); ++i) box.extend(Vec3(m.vertices.row(i)));
  };
  add_mesh(view.skin);
  for (const DrawMesh& m : view.muscles) add_mesh(m);
  for (const auto& [a, b] : view.bones) {
    box.extend(a);
    box.extend(b);
  }
  for (const Vec3& j : view.joints) box.extend(j);
  return box;
}

std::string hex(unsigned code) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04x", code);
  return buf;
}

GLuint compile_shader(GLenum type, const char* source, const char* name) {
  const GLuint shader = glCreateShader(type);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[4096] = {0};
    glGetShaderInfoLog(shader, sizeof log, nullptr, log);
    glDeleteShader(shader);
    throw Error(std::string("renderer: shader '") + name + "' does not compile:\n" + log);
  }
  return shader;
}

GLuint link_program(const char* vertex, const char* fragment, const char* name) {
  const GLuint vs = compile_shader(GL_VERTEX_SHADER, vertex, name);
  GLuint fs = 0;
  try {
    fs = compile_shader(GL_FRAGMENT_SHADER, fragment, name);
  } catch (...) {
    glDeleteShader(vs);
    throw;
  }
  const GLuint program = glCreateProgram();
  glAttachShader(program, vs);
  glAttachShader(program, fs);
  glLinkProgram(program);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[4096] = {0};
    glGetProgramInfoLog(program, sizeof log, nullptr, log);
    glDeleteProgram(program);
    throw Error(std::string("renderer: shader program '") + name + "' does not link:\n" + log);
  }
  return program;
}

// One vertex array with its vertex and index buffers; capacities only grow.
struct GpuBuffer {
  GLuint vao = 0, vbo = 0, ebo = 0;
  size_t vbo_bytes = 0, ebo_bytes = 0;
  GLsizei count = 0;
};

void fill(GLenum target, const void* data, size_t bytes, size_t& capacity) {
  if (bytes > capacity) {
    glBufferData(target, GLsizeiptr(bytes), data, GL_DYNAMIC_DRAW);
    capacity = bytes;
  } else if (bytes > 0) {
    glBufferSubData(target, 0, GLsizeiptr(bytes), data);
  }
}

// Joint spheres scale with the typical bone, within bounds set by the scene size.
double joint_radius(const std::vector<std::pair<Vec3, Vec3>>& bones, double scene_radius) {
  std::vector<double> lengths;
  for (const auto& [a, b] : bones) lengths.push_back((b - a).norm());
  if (lengths.empty()) return 0.015 * scene_radius;
  std::nth_element(lengths.begin(), lengths.begin() + long(lengths.size() / 2), lengths.end());
  return std::clamp(0.06 * lengths[lengths.size() / 2], 0.008 * scene_radius, 0.03 * scene_radius);
}

// Everything a frame draws, built on the CPU before any GL call so a bad mesh throws early.
struct Frame {
  MeshData skin, bones, joints;
  std::vector<MeshData> muscles;
  Box3 box;
  Eigen::Matrix4f view, projection, view_projection;
  Eigen::Vector3f up_eye;  // world +y in eye space, for the hemisphere ambient
  Eigen::Vector4f skin_color;
};

Frame build_frame(const SceneView& view, const Camera& camera, double aspect,
                  const MeshData& sphere) {
  Frame f;
  f.skin = smooth_mesh(view.skin, "skin");
  for (size_t i = 0; i < view.muscles.size(); ++i)
    f.muscles.push_back(smooth_mesh(view.muscles[i], ("muscle " + std::to_string(i)).c_str()));
  f.box = scene_box(view);
  const double radius = f.box.empty() ? 1.0 : std::max(0.5 * (f.box.max - f.box.min).norm(), 1e-6);
  f.bones = bone_mesh(view.bones, 0.045 * radius);
  f.joints = joint_mesh(view.joints, joint_radius(view.bones, radius), sphere);
  const Mat4 view_m = camera.view(), projection_m = camera.projection(aspect);
  f.view = view_m.cast<float>();
  f.projection = projection_m.cast<float>();
  f.view_projection = (projection_m * view_m).cast<float>();
  f.up_eye = (view_m.block<3, 3>(0, 0) * Vec3::UnitY()).cast<float>();
  f.skin_color = view.skin.color;
  f.skin_color[3] = std::clamp(view.skin_alpha, 0.0f, 1.0f);
  return f;
}

}  // namespace

struct Renderer::Impl {
  GLuint mesh_program = 0, color_program = 0;
  GLint u_view = -1, u_projection = -1, u_color = -1, u_up = -1, u_rim = -1, u_unlit = -1;
  GLint u_view_projection = -1, u_fade_center = -1, u_fade_radii = -1;
  std::vector<GpuBuffer> meshes;  // one per mesh drawn in a frame, reused across frames
  GpuBuffer colors;               // grid lines, then the contact shadow
  MeshData sphere = unit_sphere();

  void reserve_meshes(size_t count);
  void upload_mesh(GpuBuffer& b, const MeshData& m);
  void draw_mesh(const GpuBuffer& b, const Eigen::Vector4f& color, float rim, bool unlit);
  void draw_colors(const std::vector<ColorVertex>& v, GLenum mode, const Vec3& center, float inner,
                   float outer);
  void use_mesh_program(const Frame& f);

  // The frame's passes, in order. Mesh slots: skin, bones, joints, then one per muscle.
  void upload(const Frame& f);
  void draw_opaque(const SceneView& view, const Frame& f);
  void draw_floor(const SceneView& view, const Frame& f);
  void draw_skin(const SceneView& view, const Frame& f);
  void draw_rig(const Frame& f);
  void draw_line_list(const std::vector<GizmoLine>& lines, const Frame& f, bool depth_test);
};

void Renderer::Impl::reserve_meshes(size_t count) {
  while (meshes.size() < count) {
    GpuBuffer b;
    glGenVertexArrays(1, &b.vao);
    glGenBuffers(1, &b.vbo);
    glGenBuffers(1, &b.ebo);
    glBindVertexArray(b.vao);
    glBindBuffer(GL_ARRAY_BUFFER, b.vbo);
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, b.ebo);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(MeshVertex),
                          reinterpret_cast<void*>(offsetof(MeshVertex, position)));
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, sizeof(MeshVertex),
                          reinterpret_cast<void*>(offsetof(MeshVertex, normal)));
    glBindVertexArray(0);
    meshes.push_back(b);
  }
}

void Renderer::Impl::upload_mesh(GpuBuffer& b, const MeshData& m) {
  glBindVertexArray(b.vao);
  glBindBuffer(GL_ARRAY_BUFFER, b.vbo);
  fill(GL_ARRAY_BUFFER, m.vertices.data(), m.vertices.size() * sizeof(MeshVertex), b.vbo_bytes);
  fill(GL_ELEMENT_ARRAY_BUFFER, m.indices.data(), m.indices.size() * sizeof(GLuint), b.ebo_bytes);
  b.count = GLsizei(m.indices.size());
}

void Renderer::Impl::draw_mesh(const GpuBuffer& b, const Eigen::Vector4f& color, float rim,
                               bool unlit) {
  if (b.count == 0) return;
  glUniform4f(u_color, color[0], color[1], color[2], color[3]);
  glUniform1f(u_rim, rim);
  glUniform1i(u_unlit, unlit ? 1 : 0);
  glBindVertexArray(b.vao);
  glDrawElements(GL_TRIANGLES, b.count, GL_UNSIGNED_INT, nullptr);
}

void Renderer::Impl::draw_colors(const std::vector<ColorVertex>& v, GLenum mode, const Vec3& center,
                                 float inner, float outer) {
  if (v.empty()) return;
  if (colors.vao == 0) {
    glGenVertexArrays(1, &colors.vao);
    glGenBuffers(1, &colors.vbo);
    glBindVertexArray(colors.vao);
    glBindBuffer(GL_ARRAY_BUFFER, colors.vbo);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(ColorVertex),
                          reinterpret_cast<void*>(offsetof(ColorVertex, position)));
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 4, GL_FLOAT, GL_FALSE, sizeof(ColorVertex),
                          reinterpret_cast<void*>(offsetof(ColorVertex, color)));
  }
  glBindVertexArray(colors.vao);
  glBindBuffer(GL_ARRAY_BUFFER, colors.vbo);
  // Orphan the buffer before each re-fill so the driver need not wait for the previous draw.
  glBufferData(GL_ARRAY_BUFFER,
               GLsizeiptr(std::max(colors.vbo_bytes, v.size() * sizeof(ColorVertex))), nullptr,
               GL_STREAM_DRAW);
  colors.vbo_bytes = std::max(colors.vbo_bytes, v.size() * sizeof(ColorVertex));
  glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(v.size() * sizeof(ColorVertex)), v.data());
  glUniform3f(u_fade_center, float(center.x()), float(center.y()), float(center.z()));
  glUniform2f(u_fade_radii, inner, outer);
  glDrawArrays(mode, 0, GLsizei(v.size()));
}

Renderer::Renderer() : impl_(std::make_unique<Impl>()) {
  Impl& r = *impl_;
  r.mesh_program = link_program(kMeshVertex, kMeshFragment, "mesh");
  try {
    r.color_program = link_program(kColorVertex, kColorFragment, "color");
  } catch (...) {
    glDeleteProgram(r.mesh_program);
    throw;
  }
  r.u_view = glGetUniformLocation(r.mesh_program, "u_view");
  r.u_projection = glGetUniformLocation(r.mesh_program, "u_projection");
  r.u_color = glGetUniformLocation(r.mesh_program, "u_color");
  r.u_up = glGetUniformLocation(r.mesh_program, "u_up");
  r.u_rim = glGetUniformLocation(r.mesh_program, "u_rim");
  r.u_unlit = glGetUniformLocation(r.mesh_program, "u_unlit");
  r.u_view_projection = glGetUniformLocation(r.color_program, "u_view_projection");
  r.u_fade_center = glGetUniformLocation(r.color_program, "u_fade_center");
  r.u_fade_radii = glGetUniformLocation(r.color_program, "u_fade_radii");
}

Renderer::~Renderer() {
  Impl& r = *impl_;
  for (GpuBuffer& b : r.meshes) {
    glDeleteVertexArrays(1, &b.vao);
    glDeleteBuffers(1, &b.vbo);
    glDeleteBuffers(1, &b.ebo);
  }
  if (r.colors.vao) {
    glDeleteVertexArrays(1, &r.colors.vao);
    glDeleteBuffers(1, &r.colors.vbo);
  }
  glDeleteProgram(r.mesh_program);
  glDeleteProgram(r.color_program);
}

void Renderer::Impl::use_mesh_program(const Frame& f) {
  glUseProgram(mesh_program);
  glUniformMatrix4fv(u_view, 1, GL_FALSE, f.view.data());
  glUniformMatrix4fv(u_projection, 1, GL_FALSE, f.projection.data());
  glUniform3f(u_up, f.up_eye.x(), f.up_eye.y(), f.up_eye.z());
}

void Renderer::Impl::upload(const Frame& f) {
  reserve_meshes(3 + f.muscles.size());
  upload_mesh(meshes[0], f.skin);
  upload_mesh(meshes[1], f.bones);
  upload_mesh(meshes[2], f.joints);
  for (size_t i = 0; i < f.muscles.size(); ++i) upload_mesh(meshes[3 + i], f.muscles[i]);
}

// Muscles, and the skin when it is opaque: depth-tested and written, back faces culled.
void Renderer::Impl::draw_opaque(const SceneView& view, const Frame& f) {
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glEnable(GL_CULL_FACE);
  glCullFace(GL_BACK);
  glFrontFace(GL_CCW);
  glDisable(GL_BLEND);
  use_mesh_program(f);
  if (view.muscle_alpha >= 1)
    for (size_t i = 0; i < f.muscles.size(); ++i) {
      Eigen::Vector4f c = view.muscles[i].color;
      c[3] = 1;
      draw_mesh(meshes[3 + i], c, 0.35f, false);
    }
  if (f.skin_color[3] >= 1) draw_mesh(meshes[0], f.skin_color, 0.30f, false);
  // Everything after this is blended without depth writes. Colour "over"; alpha accumulates
  // coverage so an opaque background stays opaque in a PNG.
  glEnable(GL_BLEND);
  glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
  glDepthMask(GL_FALSE);
}

// Contact shadow and grid, depth-tested against the opaque layer only.
void Renderer::Impl::draw_floor(const SceneView& view, const Frame& f) {
  const Grid grid = floor_grid(f.box, view.floor_y);
  glUseProgram(color_program);
  glUniformMatrix4fv(u_view_projection, 1, GL_FALSE, f.view_projection.data());
  glDisable(GL_CULL_FACE);
  draw_colors(contact_shadow(f.box, view.floor_y), GL_TRIANGLES, grid.center, 1e30f, 2e30f);
  draw_colors(grid.lines, GL_LINES, grid.center, float(0.55 * grid.extent), float(grid.extent));
  glEnable(GL_CULL_FACE);
}

// Translucent skin: inner (back) faces first, then outer faces, so muscles show through and the
// far side of the body still reads; then the optional front-facing wire overlay.
void Renderer::Impl::draw_skin(const SceneView& view, const Frame& f) {
  use_mesh_program(f);
  if (view.muscle_alpha < 1) {  // translucent muscles first: they are inside the skin
    for (size_t i = 0; i < f.muscles.size(); ++i) {
      Eigen::Vector4f c = view.muscles[i].color;
      c[3] = std::max(view.muscle_alpha, 0.0f);
      if (c[3] > 0) draw_mesh(meshes[3 + i], c, 0.35f, false);
    }
  }
  const float alpha = f.skin_color[3];
  if (alpha > 0 && alpha < 1) {
    // The inner layer is fainter so the muscles behind it keep their colour.
    Eigen::Vector4f inner = f.skin_color;
    inner[3] *= 0.4f;
    glCullFace(GL_FRONT);
    draw_mesh(meshes[0], inner, 0.45f, false);
    glCullFace(GL_BACK);
    draw_mesh(meshes[0], f.skin_color, 0.45f, false);
  }
  if (view.wireframe) {
    Eigen::Vector4f wire = 0.75f * f.skin_color;
    wire[3] = 0.40f;
    glPolygonMode(GL_FRONT_AND_BACK, GL_LINE);
    glEnable(GL_POLYGON_OFFSET_LINE);
    glPolygonOffset(-1.0f, -1.0f);
    draw_mesh(meshes[0], wire, 0.0f, true);
    glDisable(GL_POLYGON_OFFSET_LINE);
    glPolygonMode(GL_FRONT_AND_BACK, GL_FILL);
  }
}

// Bones and joints sit inside the muscles: drawn over everything, depth-tested among themselves.
void Renderer::Impl::draw_rig(const Frame& f) {
  glDisable(GL_BLEND);
  glDepthMask(GL_TRUE);
  if (f.bones.indices.empty() && f.joints.indices.empty()) return;
  glClear(GL_DEPTH_BUFFER_BIT);
  use_mesh_program(f);
  draw_mesh(meshes[1], Eigen::Vector4f(0.93f, 0.90f, 0.80f, 1), 0.25f, false);
  draw_mesh(meshes[2], Eigen::Vector4f(0.96f, 0.80f, 0.42f, 1), 0.25f, false);
}

// Coloured world-space lines, blended, unfaded; depth-tested (without writing) or not.
void Renderer::Impl::draw_line_list(const std::vector<GizmoLine>& list, const Frame& f, bool depth_test) {
  if (list.empty()) return;
  std::vector<ColorVertex> lines;
  lines.reserve(2 * list.size());
  for (const GizmoLine& l : list) {
    add_color_vertex(lines, l.a, l.color);
    add_color_vertex(lines, l.b, l.color);
  }
  if (depth_test) glEnable(GL_DEPTH_TEST);
  else glDisable(GL_DEPTH_TEST);
  glDepthMask(GL_FALSE);
  glDisable(GL_CULL_FACE);
  glEnable(GL_BLEND);
  glBlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
  glUseProgram(color_program);
  glUniformMatrix4fv(u_view_projection, 1, GL_FALSE, f.view_projection.data());
  draw_colors(lines, GL_LINES, Vec3::Zero(), 1e30f, 2e30f);
  glEnable(GL_CULL_FACE);
}

void Renderer::draw(const SceneView& view, const Camera& camera, int width, int height) {
  check(width > 0 && height > 0,
        "renderer: invalid viewport " + std::to_string(width) + "x" + std::to_string(height));
  Impl& r = *impl_;
  const Frame f = build_frame(view, camera, double(width) / double(height), r.sphere);
  while (glGetError() != GL_NO_ERROR) {
  }  // errors left by other code are not ours to report

  glViewport(0, 0, width, height);
  glClearColor(view.background[0], view.background[1], view.background[2], view.background[3]);
  glDepthMask(GL_TRUE);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  if (!f.box.empty()) {
    r.upload(f);
    r.draw_opaque(view, f);
    if (view.floor_grid) r.draw_floor(view, f);
    r.draw_skin(view, f);
    r.draw_line_list(view.lines, f, true);  // overlays: hidden by opaque muscles, over the skin
    r.draw_rig(f);
    r.draw_line_list(view.handles, f, false);  // handles: never hidden by what they move
  }

  // Back to GL defaults for whoever draws next (ImGui, another pass).
  glDisable(GL_BLEND);
  glDepthMask(GL_TRUE);
  glDisable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDisable(GL_CULL_FACE);
  glBlendFunc(GL_ONE, GL_ZERO);
  glBindVertexArray(0);
  glBindBuffer(GL_ARRAY_BUFFER, 0);
  glUseProgram(0);
  const GLenum err = glGetError();
  while (glGetError() != GL_NO_ERROR) {
  }
  check(err == GL_NO_ERROR, "renderer: OpenGL error " + hex(err) + " while drawing");
}

}  // namespace leman::ui
