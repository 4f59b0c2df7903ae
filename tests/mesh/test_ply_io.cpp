#include "mesh/ply_io.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>

#include "core/error.h"
#include "core/files.h"

using namespace leman;
using namespace leman::mesh;

namespace {

PlyMesh tetrahedron() {
  PlyMesh p;
  p.mesh.vertices.resize(4, 3);
  p.mesh.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  p.mesh.triangles.resize(4, 3);
  p.mesh.triangles << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  p.properties["fat"] = VecX::LinSpaced(4, 0.001, 0.004);
  p.properties["weight"] = VecX::Constant(4, 1.0 / 3.0);
  p.comments = {"made by a test", "second comment"};
  return p;
}

std::string error_of(const std::string& bytes) {
  try {
    parse_ply(bytes, "bad.ply");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Ply, BinaryRoundTripIsExact) {
  const PlyMesh in = tetrahedron();
  const PlyMesh out = parse_ply(ply_bytes(in), "t.ply");
  EXPECT_EQ(out.mesh.vertices, in.mesh.vertices);
  EXPECT_EQ(out.mesh.triangles, in.mesh.triangles);
  ASSERT_EQ(out.properties.size(), 2u);
  EXPECT_EQ(out.properties.at("fat"), in.properties.at("fat"));
  EXPECT_EQ(out.properties.at("weight"), in.properties.at("weight"));  // doubles, bit for bit
  EXPECT_EQ(out.comments, in.comments);
  EXPECT_EQ(ply_bytes(out), ply_bytes(in));
}

TEST(Ply, ReadsAsciiWithQuadsAndOtherElements) {
  const std::string text =
      "ply\nformat ascii 1.0\ncomment a cube side\nelement vertex 4\nproperty float x\n"
      "property float y\nproperty float z\nproperty uchar red\nelement face 1\n"
      "property list uchar int vertex_indices\nelement edge 1\nproperty int vertex1\n"
      "property int vertex2\nend_header\n0 0 0 255\n1 0 0 0\n1 1 0 0\n0 1 0 9\n4 0 1 2 3\n0 1\n";
  const PlyMesh m = parse_ply(text, "quad.ply");
  EXPECT_EQ(m.mesh.vertices.rows(), 4);
  EXPECT_EQ(m.mesh.triangles.rows(), 2);  // the quad is fanned
  EXPECT_EQ(m.properties.at("red")[0], 255);
  EXPECT_EQ(m.properties.at("red")[3], 9);
  EXPECT_EQ(m.comments.front(), "a cube side");
}

TEST(Ply, ReadsBigEndianFloats) {
  std::string b = "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\n"
                  "property float y\nproperty float z\nelement face 1\n"
                  "property list uchar uint vertex_indices\nend_header\n";
  auto put_be = [&](const void* p, int n) {
    const auto* c = static_cast<const char*>(p);
    for (int k = n - 1; k >= 0; --k) b += c[k];
  };
  const float xyz[9] = {0, 0, 0, 2, 0, 0, 0, 3, 0};
  for (float f : xyz) put_be(&f, 4);
  b += char(3);
  for (uint32_t i : {0u, 1u, 2u}) put_be(&i, 4);
  const PlyMesh m = parse_ply(b, "be.ply");
  EXPECT_EQ(m.mesh.vertices(1, 0), 2.0);
  EXPECT_EQ(m.mesh.vertices(2, 1), 3.0);
  EXPECT_EQ(m.mesh.triangles(0, 2), 2);
}

TEST(Ply, MalformedFilesNameTheProblem) {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  EXPECT_NE(error_of("obj\n").find("not a PLY file"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 2.0\n").find("bad.ply:2"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n").find("end_header"),
            std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty quaternion q\nend_header\n")
                .find("unknown property type"),
            std::string::npos);
  // A bad number names its line in the body.
  EXPECT_NE(error_of(head + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n").find("bad.ply:11: bad number 'zero'"),
            std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").find("out of range"), std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n").find("ends before"), std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0 5\n1 0 0\n0 1 0\n3 0 1 2\n").find("more values"), std::string::npos);
  // A text integer past its declared type (fuzzing found a list length of 1e30 converted to an
  // integer for its message), or not a whole number, or not a number.
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n1e30 0 1 2\n").find("bad.ply:13: '1e30' is out of range for its integer type (face 0 list length)"),
            std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n256 0 1 2\n").find("'256' is out of range"), std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n-1 0 1 2\n").find("'-1' is out of range"), std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 4294967296\n").find("out of range"), std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\n2.5 0 1 2\n").find("'2.5' is not an integer"), std::string::npos);
  EXPECT_NE(error_of(head + "0 0 0\n1 0 0\n0 1 0\nnan 0 1 2\n").find("bad number 'nan'"), std::string::npos);
  // A count the file cannot hold is refused before anything is allocated.
  EXPECT_NE(error_of("ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\n"
                     "property float y\nproperty float z\nelement face 0\n"
                     "property list uchar int vertex_indices\nend_header\n")
                .find("declares 4000000000 records"),
            std::string::npos);
  // Truncated binary data.
  std::string bin = ply_bytes(tetrahedron());
  bin.resize(bin.size() - 5);
  EXPECT_NE(error_of(bin).find("the file ends inside"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nelement face 0\n"
                     "property list uchar int vertex_indices\nend_header\n1\n").find("x, y and z"),
            std::string::npos);
}

TEST(Ply, WriteIsAtomicAndReadMeshDispatchesOnTheExtension) {
  const std::string path = "/tmp/leman_test_mesh.ply";
  write_ply(path, tetrahedron());
  EXPECT_EQ(read_mesh(path).triangles.rows(), 4);
  EXPECT_EQ(read_ply(path).properties.size(), 2u);
  EXPECT_THROW(read_mesh("/tmp/mesh.stl"), Error);
  std::remove(path.c_str());
}

// Counts past the limits or the memory budget are refused before anything is allocated; a
// coordinate past 1e9 m or a 10 MB header token is refused with a short message.
TEST(Ply, HostileCountsCoordinatesAndTokensAreRefusedBriefly) {
  std::string big = "ply\nformat binary_little_endian 1.0\nelement vertex 60000000\nproperty uchar x\n"
                    "property uchar y\nproperty uchar z\nelement face 0\nproperty list uchar int vertex_indices\n"
                    "end_header\n";
  big += std::string(180'000'000, '\0');
  EXPECT_NE(error_of(big).find("60000000 vertices is more than the 10000000 a mesh may have"), std::string::npos);
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  const std::string far = error_of(head + "0 0 0\n1e30 0 0\n0 1 0\n3 0 1 2\n");
  EXPECT_NE(far.find("vertex 1 property x is more than 1e9 m from the origin"), std::string::npos) << far;
  const std::string token = error_of("ply\nformat ascii 1.0\n" + std::string(10'000'000, 'k') + " 1\n");
  EXPECT_LT(token.size(), 300u);
  EXPECT_NE(token.find("unknown header keyword"), std::string::npos);
  const std::string number = error_of(head + std::string(10'000'000, '9') + "z 0 0\n");
  EXPECT_LT(number.size(), 300u);
  EXPECT_NE(number.find("bad number"), std::string::npos);
}
