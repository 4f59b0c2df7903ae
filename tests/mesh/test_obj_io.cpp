#include "mesh/obj_io.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/files.h"

using namespace leman;
using namespace leman::mesh;

TEST(Obj, RoundTripKeepsTopologyAndPositionsToFloatPrecision) {
  TriMesh m;
  m.vertices.resize(4, 3);
  m.vertices << 0, 0, 0, 1.25, 0, 0, 0, 1e-3, 0, 0.1, 0.2, 0.3333333333;
  m.triangles.resize(4, 3);
  m.triangles << 0, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2;
  const std::string path = "/tmp/leman_test_roundtrip.obj";
  const Positions n = vertex_normals(m.vertices, m.triangles);
  write_obj(path, m, &n);
  const TriMesh r = read_obj(path);
  EXPECT_EQ(r.triangles, m.triangles);
  EXPECT_LT((r.vertices - m.vertices).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Obj, PolygonsAreFannedAndSlashFormsRead) {
  const TriMesh m = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1/1 2/2/2 3/3/3 4//4\n", "quad");
  ASSERT_EQ(m.triangles.rows(), 2);
  EXPECT_EQ(m.triangles.row(1), Eigen::RowVector3i(0, 2, 3));
  const TriMesh neg = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n", "neg");
  EXPECT_EQ(neg.triangles.row(0), Eigen::RowVector3i(0, 1, 2));
}

TEST(Obj, ErrorsNameTheLine) {
  auto message = [](const std::string& text) {
    try {
      parse_obj(text, "bad.obj");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("v 0 0 0\nv 1 x 0\n").find("bad.obj:2:"), std::string::npos);
  EXPECT_NE(message("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n").find("bad.obj:4:"), std::string::npos);
  EXPECT_NE(message("v 0 0\n").find("bad.obj:1:"), std::string::npos);
  EXPECT_NE(message("v 0 0 0\nv 1 0 0\nf 1 2\n").find("at least 3"), std::string::npos);
  EXPECT_NE(message("# nothing\n").find("no vertices"), std::string::npos);
  EXPECT_NE(message("v nan 0 0\n").find("bad.obj:1:"), std::string::npos);
}

// Hostile meshes: a vertex far beyond any character (it would overflow the single precision of
// picking and drawing), and a 10 MB token, which a message quotes only in part.
TEST(Obj, CoordinatesPastABillionMetresAndHugeTokensAreRefusedBriefly) {
  auto message = [](const std::string& text) {
    try {
      parse_obj(text, "bad.obj");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string far = message("v 0 0 0\nv 1e308 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_NE(far.find("bad.obj:2: vertex coordinate 1e308 is more than 1e9 m from the origin"), std::string::npos) << far;
  EXPECT_EQ(message("v 0 0 0\nv 1e9 0 0\nv 0 1 0\nf 1 2 3\n"), "no error");
  const std::string huge = message("v " + std::string(10'000'000, '7') + "x 0 0\n");
  EXPECT_LT(huge.size(), 300u);
  EXPECT_NE(huge.find("bytes)"), std::string::npos) << huge.substr(0, 300);
  const std::string face = message("v 0 0 0\nf " + std::string(10'000'000, 'q') + "\n");
  EXPECT_LT(face.size(), 300u);
}
