// Headless rendering tests: an EGL context must exist (Mesa is on CI, so no skipping), a rendered
// muscle shows up where the camera frames it, and PNG output is valid and atomic.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include "core/error.h"
#include "ui/camera.h"
#include "ui/offscreen.h"
#include "ui/png.h"
#include "ui/renderer.h"

namespace leman::ui {
namespace {

// Icosahedron subdivided `levels` times and projected onto a sphere; CCW seen from outside.
DrawMesh icosphere(int levels, const Vec3& center, double radius, const Eigen::Vector4f& color) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Vec3> p = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                         {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<int, 3>> faces = {
      {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
      {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
      {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (Vec3& q : p) q.normalize();
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<int, int>, int> midpoints;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto it = midpoints.find(key);
      if (it != midpoints.end()) return it->second;
      p.push_back((p[size_t(a)] + p[size_t(b)]).normalized());
      return midpoints[key] = int(p.size()) - 1;
    };
    std::vector<std::array<int, 3>> finer;
    for (const auto& f : faces) {
      const int a = midpoint(f[0], f[1]), b = midpoint(f[1], f[2]), c = midpoint(f[2], f[0]);
      finer.push_back({f[0], a, c});
      finer.push_back({f[1], b, a});
      finer.push_back({f[2], c, b});
      finer.push_back({a, b, c});
    }
    faces = finer;
  }
  DrawMesh mesh;
  mesh.vertices.resize(long(p.size()), 3);
  mesh.triangles.resize(long(faces.size()), 3);
  for (size_t i = 0; i < p.size(); ++i) mesh.vertices.row(long(i)) = center + radius * p[i];
  for (size_t i = 0; i < faces.size(); ++i)
    mesh.triangles.row(long(i)) << faces[i][0], faces[i][1], faces[i][2];
  mesh.color = color;
  return mesh;
}

Box3 mesh_box(const DrawMesh& mesh) {
  Box3 box;
  for (long i = 0; i < mesh.vertices.rows(); ++i) box.extend(Vec3(mesh.vertices.row(i)));
  return box;
}

std::array<int, 4> pixel(const std::vector<unsigned char>& rgba, int width, int x, int y) {
  const size_t i = (size_t(y) * size_t(width) + size_t(x)) * 4;
  return {rgba[i], rgba[i + 1], rgba[i + 2], rgba[i + 3]};
}

// Renders `view` framed on `box` at 128 x 96 and returns the read-back.
std::vector<unsigned char> render(const SceneView& view, const Box3& box) {
  OffscreenContext context(128, 96);
  context.bind();
  Renderer renderer;
  renderer.draw(view, Camera::framing(box), context.width(), context.height());
  return context.read_rgba();
}

TEST(Render, RedMuscleAtCentreOnBackground) {
  SceneView view;
  view.muscles.push_back(icosphere(3, Vec3(0, 1, 0), 1.0, Eigen::Vector4f(0.85f, 0.1f, 0.1f, 1)));
  view.floor_grid = false;
  std::vector<unsigned char> rgba;
  ASSERT_NO_THROW(rgba = render(view, mesh_box(view.muscles[0])))
      << "headless EGL/OpenGL 3.3 must work here (Mesa llvmpipe)";
  ASSERT_EQ(rgba.size(), size_t(128 * 96 * 4));

  const auto centre = pixel(rgba, 128, 64, 48);
  EXPECT_GT(centre[0], 100);
  EXPECT_GT(centre[0], 2 * centre[1]);
  EXPECT_GT(centre[0], 2 * centre[2]);

  for (const auto& [x, y] : {std::pair{0, 0}, std::pair{127, 95}}) {
    const auto corner = pixel(rgba, 128, x, y);
    for (int c = 0; c < 4; ++c)
      EXPECT_NEAR(corner[size_t(c)], std::lround(255 * view.background[c]), 2)
          << "corner " << x << "," << y << " channel " << c;
  }
  const std::set<std::array<int, 4>> distinct = {pixel(rgba, 128, 0, 0), centre,
                                                 pixel(rgba, 128, 20, 48)};
  EXPECT_GE(distinct.size(), 2u) << "the image is uniform";
}

TEST(Render, BonesShowThroughMusclesAndSkin) {
  SceneView view;
  view.skin = icosphere(3, Vec3(0, 1, 0), 1.3, Eigen::Vector4f(0.9f, 0.75f, 0.65f, 1));
  view.muscles.push_back(icosphere(3, Vec3(0, 1, 0), 1.0, Eigen::Vector4f(0.85f, 0.1f, 0.1f, 1)));
  view.bones = {{Vec3(0, 0, 0), Vec3(0, 1.2, 0)}, {Vec3(0, 1.2, 0), Vec3(0, 2, 0)}};
  view.joints = {Vec3(0, 0, 0), Vec3(0, 1.2, 0), Vec3(0, 2, 0)};
  view.wireframe = true;
  std::vector<unsigned char> rgba;
  ASSERT_NO_THROW(rgba = render(view, mesh_box(view.skin)));
  // The bone passes through the image centre: ivory (all channels bright), not muscle red.
  const auto centre = pixel(rgba, 128, 64, 48);
  EXPECT_GT(centre[1], 120);
  EXPECT_GT(centre[2], 100);
  EXPECT_EQ(centre[3], 255);
}

TEST(Render, BadTriangleIndexThrows) {
  OffscreenContext context(16, 16);
  context.bind();
  Renderer renderer;
  SceneView view;
  view.muscles.push_back(icosphere(0, Vec3::Zero(), 1.0, Eigen::Vector4f(1, 0, 0, 1)));
  view.muscles[0].triangles(3, 1) = 12;
  EXPECT_THROW(renderer.draw(view, Camera::framing(mesh_box(view.muscles[0])), 16, 16), Error);
}

TEST(Render, SecondContextCanComeAndGo) {
  OffscreenContext first(16, 16);
  { OffscreenContext second(8, 8); }
  first.bind();
  Renderer renderer;
  SceneView view;
  view.muscles.push_back(icosphere(1, Vec3::Zero(), 1.0, Eigen::Vector4f(1, 0, 0, 1)));
  renderer.draw(view, Camera::framing(mesh_box(view.muscles[0])), 16, 16);
  const std::vector<unsigned char> rgba = first.read_rgba();
  EXPECT_GT(pixel(rgba, 16, 8, 8)[0], 100);
}

TEST(Camera, FramingCentresTheBoxAndFitsItsCorners) {
  Box3 box;
  box.extend(Vec3(-1, 0, -0.5));
  box.extend(Vec3(2, 3, 1));
  const Camera camera = Camera::framing(box, 30, 20);
  const Mat4 clip = camera.projection(1.0) * camera.view();
  const Vec3 centre = 0.5 * (box.min + box.max);
  const Eigen::Vector4d c = clip * centre.homogeneous();
  EXPECT_NEAR(c.x() / c.w(), 0, 1e-9);
  EXPECT_NEAR(c.y() / c.w(), 0, 1e-9);
  EXPECT_NEAR((camera.eye() - centre).norm(), camera.distance, 1e-9);
  for (int i = 0; i < 8; ++i) {
    const Vec3 corner((i & 1) ? box.max.x() : box.min.x(), (i & 2) ? box.max.y() : box.min.y(),
                      (i & 4) ? box.max.z() : box.min.z());
    const Eigen::Vector4d q = clip * corner.homogeneous();
    EXPECT_LT(std::abs(q.x() / q.w()), 1.0);
    EXPECT_LT(std::abs(q.y() / q.w()), 1.0);
    EXPECT_LT(std::abs(q.z() / q.w()), 1.0) << "corner " << i << " is clipped by near/far";
  }
  EXPECT_THROW(Camera::framing(Box3{}), Error);
}

TEST(Png, WritesSignatureAndThrowsOnMissingDirectory) {
  const int w = 4, h = 3;
  std::vector<unsigned char> rgba(size_t(w * h * 4), 200);
  const std::string path = ::testing::TempDir() + "/leman_test_render.png";
  write_png(path, w, h, rgba);
  std::ifstream in(path, std::ios::binary);
  std::string head(8, '\0');
  in.read(head.data(), 8);
  EXPECT_EQ(head, std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_THROW(write_png(::testing::TempDir() + "/no_such_dir_leman/x.png", w, h, rgba), Error);
  EXPECT_THROW(write_png(path, w, h, std::vector<unsigned char>(5)), Error);
}

}  // namespace
}  // namespace leman::ui
