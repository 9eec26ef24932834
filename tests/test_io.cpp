// SPDX-License-Identifier: GPL-3.0-or-later
// geometry/io: readers against fixtures written by PCL and Open3D (values from an independent oracle,
// tests/data/expected.json, made by tests/data/make_fixtures.sh), hand-made edge cases, writers read
// back by PCL and Open3D, LZF, pose files, 3DTK, which files of a folder are scans (natural order,
// pose/matrix/notes files ignored with reasons, --glob, list files, the output folder), and every
// bad-input case through the library and the `slidemap` command.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <sstream>

#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/las.hpp"
#include "geometry/io/lzf.hpp"
#include "geometry/io/pcd.hpp"
#include "geometry/io/ply.hpp"
#include "geometry/io/ptx.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/io/scan_listing.hpp"
#include "geometry/io/threedtk.hpp"
#include "geometry/io/utf8.hpp"
#include "geometry/transform.hpp"
#ifdef SLIDEMAP_HAVE_MAPPING
#include "mapping/map_render.hpp"
#endif

namespace fs = std::filesystem;
using namespace slidemap;
using namespace slidemap::io;

namespace {

std::string data(const std::string& rel) { return std::string(SLIDEMAP_TEST_DATA) + "/" + rel; }

const nlohmann::json& expected() {
  static const nlohmann::json j = [] {
    std::ifstream in(data("expected.json"));
    return nlohmann::json::parse(in);
  }();
  return j;
}

// A fresh folder per test, removed at the end.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    // The pid keeps two concurrent runs (two build folders) apart.
    std::string name = "slidemap_test_io_" + std::to_string(::getpid()) + "_" + info->test_suite_name() + "_" + info->name();
    for (char& c : name)
      if (c == '/') c = '_';
    path_ = fs::temp_directory_path() / name;
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  std::string write(const std::string& name, const std::string& bytes) const {
    std::ofstream(file(name), std::ios::binary) << bytes;
    return file(name);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

struct CmdResult {
  int code = -1;
  std::string output;  // stdout + stderr
};

CmdResult run(const std::string& command) {
  CmdResult r;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

CmdResult slidemap_cli(const std::string& args) { return run(std::string("'") + SLIDEMAP_BINARY + "' " + args); }

bool have_tool(const std::string& name) { return run("command -v " + name).code == 0; }
const char* kPython = "/usr/bin/python3";  // Debian's python, where python3-open3d is installed

std::string bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Expect slidemap::Error naming `path` with a reason containing `needle`.
void expect_error(const std::string& path, const std::string& needle) {
  try {
    read_cloud(path);
    ADD_FAILURE() << path << ": no error, expected one containing '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), path);
    EXPECT_NE(e.reason().find(needle), std::string::npos) << "reason: " << e.reason();
  }
  // The command: the message names the file, exit 1, no crash.
  const CmdResult r = slidemap_cli("info '" + path + "'");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("slidemap: error: " + path + ": "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(needle), std::string::npos) << r.output;
}

std::string pcd_header(const std::string& fields, const std::string& size, const std::string& type,
                       const std::string& count, std::size_t width, std::size_t height, const std::string& data) {
  std::ostringstream s;
  s << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS " << fields << "\nSIZE " << size << "\nTYPE "
    << type << "\nCOUNT " << count << "\nWIDTH " << width << "\nHEIGHT " << height
    << "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << width * height << "\nDATA " << data << "\n";
  return s.str();
}

template <typename T>
void put(std::string& s, T v, bool big_endian = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

PointCloud small_cloud(bool with_intensity, std::size_t n = 500) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-20.f, 20.f);
  PointCloud c;
  for (std::size_t i = 0; i < n; ++i) {
    c.points.emplace_back(u(rng), u(rng), u(rng) * 0.1f);
    if (with_intensity) c.intensity.push_back(static_cast<float>(i % 97) * 0.5f);
  }
  return c;
}

void expect_same(const PointCloud& a, const PointCloud& b) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.has_intensity(), b.has_intensity());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.points[i], b.points[i]) << "point " << i;
    if (a.has_intensity()) {
      ASSERT_EQ(a.intensity[i], b.intensity[i]) << "point " << i;
    }
  }
}

// Points of an ascii PCD written by PCL (x y z [intensity] first), parsed here with plain streams.
std::vector<std::vector<double>> parse_ascii_pcd_simple(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line) && line.rfind("DATA", 0) != 0) {
  }
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::vector<double> row;
    std::string tok;
    while (s >> tok) row.push_back(std::strtod(tok.c_str(), nullptr));
    if (!row.empty()) rows.push_back(row);
  }
  return rows;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------
// Fixtures written by PCL and Open3D, against the oracle's numbers.

class Fixture : public ::testing::TestWithParam<std::string> {};

TEST_P(Fixture, MatchesIndependentOracle) {
  const std::string rel = GetParam();
  ASSERT_TRUE(expected().contains(rel)) << rel << " missing from expected.json";
  const auto& e = expected()[rel];
  const LoadedCloud c = read_cloud(data(rel));
  EXPECT_EQ(c.cloud.size(), e["points"].get<std::size_t>());
  EXPECT_EQ(c.info.dropped_nonfinite, e["dropped_nonfinite"].get<std::size_t>());
  EXPECT_EQ(c.info.declared_points, e["points"].get<std::size_t>() + e["dropped_nonfinite"].get<std::size_t>());
  const BoundingBox box = bounding_box(c.cloud);
  // Tolerance: ascii fixtures carry 9 significant digits; coordinates are below 100 m.
  const double tol = 1e-5;
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(box.min[k], e["bbox_min"][k].get<double>(), tol) << "axis " << k;
    EXPECT_NEAR(box.max[k], e["bbox_max"][k].get<double>(), tol) << "axis " << k;
    EXPECT_NEAR(c.cloud.points.front()[k], e["first"][k].get<double>(), tol);
    EXPECT_NEAR(c.cloud.points.back()[k], e["last"][k].get<double>(), tol);
  }
  EXPECT_EQ(c.cloud.has_intensity(), e.contains("intensity_first"));
  if (e.contains("intensity_first") && c.cloud.has_intensity()) {
    EXPECT_NEAR(c.cloud.intensity.front(), e["intensity_first"].get<double>(), 1e-4);
    EXPECT_NEAR(c.cloud.intensity.back(), e["intensity_last"].get<double>(), 1e-4);
    double sum = 0;
    for (float v : c.cloud.intensity) sum += v;
    EXPECT_NEAR(sum, e["intensity_sum"].get<double>(), 1e-6 * std::max(1.0, std::abs(sum)) + 1e-3);
  }
  if (e.contains("width")) {
    EXPECT_TRUE(c.info.organized());
    EXPECT_EQ(c.info.width, e["width"].get<std::size_t>());
    EXPECT_EQ(c.info.height, e["height"].get<std::size_t>());
  }
  if (e.contains("fields") && c.info.format == CloudFormat::Pcd) {
    EXPECT_EQ(c.info.fields, e["fields"].get<std::vector<std::string>>());
  }
}

INSTANTIATE_TEST_SUITE_P(
    WrittenByPclAndOpen3d, Fixture,
    ::testing::Values("pcl/room_sub_ascii.pcd", "pcl/room_sub_binary.pcd", "pcl/room_sub_binary_compressed.pcd",
                      "pcl/room_sub_nan_rgba_ascii.pcd", "pcl/room_sub_nan_rgba_binary_compressed.pcd",
                      "pcl/room_sub_pcl_ascii.ply", "pcl/room_sub_pcl_binary.ply", "pcl/fastgicp_sub_ascii.pcd",
                      "pcl/fastgicp_sub_binary.pcd", "pcl/fastgicp_sub_binary_compressed.pcd",
                      "pcl/fastgicp_sub_pcl_binary.ply", "pcl/organized_nan_source_ascii.pcd",
                      "pcl/organized_nan_binary.pcd", "pcl/organized_nan_binary_compressed.pcd",
                      "open3d/room_sub_o3d_ascii.ply", "open3d/room_sub_o3d_binary.ply", "open3d/room_sub_o3d_ascii.pcd",
                      "open3d/room_sub_o3d_binary.pcd", "open3d/room_sub_o3d_binary_compressed.pcd",
                      "open3d/fastgicp_sub_o3d_intensity.ply", "open3d/box_mesh_o3d_ascii.ply",
                      "open3d/box_mesh_o3d_binary.ply", "text/room_sub.xyz", "text/fastgicp_sub.csv",
                      "text/fastgicp_sub.pts", "3dtk/scan000.3d", "3dtk/scan001.3d", "handmade/big_endian_double.ply"),
    [](const auto& info) {
      std::string n = info.param;
      for (char& c : n)
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      return n;
    });

TEST(Pcd, EncodingsOfOneCloudAgreeExactly) {
  // PCL wrote binary and binary_compressed from the same cloud: every float must match.
  const auto a = read_cloud(data("pcl/room_sub_binary.pcd"));
  const auto b = read_cloud(data("pcl/room_sub_binary_compressed.pcd"));
  const auto c = read_cloud(data("open3d/room_sub_o3d_binary_compressed.pcd"));
  expect_same(a.cloud, b.cloud);
  expect_same(a.cloud, c.cloud);
  EXPECT_EQ(b.info.encoding, "binary_compressed");
}

TEST(Pcd, Version05HeaderWithoutCountAndViewpoint) {
  TempDir t;
  const auto p = t.write("v05.pcd",
                         "# .PCD v.5 - Point Cloud Data file format\nCOLUMNS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                         "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\n4 5 6\n");
  const auto c = read_cloud(p);
  ASSERT_EQ(c.cloud.size(), 2u);
  EXPECT_EQ(c.cloud.points[1], Eigen::Vector3f(4, 5, 6));
  const auto q = t.write("no_width.pcd", "VERSION .5\nFIELDS x y z\nSIZE 4 4 4\nPOINTS 1\nDATA ascii\n1 2 3\n");
  EXPECT_EQ(read_cloud(q).cloud.size(), 1u);
}

TEST(Pcd, ViewpointIsTheSensorOriginAndRoundTrips) {
  TempDir t;
  const auto p = t.write("vp.pcd",
                         "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                         "VIEWPOINT 1.5 -2 0.25 1 0 0 0\nPOINTS 1\nDATA ascii\n1 2 3\n");
  const PointCloud c = read_cloud(p).cloud;
  EXPECT_EQ(c.sensor_origin, Eigen::Vector3f(1.5f, -2.f, 0.25f));
  EXPECT_EQ(read_cloud(t.write("none.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\n"
                                           "POINTS 1\nDATA ascii\n1 2 3\n"))
                .cloud.sensor_origin,
            Eigen::Vector3f::Zero());
  const std::string out = t.file("out.pcd");
  write_cloud(out, c);
  EXPECT_EQ(read_cloud(out).cloud.sensor_origin, c.sensor_origin);
  expect_error(t.write("bad_vp.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\n"
                                     "VIEWPOINT 0 0 nan 1 0 0 0\nPOINTS 1\nDATA ascii\n1 2 3\n"),
               "VIEWPOINT needs 7 finite numbers");
}

TEST(Pcd, AnyFieldOrderTypesCountsAndIntensityNames) {
  // Binary: fields intensity(U2) normal(F4 x3, skipped) z y x (F8) rgb(U1 x4) i as well.
  TempDir t;
  std::string s = pcd_header("intensity normal z y x rgba", "2 4 8 8 8 1", "U F F F F U", "1 3 1 1 1 4", 3, 1, "binary");
  const double xyz[3][3] = {{1.25, -2.5, 3.0}, {100.125, 0.001, -7.5}, {-0.5, 0.25, 1e3}};
  for (int i = 0; i < 3; ++i) {
    put<std::uint16_t>(s, static_cast<std::uint16_t>(1000 + i));
    for (int k = 0; k < 3; ++k) put<float>(s, 9.f);
    put<double>(s, xyz[i][2]);
    put<double>(s, xyz[i][1]);
    put<double>(s, xyz[i][0]);
    for (int k = 0; k < 4; ++k) put<std::uint8_t>(s, 255);
  }
  const auto c = read_cloud(t.write("mixed.pcd", s));
  ASSERT_EQ(c.cloud.size(), 3u);
  ASSERT_TRUE(c.cloud.has_intensity());
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(c.cloud.points[i], Eigen::Vector3d(xyz[i][0], xyz[i][1], xyz[i][2]).cast<float>());
    EXPECT_EQ(c.cloud.intensity[i], 1000.f + i);
  }
  EXPECT_EQ(c.info.fields, (std::vector<std::string>{"intensity", "normal", "z", "y", "x", "rgba"}));

  // Ascii, signed integer coordinates, intensity named "i", a COUNT 2 field in the middle.
  const auto a = t.write("ints.pcd", pcd_header("x y pair z i", "2 2 4 4 1", "I I F I U", "1 1 2 1 1", 2, 1, "ascii") +
                                          "-3 4 0.5 0.5 7 200\n+1 -1 nan 2 -8 9\n");
  const auto ca = read_cloud(a);
  ASSERT_EQ(ca.cloud.size(), 2u);  // NaN in a skipped field does not drop the point
  EXPECT_EQ(ca.cloud.points[0], Eigen::Vector3f(-3, 4, 7));
  EXPECT_EQ(ca.cloud.points[1], Eigen::Vector3f(1, -1, -8));
  EXPECT_EQ(ca.cloud.intensity[1], 9.f);
}

TEST(Pcd, BinaryCompressedHandMadeSoA) {
  // Field-after-field layout, compressed with our LZF, F8 x with F4 y z: checks the SoA offsets.
  TempDir t;
  const std::size_t n = 64;
  std::string raw;
  for (std::size_t i = 0; i < n; ++i) put<double>(raw, 0.5 * static_cast<double>(i));
  for (std::size_t i = 0; i < n; ++i) put<float>(raw, -1.f * static_cast<float>(i));
  for (std::size_t i = 0; i < n; ++i) put<float>(raw, 3.f);
  const auto packed = lzf_compress(reinterpret_cast<const std::uint8_t*>(raw.data()), raw.size());
  std::string s = pcd_header("x y z", "8 4 4", "F F F", "1 1 1", n, 1, "binary_compressed");
  put<std::uint32_t>(s, static_cast<std::uint32_t>(packed.size()));
  put<std::uint32_t>(s, static_cast<std::uint32_t>(raw.size()));
  s.append(reinterpret_cast<const char*>(packed.data()), packed.size());
  const auto c = read_cloud(t.write("soa.pcd", s));
  ASSERT_EQ(c.cloud.size(), n);
  for (std::size_t i = 0; i < n; ++i)
    EXPECT_EQ(c.cloud.points[i], Eigen::Vector3f(0.5f * i, -1.f * i, 3.f));
}

TEST(Ply, AsciiWithFacesBeforeVertices) {
  TempDir t;
  const auto p = t.write("faces_first.ply",
                         "ply\r\nformat ascii 1.0\r\ncomment x\r\nelement face 2\r\nproperty list uchar int vertex_indices\r\n"
                         "element vertex 3\r\nproperty int x\r\nproperty float y\r\nproperty double z\r\n"
                         "property float scalar_Intensity\r\nend_header\r\n3 0 1 2\r\n4 0 1 2 3\r\n"
                         "1 2 3 0.5\r\n4 5 6 1.5\r\n-7 -8 -9 2.5\r\n");
  const auto c = read_cloud(p);
  ASSERT_EQ(c.cloud.size(), 3u);
  EXPECT_EQ(c.cloud.points[2], Eigen::Vector3f(-7, -8, -9));
  ASSERT_TRUE(c.cloud.has_intensity());
  EXPECT_EQ(c.cloud.intensity[1], 1.5f);
}

TEST(ThreeDtk, PosesAndFolderListing) {
  const auto scans = list_3dtk_folder(data("3dtk"));
  ASSERT_EQ(scans.size(), 2u);
  const auto& poses = expected()["3dtk/poses"];
  for (std::size_t k = 0; k < scans.size(); ++k) {
    EXPECT_EQ(scans[k].index, static_cast<int>(k));
    ASSERT_TRUE(scans[k].pose_path.has_value());
    const Eigen::Isometry3d T = read_3dtk_pose(*scans[k].pose_path);
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) EXPECT_NEAR(T.matrix()(r, c), poses[k][r][c].get<double>(), 1e-12);
    EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
  }
  // The mapping is a reflection (left- to right-handed) and 3DTK's y (up) becomes our z.
  EXPECT_NEAR(threedtk_axes().determinant(), -1.0, 1e-15);
  EXPECT_TRUE(point_from_3dtk({0, 100, 0}).isApprox(Eigen::Vector3d(0, 0, 1)));
  EXPECT_TRUE(point_from_3dtk({0, 0, 250}).isApprox(Eigen::Vector3d(2.5, 0, 0)));
  EXPECT_TRUE(point_from_3dtk({100, 0, 0}).isApprox(Eigen::Vector3d(0, -1, 0)));
  // A 3DTK rotation about its y (up) axis is a rotation about our z axis.
  const Eigen::Isometry3d yaw = pose_from_3dtk(Eigen::Vector3d::Zero(), {0, 90, 0});
  EXPECT_NEAR(std::abs(yaw.linear()(2, 2)), 1.0, 1e-12);
  TempDir t;
  EXPECT_THROW(list_3dtk_folder(t.path().string()), Error);
}

// ---------------------------------------------------------------------------------------------------
// LZF

TEST(Lzf, RoundTripsAndRejectsCorruptStreams) {
  std::mt19937 rng(3);
  std::vector<std::vector<std::uint8_t>> inputs = {{}, {42}, {1, 2}, std::vector<std::uint8_t>(100000, 7)};
  std::vector<std::uint8_t> noise(70000), text;
  for (auto& b : noise) b = static_cast<std::uint8_t>(rng());
  for (int i = 0; i < 5000; ++i)
    for (char ch : std::string("tunnel wall ") + std::to_string(i % 300)) text.push_back(static_cast<std::uint8_t>(ch));
  inputs.push_back(noise);
  inputs.push_back(text);
  for (const auto& in : inputs) {
    const auto packed = lzf_compress(in.data(), in.size());
    std::vector<std::uint8_t> out(in.size() + 1);
    const auto n = lzf_decompress(packed.data(), packed.size(), out.data(), out.size());
    ASSERT_TRUE(n.has_value());
    ASSERT_EQ(*n, in.size());
    EXPECT_TRUE(std::equal(in.begin(), in.end(), out.begin()));
    if (in.size() > 1000 && &in != &inputs[4]) {
      EXPECT_LT(packed.size(), in.size() / 2);
    }
    // Too small an output buffer is corrupt, not an overflow.
    if (!in.empty()) {
      std::vector<std::uint8_t> small(in.size() - 1);
      EXPECT_FALSE(lzf_decompress(packed.data(), packed.size(), small.data(), small.size()).has_value());
    }
  }
  std::uint8_t out[64];
  const std::uint8_t back_before_start[] = {0x20, 0x05};      // reference 6 bytes back at position 0
  const std::uint8_t literal_past_end[] = {0x05, 'a', 'b'};   // 6 literals announced, 2 present
  const std::uint8_t missing_offset[] = {0x00, 'a', 0xe0};    // long match with no length byte
  EXPECT_FALSE(lzf_decompress(back_before_start, 2, out, 64));
  EXPECT_FALSE(lzf_decompress(literal_past_end, 3, out, 64));
  EXPECT_FALSE(lzf_decompress(missing_offset, 3, out, 64));
}

// ---------------------------------------------------------------------------------------------------
// Writers: our own read-back (bit exact), then PCL's and Open3D's readers.

struct WriteCase {
  std::string ext;
  WriteOptions options;
  std::string expect_encoding;
};

class Writer : public ::testing::TestWithParam<std::tuple<WriteCase, bool>> {};

TEST_P(Writer, ReadsBackBitExact) {
  const auto& [wc, with_intensity] = GetParam();
  TempDir t;
  const PointCloud cloud = small_cloud(with_intensity);
  const std::string path = t.file("out" + wc.ext);
  write_cloud(path, cloud, wc.options);
  const auto back = read_cloud(path);
  EXPECT_EQ(back.info.encoding, wc.expect_encoding);
  expect_same(cloud, back.cloud);
  // Only the output is left in the folder: no temporary files.
  EXPECT_EQ(std::distance(fs::directory_iterator(t.path()), fs::directory_iterator()), 1);
}

TEST_P(Writer, PclAndOpen3dReadTheSamePoints) {
  const auto& [wc, with_intensity] = GetParam();
  TempDir t;
  const PointCloud cloud = small_cloud(with_intensity, 300);
  const std::string path = t.file("out" + wc.ext);
  write_cloud(path, cloud, wc.options);
  bool ran = false;
  if (have_tool("pcl_convert_pcd_ascii_binary") && have_tool("pcl_ply2pcd")) {
    // PCL reads our file and writes it back as ascii PCD, which we parse with plain streams.
    const std::string ascii = t.file("pcl_ascii.pcd");
    // (pcl_ply2pcd's own ascii has 8 digits, too few for floats: go through its binary output.)
    const std::string pcd_in = wc.ext == ".pcd" ? path : t.file("pcl_binary.pcd");
    if (wc.ext == ".ply") {
      const CmdResult p = run("pcl_ply2pcd -format 1 '" + path + "' '" + pcd_in + "'");
      ASSERT_EQ(p.code, 0) << p.output;
    }
    const CmdResult r = run("pcl_convert_pcd_ascii_binary '" + pcd_in + "' '" + ascii + "' 0 9");
    ASSERT_EQ(r.code, 0) << r.output;
    const auto rows = parse_ascii_pcd_simple(ascii);
    ASSERT_EQ(rows.size(), cloud.size()) << r.output;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      ASSERT_GE(rows[i].size(), with_intensity ? 4u : 3u);
      for (int k = 0; k < 3; ++k) ASSERT_EQ(static_cast<float>(rows[i][k]), cloud.points[i][k]) << "PCL point " << i;
      if (with_intensity) {
        ASSERT_EQ(static_cast<float>(rows[i][3]), cloud.intensity[i]);
      }
    }
    ran = true;
  }
  {
    // Open3D's tensor reader (keeps intensity); print every value with 9 digits.
    const std::string out = t.file("o3d.txt");
    const std::string script =
        "import open3d as o3d, numpy as np\n"
        "pc = o3d.t.io.read_point_cloud('" + path + "')\n"
        "a = pc.point.positions.numpy().astype(np.float64)\n"
        "if 'intensity' in pc.point: a = np.hstack([a, pc.point.intensity.numpy().reshape(-1, 1)])\n"
        "np.savetxt('" + out + "', a, fmt='%.9g')\n";
    std::ofstream(t.file("read.py")) << script;
    // One Python start per test (importing Open3D takes seconds): no separate "is it installed" probe.
    const CmdResult r = run(std::string(kPython) + " '" + t.file("read.py") + "'");
    const bool missing = r.code != 0 && (r.output.find("No module named") != std::string::npos ||
                                         r.output.find("not found") != std::string::npos);
    if (missing && !ran) GTEST_SKIP() << "neither pcl-tools nor python3-open3d is installed: no external read-back";
    if (missing) return;  // PCL checked it; Open3D is not installed
    ASSERT_EQ(r.code, 0) << r.output;
    std::ifstream in(out);
    std::size_t i = 0;
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream s(line);
      double v[4] = {0, 0, 0, 0};
      int k = 0;
      while (k < 4 && s >> v[k]) ++k;
      ASSERT_LT(i, cloud.size());
      ASSERT_EQ(k, with_intensity ? 4 : 3) << "Open3D line " << i;
      for (int j = 0; j < 3; ++j) ASSERT_EQ(static_cast<float>(v[j]), cloud.points[i][j]) << "Open3D point " << i;
      if (with_intensity) {
        ASSERT_EQ(static_cast<float>(v[3]), cloud.intensity[i]);
      }
      ++i;
    }
    EXPECT_EQ(i, cloud.size());
  }
}

namespace {
WriteOptions pcd(PcdEncoding e) {
  WriteOptions o;
  o.pcd_encoding = e;
  return o;
}
WriteOptions ply(PlyEncoding e) {
  WriteOptions o;
  o.ply_encoding = e;
  return o;
}
}  // namespace

INSTANTIATE_TEST_SUITE_P(
    AllEncodings, Writer,
    ::testing::Combine(::testing::Values(WriteCase{".pcd", pcd(PcdEncoding::Binary), "binary"},
                                         WriteCase{".pcd", pcd(PcdEncoding::Ascii), "ascii"},
                                         WriteCase{".pcd", pcd(PcdEncoding::BinaryCompressed), "binary_compressed"},
                                         WriteCase{".ply", ply(PlyEncoding::BinaryLittleEndian), "binary_little_endian"},
                                         WriteCase{".ply", ply(PlyEncoding::Ascii), "ascii"},
                                         WriteCase{".ply", ply(PlyEncoding::BinaryBigEndian), "binary_big_endian"}),
                       ::testing::Bool()),
    [](const auto& info) {
      std::string n = std::get<0>(info.param).ext.substr(1) + "_" + std::get<0>(info.param).expect_encoding;
      return n + (std::get<1>(info.param) ? "_intensity" : "_xyz");
    });

TEST(AtomicWrite, FailureLeavesTargetAndNoTemporary) {
  TempDir t;
  const std::string target = t.write("keep.pcd", "old contents");
  EXPECT_THROW(write_atomically(target, [](std::ostream& out) {
                 out << "half";
                 throw Error("test", "writer failed midway");
               }),
               Error);
  EXPECT_EQ(bytes_of(target), "old contents");
  EXPECT_EQ(std::distance(fs::directory_iterator(t.path()), fs::directory_iterator()), 1);
  try {
    write_cloud(t.file("no/such/folder/out.pcd"), small_cloud(false, 3));
    ADD_FAILURE() << "no error for a missing folder";
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), t.file("no/such/folder/out.pcd"));
  }
  EXPECT_THROW(write_cloud(t.file("out.xyz"), small_cloud(false, 3)), Error);
}

// ---------------------------------------------------------------------------------------------------
// Pose files

TEST(Poses, KittiTumRoundTripAndMatrix4) {
  TempDir t;
  std::vector<Eigen::Isometry3d> Ts;
  std::vector<StampedPose> stamped;
  for (int i = 0; i < 5; ++i) {
    Ts.push_back(make_isometry(0.1 * i, -0.2 * i, 0.7 * i, Eigen::Vector3d(i, -2.0 * i, 0.5)));
    stamped.push_back({1000.5 + i, Ts.back()});
  }
  write_kitti_poses(t.file("k.txt"), Ts);
  write_tum_poses(t.file("t.txt"), stamped);
  const auto k = read_kitti_poses(t.file("k.txt"));
  const auto tum = read_tum_poses(t.file("t.txt"));
  const auto auto_k = read_poses(t.file("k.txt"));
  const auto auto_t = read_poses(t.file("t.txt"));
  ASSERT_EQ(k.size(), 5u);
  ASSERT_EQ(tum.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(k[i].isApprox(Ts[i], 1e-12));
    EXPECT_TRUE(auto_k[i].isApprox(Ts[i], 1e-12));
    EXPECT_TRUE(tum[i].T_world_scan.isApprox(Ts[i], 1e-12));
    EXPECT_TRUE(auto_t[i].isApprox(Ts[i], 1e-12));
    EXPECT_EQ(tum[i].timestamp, 1000.5 + i);
  }
  // KITTI's own first line format (identity) and a matrix file with comments and commas.
  std::ofstream(t.file("id.txt")) << "1 0 0 0 0 1 0 0 0 0 1 0\n";
  EXPECT_TRUE(read_kitti_poses(t.file("id.txt"))[0].isApprox(Eigen::Isometry3d::Identity()));
  std::ofstream(t.file("m.txt")) << "# init\n0,-1,0,1\n1,0,0,2\n0,0,1,3\n0,0,0,1\n";
  const Eigen::Isometry3d M = read_matrix4(t.file("m.txt"));
  EXPECT_NEAR(M.translation().y(), 2.0, 1e-15);
  EXPECT_NEAR(M.linear()(1, 0), 1.0, 1e-12);

  std::ofstream(t.file("bad.txt")) << "1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n";
  try {
    read_kitti_poses(t.file("bad.txt"));
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), t.file("bad.txt"));
    EXPECT_NE(e.reason().find("line 2"), std::string::npos) << e.reason();
  }
  std::ofstream(t.file("short.txt")) << "1 0 0 0 0 1 0 0 0 0 1\n";
  EXPECT_THROW(read_kitti_poses(t.file("short.txt")), Error);
  std::ofstream(t.file("word.txt")) << "0 0 0 0 0 0 x 1\n";
  EXPECT_THROW(read_tum_poses(t.file("word.txt")), Error);
  EXPECT_THROW(read_matrix4(t.file("id.txt")), Error);  // 12 numbers, not 16
}

// ---------------------------------------------------------------------------------------------------
// Bad input: the library's error and the command's message and exit code.

TEST(BadInput, MissingFileDirectoryEmpty) {
  TempDir t;
  expect_error(t.file("missing.pcd"), "no such file");
  fs::create_directory(t.file("dir.pcd"));
  expect_error(t.file("dir.pcd"), "is a directory");
  expect_error(t.write("empty.ply", ""), "empty file");
  expect_error(t.write("cloud.las", "x"), "not a LAS file");
  expect_error(t.write("cloud.e57", "x"), "E57 is not supported");
  expect_error(t.write("cloud.bin", "x"), "unknown point cloud extension");
}

TEST(BadInput, TruncatedBinary) {
  TempDir t;
  // PCL pads binary files to a page: cut inside the point data itself.
  std::string full = bytes_of(data("pcl/room_sub_binary.pcd"));
  expect_error(t.write("trunc.pcd", full.substr(0, full.find("DATA binary\n") + 12 + 2931 * 12 - 5)), "truncated");
  full = bytes_of(data("pcl/room_sub_binary_compressed.pcd"));
  const std::size_t hdr = full.find("DATA binary_compressed\n") + 23;
  expect_error(t.write("trunc_c.pcd", full.substr(0, hdr + 100)), "truncated");
  expect_error(t.write("trunc_c2.pcd", full.substr(0, hdr + 5)), "truncated");
  full = bytes_of(data("open3d/room_sub_o3d_binary.ply"));
  expect_error(t.write("trunc.ply", full.substr(0, full.size() - 3)), "truncated");
  full = bytes_of(data("open3d/box_mesh_o3d_ascii.ply"));
  const std::size_t cut = full.find("end_header\n") + 11 + 20;
  expect_error(t.write("trunc_ascii.ply", full.substr(0, cut)), "truncated");
  expect_error(t.write("noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\n"), "end_header");
  expect_error(t.write("nodata.pcd", "VERSION 0.7\nFIELDS x y z\n"), "no DATA line");
}

TEST(BadInput, HeaderCountMismatch) {
  TempDir t;
  expect_error(t.write("fewer_lines.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 3, 1, "ascii") + "1 2 3\n4 5 6\n"),
               "header/count mismatch");
  expect_error(t.write("more_lines.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "ascii") + "1 2 3\n4 5 6\n"),
               "more data lines");
  expect_error(t.write("wh.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 2\n"
                                 "POINTS 5\nDATA ascii\n"),
               "header/count mismatch");
  expect_error(t.write("sizes.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n"),
               "header/count mismatch");
  expect_error(t.write("cols.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "ascii") + "1 2\n"),
               "expected 3 values");
  expect_error(t.write("noxyz.pcd", pcd_header("x y", "4 4", "F F", "1 1", 1, 1, "ascii") + "1 2\n"), "no x, y and z");
  expect_error(t.write("badtype.pcd", pcd_header("x y z", "4 4 3", "F F F", "1 1 1", 1, 1, "ascii") + "1 2 3\n"),
               "unsupported TYPE/SIZE");
  expect_error(t.write("noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n"),
               "no x, y and z");
  // The compressed size words disagree with the header's point count.
  std::string s = bytes_of(data("pcl/room_sub_binary_compressed.pcd"));
  const std::size_t at = s.find("POINTS 2931");
  ASSERT_NE(at, std::string::npos);
  s.replace(s.find("WIDTH 2931"), 10, "WIDTH 2930");
  s.replace(at, 11, "POINTS 2930");
  expect_error(t.write("size_words.pcd", s), "header/count mismatch");
}

TEST(BadInput, UnknownDataTypeAndFormat) {
  TempDir t;
  expect_error(t.write("data.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 1, 1, "binary_zstd") + "xxxxxxxxxxxx"),
               "unknown DATA type");
  expect_error(t.write("fmt.ply", "ply\nformat binary_middle_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n"),
               "unknown PLY format");
  expect_error(t.write("magic.ply", "PLY file\n"), "not a PLY file");
  expect_error(t.write("key.pcd", "VERSION 0.7\nFIELD x y z\n"), "unknown PCD header keyword");
}

TEST(BadInput, NonNumericAsciiNamesTheLine) {
  TempDir t;
  expect_error(t.write("word.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 2, 1, "ascii") + "1 2 3\n1 two 3\n"),
               "line 13: not a number: 'two'");
  expect_error(t.write("word.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                                   "property float z\nend_header\n1 2 3\n4 5 6e\n"),
               "line 9: not a number: '6e'");
  expect_error(t.write("word.xyz", "x y z\n1 2 3\n4 5 6\n7 8 z9\n"), "line 4: not a number: 'z9'");
  expect_error(t.write("short.csv", "1,2,3\n4,5\n"), "line 2: expected at least 3 values");
  expect_error(t.write("word.3d", "10 x 20\n1 2 3\n1 2 three\n"), "line 3: not a number");
}

TEST(BadInput, NanInfCoordinatesAndZeroFinitePoints) {
  TempDir t;
  // Some non-finite points: dropped and counted (1e39 overflows float: inf).
  const auto p = t.write("some_nan.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 4, 1, "ascii") +
                                             "1 2 3\nnan 0 0\n0 inf 0\n0 0 1e39\n");
  const auto c = read_cloud(p);
  EXPECT_EQ(c.cloud.size(), 1u);
  EXPECT_EQ(c.info.dropped_nonfinite, 3u);
  const CmdResult r = slidemap_cli("info --json '" + p + "'");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j[0]["dropped_nonfinite"], 3);
  EXPECT_EQ(j[0]["points"], 1);
  // None finite: an error.
  expect_error(t.write("all_nan.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 2, 1, "ascii") + "nan nan nan\n1 inf 2\n"),
               "no finite points");
  std::string b = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 2, 1, "binary");
  for (int i = 0; i < 6; ++i) put<float>(b, std::numeric_limits<float>::quiet_NaN());
  expect_error(t.write("all_nan_bin.pcd", b), "no finite points");
  expect_error(t.write("zero.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 0, 1, "binary")), "no finite points");
  expect_error(t.write("zero.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n"
                                   "property float y\nproperty float z\nend_header\n"),
               "no finite points");
  expect_error(t.write("header_only.xyz", "x,y,z\n"), "no finite points");
  expect_error(t.write("nan.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                                  "property float z\nend_header\nnan 1 2\n"),
               "no finite points");
}

TEST(BadInput, HugeDeclaredSizeInSmallFile) {
  TempDir t;
  // 2 GB declared (178956971 points x 12 bytes), a few bytes present: refused before allocating.
  std::string s = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 178956971, 1, "binary") + std::string(48, '\0');
  expect_error(t.write("huge.pcd", s), "truncated");
  s = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 178956971, 1, "binary_compressed");
  put<std::uint32_t>(s, 4);
  put<std::uint32_t>(s, 2147483652u);
  s += std::string(4, '\0');
  expect_error(t.write("huge_c.pcd", s), "cannot expand");
  // Width * height overflowing size_t.
  expect_error(t.write("overflow.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 18446744073709551615\n"
                                       "HEIGHT 3\nDATA binary\n"),
               "overflows");
  expect_error(t.write("huge.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 178956971\nproperty float x\n"
                                   "property float y\nproperty float z\nend_header\n" + std::string(24, '\0')),
               "truncated");
  expect_error(t.write("huge_ascii.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 2000000000, 1, "ascii") + "1 2 3\n"),
               "header/count mismatch");
  expect_error(t.write("wide.pcd", pcd_header("x y z w", "4 4 4 4", "F F F F", "1 1 1 1000000", 1, 1, "ascii") + "1 2 3 4\n"),
               "values per point");
  expect_error(t.write("huge_list.ply", "ply\nformat binary_little_endian 1.0\nelement face 1\n"
                                        "property list uint int idx\nelement vertex 1\nproperty float x\n"
                                        "property float y\nproperty float z\nend_header\n\xff\xff\xff\x7f"),
               "truncated");
}

TEST(BadInput, CorruptLzfStream) {
  TempDir t;
  std::string s = bytes_of(data("pcl/room_sub_binary_compressed.pcd"));
  const std::size_t hdr = s.find("DATA binary_compressed\n") + 23;
  // A back reference at the very start of the stream points before the output.
  std::string bad = s;
  bad[hdr + 8] = static_cast<char>(0xff);
  bad[hdr + 9] = static_cast<char>(0xff);
  expect_error(t.write("corrupt1.pcd", bad), "corrupt LZF stream");
  // Shorten the declared compressed size: the stream stops early.
  bad = s;
  std::uint32_t csize;
  std::memcpy(&csize, bad.data() + hdr, 4);
  csize /= 2;
  std::memcpy(bad.data() + hdr, &csize, 4);
  expect_error(t.write("corrupt2.pcd", bad), "corrupt LZF stream");
}

// A folder as a user has it: scans beside a KITTI poses file, a registration's 4x4 and notes.
struct ScanFolder {
  TempDir t;
  ScanFolder() {
    PointCloud c;
    c.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (const char* name : {"scan_2.pcd", "scan_10.pcd", "scan_1.pcd"}) write_cloud(t.file(name), c);
    t.write("poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n1 0 0 2 0 1 0 0 0 0 1 0\n");
    t.write("relative.txt", "1 0 0 0.5\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
    t.write("notes.md", "# scans of the hall\n");
  }
  std::string name(const std::string& path) const { return fs::path(path).filename().string(); }
  std::vector<std::string> names(const std::vector<std::string>& paths) const {
    std::vector<std::string> n;
    for (const auto& p : paths) n.push_back(name(p));
    return n;
  }
  std::map<std::string, std::string> ignored(const ScanListing& l) const {
    std::map<std::string, std::string> m;
    for (const auto& f : l.ignored) m[name(f.path)] = f.reason;
    return m;
  }
};

TEST(ScanListing, NaturalOrderAndIgnoredFilesWithReasons) {
  ScanFolder f;
  const ScanListing l = list_scan_folder(f.t.path().string());
  EXPECT_EQ(f.names(l.scans), (std::vector<std::string>{"scan_1.pcd", "scan_2.pcd", "scan_10.pcd"}));
  const auto ignored = f.ignored(l);
  ASSERT_EQ(ignored.size(), 3u);
  EXPECT_NE(ignored.at("poses.txt").find("pose"), std::string::npos) << ignored.at("poses.txt");
  EXPECT_NE(ignored.at("relative.txt").find("relative"), std::string::npos) << ignored.at("relative.txt");
  EXPECT_NE(ignored.at("notes.md").find("not a point cloud extension (.md)"), std::string::npos) << ignored.at("notes.md");
  // The content rule, for files whose names say nothing: copies of the two under other names are
  // still recognised, as are TUM poses, a timestamp list, an empty file and a PLY that is not one.
  EXPECT_EQ(not_a_scan(f.t.write("trajectory.txt", bytes_of(f.t.file("poses.txt")))), "KITTI poses: every line has 12 numbers (a 3x4 matrix a line)");
  EXPECT_EQ(not_a_scan(f.t.write("T_base_scan.csv", "1,0,0,0.5\n0,1,0,0\n0,0,1,0\n0,0,0,1\n")), "a 4x4 matrix: 4 lines of 4 numbers");
  EXPECT_EQ(not_a_scan(f.t.write("flat.txt", "1 0 0 0.5 0 1 0 0 0 0 1 0 0 0 0 1\n")), "4x4 matrices: every line has 16 numbers");
  EXPECT_EQ(not_a_scan(f.t.write("tum.txt", "# t x y z qx qy qz qw\n0 1 2 3 0 0 0 1\n1 1 2 3 0 0 0.6 0.8\n")),
            "TUM poses: every line has 8 numbers ending in a unit quaternion");
  EXPECT_EQ(not_a_scan(f.t.write("stamps.txt", "0.1\n0.2\n0.3\n")), "not a point list: its first data line has 1 value (x y z needs 3)");
  EXPECT_EQ(not_a_scan(f.t.write("empty.pcd", "")), "an empty file");
  EXPECT_NE(not_a_scan(f.t.write("fake.ply", "solid cube\n"))->find("not a PLY file"), std::string::npos);
  EXPECT_NE(not_a_scan(f.t.write("fake.pcd", "hello\n"))->find("not a PCD file"), std::string::npos);
  EXPECT_EQ(not_a_scan(f.t.write(".scan_3.pcd.tmp.pcd", "x")), "a hidden file");
  EXPECT_EQ(not_a_scan(f.t.write("scan_3.pose", "0 0 0\n0 0 0\n")), "a 3DTK pose file (.pose)");
  // Point lists stay scans: 4 lines of 3, 5 lines of 4 (not a matrix), a CSV with a header, a PTS count.
  EXPECT_EQ(not_a_scan(f.t.write("four.xyz", "0 0 0\n1 0 0\n0 1 0\n0 0 1\n")), std::nullopt);
  EXPECT_EQ(not_a_scan(f.t.write("five.txt", "0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n1 1 1 1\n")), std::nullopt);
  EXPECT_EQ(not_a_scan(f.t.write("header.csv", "x,y,z,intensity\n0,0,0,1\n1,0,0,1\n0,1,0,1\n0,0,1,1\n")), std::nullopt);
  EXPECT_EQ(not_a_scan(f.t.write("count.pts", "3\n0 0 0 1 2 3 4\n1 0 0 1 2 3 4\n0 1 0 1 2 3 4\n")), std::nullopt);
  EXPECT_EQ(not_a_scan(f.t.file("scan_1.pcd")), std::nullopt);
  // The folder again: the new point lists are scans, in natural order; everything else is reported.
  const ScanListing all = list_scan_folder(f.t.path().string());
  EXPECT_EQ(f.names(all.scans), (std::vector<std::string>{"count.pts", "five.txt", "four.xyz", "header.csv", "scan_1.pcd",
                                                          "scan_2.pcd", "scan_10.pcd"}));
  EXPECT_EQ(all.ignored.size(), 13u);

  EXPECT_TRUE(natural_less("scan_2", "scan_10"));
  EXPECT_FALSE(natural_less("scan_10", "scan_2"));
  EXPECT_TRUE(natural_less("Scan_9.pcd", "scan_10.pcd"));
  EXPECT_TRUE(natural_less("scan_010", "scan_10"));  // equal numbers: byte order decides
  EXPECT_TRUE(natural_less("a", "a1"));
  EXPECT_THROW(list_scan_folder(f.t.file("missing")), Error);
  EXPECT_THROW(list_scan_folder(f.t.file("scan_1.pcd")), Error);
}

TEST(ScanListing, GlobListFileAndOutputFolder) {
  ScanFolder f;
  const std::string dir = f.t.path().string();
  ScanListingConfig glob;
  glob.glob = "scan_1*";
  const ScanListing g = list_scan_folder(dir, glob);
  EXPECT_EQ(f.names(g.scans), (std::vector<std::string>{"scan_1.pcd", "scan_10.pcd"}));
  EXPECT_EQ(f.ignored(g).at("scan_2.pcd"), "does not match the glob 'scan_1*'");

  // A list file: its order, paths relative to the list's folder, comments and blanks skipped.
  fs::create_directories(f.t.path() / "lists");
  const std::string lst = f.t.write("lists/three.lst", "# the way back\n../scan_10.pcd\n\n  ../scan_1.pcd  \r\n" + f.t.file("scan_2.pcd") + "\n");
  EXPECT_EQ(read_scan_list(lst), (std::vector<std::string>{f.t.file("scan_10.pcd"), f.t.file("scan_1.pcd"), f.t.file("scan_2.pcd")}));
  EXPECT_TRUE(is_scan_list_path(lst));
  EXPECT_TRUE(is_scan_list_path("a/b.LIST"));
  EXPECT_FALSE(is_scan_list_path("a/b.txt"));
  try {
    read_scan_list(f.t.write("lists/bad.lst", "../scan_1.pcd\n../scan_99.pcd\n"));
    ADD_FAILURE() << "no error for a missing scan";
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), f.t.file("lists/bad.lst"));
    EXPECT_NE(e.reason().find("line 2: no such file"), std::string::npos) << e.reason();
  }
  EXPECT_THROW(read_scan_list(f.t.write("lists/notes.lst", "../notes.md\n")), Error);
  EXPECT_THROW(read_scan_list(f.t.write("lists/empty.lst", "# nothing\n")), Error);

  // The output folder: a subfolder that is it is reported as such; when the folder itself is the
  // output folder, the map's own clouds in it are not scans.
  fs::create_directories(f.t.path() / "out");
  write_cloud(f.t.file("out/map.pcd"), read_cloud(f.t.file("scan_1.pcd")).cloud);
  write_cloud(f.t.file("map.pcd"), read_cloud(f.t.file("scan_1.pcd")).cloud);
  ScanListingConfig out;
  out.output_folder = f.t.file("out");
  out.output_names = {"map.ply", "map.pcd"};
  const ScanListing o = list_scan_folder(dir, out);
  EXPECT_EQ(f.ignored(o).at("out"), "the output folder");
  EXPECT_EQ(f.names(o.scans), (std::vector<std::string>{"map.pcd", "scan_1.pcd", "scan_2.pcd", "scan_10.pcd"}));
  out.output_folder = dir;
  const ScanListing same = list_scan_folder(dir, out);
  EXPECT_EQ(f.names(same.scans), (std::vector<std::string>{"scan_1.pcd", "scan_2.pcd", "scan_10.pcd"}));
  EXPECT_EQ(f.ignored(same).at("map.pcd"), "an output of this run (this folder is the output folder)");
}

// The same through `slidemap map --list`: the scans in mapping order on stdout, every ignored file
// with its reason on stderr; --glob, a list file, and --out's own outputs.
TEST(ScanListing, MapCommandListsScansAndSaysWhatItIgnored) {
#ifndef SLIDEMAP_HAVE_MAPPING
  GTEST_SKIP() << "built without the mapping module (no `map` command)";
#endif
  ScanFolder f;
  const std::string dir = f.t.path().string();
  CmdResult r = slidemap_cli("map '" + dir + "' --list");
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string s1 = f.t.file("scan_1.pcd"), s2 = f.t.file("scan_2.pcd"), s10 = f.t.file("scan_10.pcd");
  EXPECT_NE(r.output.find(s1 + "\n" + s2 + "\n" + s10 + "\n"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ignored " + f.t.file("poses.txt") + ": named like a pose"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ignored " + f.t.file("relative.txt") + ": named like"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("ignored " + f.t.file("notes.md") + ": not a point cloud extension"), std::string::npos) << r.output;

  r = slidemap_cli("map '" + dir + "' --glob 'scan_1*' --list");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(s1 + "\n" + s10 + "\n"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find(s2 + "\n"), std::string::npos) << r.output;
  r = slidemap_cli("map '" + dir + "' --glob 'nothing*' --list");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("no point cloud files in this folder match --glob 'nothing*'"), std::string::npos) << r.output;
  r = slidemap_cli("map '" + s1 + "' --glob 'scan*' --list");
  EXPECT_EQ(r.code, 1) << r.output;

  const std::string lst = f.t.write("back.list", "scan_10.pcd\nscan_2.pcd\n");
  r = slidemap_cli("map '" + lst + "' --list");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(s10 + "\n" + s2 + "\n"), std::string::npos) << r.output;

  // --out is this folder, holding a previous run's map: never an input, in a listing or by name.
  write_cloud(f.t.file("map.pcd"), read_cloud(s1).cloud);
  r = slidemap_cli("map '" + dir + "' --out '" + dir + "' --list");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("ignored " + f.t.file("map.pcd") + ": an output of this run"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find(f.t.file("map.pcd") + "\n"), std::string::npos) << r.output;
  r = slidemap_cli("map '" + s1 + "' '" + f.t.file("map.pcd") + "' --out '" + dir + "' --list");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("outputs are never read as input"), std::string::npos) << r.output;
  EXPECT_EQ(slidemap_cli("map '" + dir + "'").code, 2);  // neither --out nor --list
}

TEST(Cli, UsageErrorsExit2AndHelp) {
  EXPECT_EQ(slidemap_cli("info --bogus x.pcd").code, 2);
  EXPECT_EQ(slidemap_cli("").code, 2);
  EXPECT_EQ(slidemap_cli("convert onlyone.pcd").code, 2);
  EXPECT_EQ(slidemap_cli("convert a.pcd b.pcd --ascii --compressed").code, 2);
  const CmdResult h = slidemap_cli("info --help");
  EXPECT_EQ(h.code, 0);
  EXPECT_NE(h.output.find("--json"), std::string::npos);
  const CmdResult c = slidemap_cli("convert --help");
  EXPECT_EQ(c.code, 0);
  EXPECT_NE(c.output.find("--voxel"), std::string::npos);
}

TEST(Cli, InfoReportsEveryFixture) {
  std::string args;
  std::vector<std::string> rels;
  for (const auto& [rel, e] : expected().items())
    if (e.is_object()) {
      rels.push_back(rel);
      args += " '" + data(rel) + "'";
    }
  const CmdResult r = slidemap_cli("info --json" + args);
  ASSERT_EQ(r.code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  ASSERT_EQ(j.size(), rels.size());
  for (std::size_t i = 0; i < rels.size(); ++i) {
    EXPECT_EQ(j[i]["points"], expected()[rels[i]]["points"]) << rels[i];
    EXPECT_EQ(j[i]["dropped_nonfinite"], expected()[rels[i]]["dropped_nonfinite"]) << rels[i];
    EXPECT_NEAR(j[i]["bbox"]["max"][2].get<double>(), expected()[rels[i]]["bbox_max"][2].get<double>(), 1e-5);
  }
  const CmdResult text = slidemap_cli("info '" + data("pcl/organized_nan_binary_compressed.pcd") + "'");
  EXPECT_EQ(text.code, 0);
  EXPECT_NE(text.output.find("organized: 40 x 30"), std::string::npos) << text.output;
  EXPECT_NE(text.output.find("dropped:   101"), std::string::npos) << text.output;
}

TEST(Cli, ConvertWritesEveryEncodingAndDownsamples) {
  TempDir t;
  const std::string in = data("pcl/fastgicp_sub_binary_compressed.pcd");
  const auto source = read_cloud(in).cloud;
  for (const std::string& out_opt : {std::string("out.pcd"), std::string("out_a.pcd --ascii"), std::string("out_c.pcd --compressed"),
                                     std::string("out.ply"), std::string("out_a.ply --ascii"), std::string("out_b.ply --big-endian")}) {
    const std::string out = out_opt.substr(0, out_opt.find(' '));
    const CmdResult r = slidemap_cli("convert '" + in + "' '" + t.file(out) + "'" + out_opt.substr(out.size()));
    ASSERT_EQ(r.code, 0) << r.output;
    expect_same(source, read_cloud(t.file(out)).cloud);
  }
  const CmdResult v = slidemap_cli("convert '" + in + "' '" + t.file("v.ply") + "' --voxel 5");
  ASSERT_EQ(v.code, 0) << v.output;
  const auto down = read_cloud(t.file("v.ply")).cloud;
  EXPECT_LT(down.size(), source.size());
  EXPECT_GT(down.size(), 0u);
  // Errors name the file: an unwritable extension, --compressed on PLY, a bad input.
  CmdResult e = slidemap_cli("convert '" + in + "' '" + t.file("x.xyz") + "'");
  EXPECT_EQ(e.code, 1);
  EXPECT_NE(e.output.find("slidemap: error: " + t.file("x.xyz") + ": "), std::string::npos) << e.output;
  e = slidemap_cli("convert '" + in + "' '" + t.file("x.ply") + "' --compressed");
  EXPECT_EQ(e.code, 1);
  e = slidemap_cli("convert '" + t.file("missing.pcd") + "' '" + t.file("y.ply") + "'");
  EXPECT_EQ(e.code, 1);
  EXPECT_NE(e.output.find(t.file("missing.pcd") + ": no such file"), std::string::npos) << e.output;
  EXPECT_FALSE(fs::exists(t.file("y.ply")));
  EXPECT_EQ(slidemap_cli("convert '" + in + "' '" + t.file("z.ply") + "' --voxel -1").code, 2);
}

// ---------------------------------------------------------------------------------------------------
// The shared real scans, when present (they are not part of a clone): counts from the data set README.

TEST(RealData, SharedScansWhenPresent) {
  const std::string d = std::string(SLIDEMAP_SHARED_DIR) + "/datasets/";
  if (!fs::exists(d + "pcl-room-scans/room_scan1.pcd")) GTEST_SKIP() << "no " << d << ": shared data sets not present";
  const auto room = read_cloud(d + "pcl-room-scans/room_scan1.pcd");
  EXPECT_EQ(room.cloud.size(), 112586u);
  EXPECT_EQ(room.info.encoding, "binary_compressed");
  EXPECT_EQ(read_cloud(d + "pcl-room-scans/room_scan2.pcd").cloud.size(), 112624u);
  const auto lidar = read_cloud(d + "fastgicp-pair/251370668.pcd");
  EXPECT_EQ(lidar.cloud.size(), 69088u);
  EXPECT_TRUE(lidar.cloud.has_intensity());
}

TEST(RealData, SubtSurveyMapAscii16Fields) {
  const std::string zip =
      std::string(SLIDEMAP_SHARED_DIR) + "/datasets/subt-urban-alpha-lower/Urban_Circuit_LowRes_Scan_alpha_LowerFloor.pcd.zip";
  if (!fs::exists(zip)) GTEST_SKIP() << "no " << zip;
  TempDir t;
  const CmdResult u = run(std::string(kPython) + " -m zipfile -e '" + zip + "' '" + t.path().string() + "'");
  if (u.code != 0) GTEST_SKIP() << "cannot unzip: " << u.output;
  const std::string pcd = t.file("Urban_Circuit_LowRes_Scan_alpha_LowerFloor.pcd");
  const auto c = read_cloud(pcd);
  EXPECT_EQ(c.cloud.size(), 259086u);  // the data set README
  ASSERT_EQ(c.info.fields.size(), 16u);
  EXPECT_EQ(c.info.fields[3], "intensity");  // F8
  // Oracle: a plain stream parse of the same ascii file.
  const auto rows = parse_ascii_pcd_simple(pcd);
  ASSERT_EQ(rows.size(), c.cloud.size());
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
  double isum = 0, isum_ours = 0;
  for (const auto& r : rows) {
    const Eigen::Vector3d p(r[0], r[1], r[2]);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
    isum += static_cast<float>(r[3]);
  }
  for (float v : c.cloud.intensity) isum_ours += v;
  const BoundingBox box = bounding_box(c.cloud);
  EXPECT_LT((box.min - lo).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((box.max - hi).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_NEAR(isum_ours, isum, 1e-9 * isum);
}

// ---------------------------------------------------------------------------------------------------
// LAS: the shared real files and files laspy writes (every point format), read as laspy reads them;
// files slidemap writes, read back by laspy. laspy (../shared/tools/laspy-2.5.4) is the oracle.

namespace {

std::string laspy_command() {
  const std::string laspy = std::string(SLIDEMAP_SHARED_DIR) + "/tools/laspy-2.5.4";
  if (!fs::exists(laspy + "/laspy/__init__.py")) return {};
  const std::string cmd = "PYTHONPATH='" + laspy + "' " + kPython + " '" + data("las/laspy_oracle.py") + "'";
  return cmd;
}

nlohmann::json laspy_dump(const std::string& path) {
  const CmdResult r = run(laspy_command() + " dump '" + path + "'");
  EXPECT_EQ(r.code, 0) << r.output;
  return nlohmann::json::parse(r.output);
}

// Our reading of `path` equals laspy's: count, field names, x y z as float (bit for bit: both compute
// X * scale + offset in double), intensity, every extra-bytes dimension.
void expect_las_equal(const std::string& path, const nlohmann::json& oracle) {
  const LoadedCloud c = read_cloud(path);
  SCOPED_TRACE(path);
  EXPECT_EQ(c.info.format, CloudFormat::Las);
  EXPECT_EQ(c.info.encoding, "LAS " + oracle["version"].get<std::string>() + " point format " + std::to_string(oracle["point_format"].get<int>()));
  EXPECT_EQ(c.info.fields, oracle["fields"].get<std::vector<std::string>>());
  const std::size_t n = oracle["count"];
  ASSERT_EQ(c.cloud.size(), n);
  ASSERT_TRUE(c.cloud.has_intensity());
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_EQ(c.cloud.points[i].x(), oracle["x"][i].get<float>()) << i;
    ASSERT_EQ(c.cloud.points[i].y(), oracle["y"][i].get<float>()) << i;
    ASSERT_EQ(c.cloud.points[i].z(), oracle["z"][i].get<float>()) << i;
    ASSERT_EQ(c.cloud.intensity[i], oracle["intensity"][i].get<float>()) << i;
  }
  ASSERT_EQ(c.attributes.size(), oracle["extra"].size());
  for (const auto& a : c.attributes) {
    const auto& e = oracle["extra"][a.name];
    ASSERT_EQ(a.components, e["components"].get<std::size_t>()) << a.name;
    ASSERT_EQ(a.values.size(), e["values"].size()) << a.name;
    for (std::size_t i = 0; i < a.values.size(); ++i) ASSERT_DOUBLE_EQ(a.values[i], e["values"][i].get<double>()) << a.name << " " << i;
  }
}

}  // namespace

TEST(Las, RealFilesReadAsLaspyReadsThem) {
  if (laspy_command().empty()) GTEST_SKIP() << "laspy not found under " << SLIDEMAP_SHARED_DIR << "/tools";
  // 1.1 pf 1, 1.2 pf 3, 1.3 pf 4 (waveform), 1.4 pf 6 (with and without EVLRs), 1.4 pf 3 with extra bytes.
  for (const char* f : {"simple1_1.las", "simple.las", "simple1_3.las", "test1_4.las", "1_4_w_evlr.las", "extrabytes.las"})
    expect_las_equal(data(std::string("las/") + f), laspy_dump(data(std::string("las/") + f)));
  // Counts stated by the data set README, independently of both readers.
  EXPECT_EQ(read_cloud(data("las/simple.las")).cloud.size(), 1065u);
  EXPECT_EQ(read_cloud(data("las/simple1_3.las")).cloud.size(), 999u);
  EXPECT_EQ(read_cloud(data("las/test1_4.las")).cloud.size(), 1000u);
}

TEST(Las, EveryPointFormatLaspyWrites) {
  if (laspy_command().empty()) GTEST_SKIP() << "laspy not found";
  TempDir t;
  const CmdResult w = run(laspy_command() + " write '" + t.path().string() + "'");
  ASSERT_EQ(w.code, 0) << w.output;
  for (int pf = 0; pf <= 10; ++pf) {
    const std::string base = t.file("pf" + std::to_string(pf));
    std::ifstream in(base + ".json");
    const auto oracle = nlohmann::json::parse(in);
    ASSERT_EQ(oracle["point_format"].get<int>(), pf);
    expect_las_equal(base + ".las", oracle);
  }
}

TEST(Las, WrittenFilesReadBackByLaspy) {
  TempDir t;
  PointCloud c = small_cloud(true, 700);
  c.points[3] = Eigen::Vector3f(1234.5678f, -9876.25f, 0.0001f);  // a wider span and a fine value
  c.intensity[5] = 70000.f;                                        // clamped to 65535
  c.intensity[6] = -3.f;                                           // clamped to 0
  write_cloud(t.file("out.las"), c);
  const LoadedCloud back = read_cloud(t.file("out.las"));
  ASSERT_EQ(back.cloud.size(), c.size());
  EXPECT_EQ(back.info.encoding, "LAS 1.2 point format 0");
  for (std::size_t i = 0; i < c.size(); ++i) {
    // 0.1 mm steps: within half a step and a float's rounding of the coordinate.
    for (int k = 0; k < 3; ++k)
      ASSERT_NEAR(back.cloud.points[i][k], c.points[i][k], 0.5e-4 + 1e-7 * std::abs(c.points[i][k])) << i;
    const float want = i == 5 ? 65535.f : i == 6 ? 0.f : std::nearbyint(c.intensity[i]);
    ASSERT_EQ(back.cloud.intensity[i], want) << i;
  }
  if (laspy_command().empty()) GTEST_SKIP() << "laspy not found: our own read-back only";
  expect_las_equal(t.file("out.las"), laspy_dump(t.file("out.las")));
  // Without intensity: written as 0.
  write_cloud(t.file("plain.las"), small_cloud(false, 10));
  const auto plain = laspy_dump(t.file("plain.las"));
  for (const auto& v : plain["intensity"]) EXPECT_EQ(v.get<double>(), 0.0);
}

TEST(Las, LazAndCompressedFlagAreRefusedByName) {
  expect_error(data("las/simple.laz"), "LAZ (LASzip-compressed LAS) is not supported");
  TempDir t;
  // The same LAS bytes renamed: the point format's compression bit (LASzip sets bit 7) is caught too.
  std::string bytes = bytes_of(data("las/simple.las"));
  bytes[104] = static_cast<char>(bytes[104] | 0x80);
  expect_error(t.write("compressed.las", bytes), "LAZ (LASzip-compressed LAS) is not supported");
}

// ---------------------------------------------------------------------------------------------------
// PTX: the registration header is the scan's pose; later scans of one file join the first's frame.

namespace {

std::string ptx_scan(std::size_t cols, std::size_t rows, const Eigen::Isometry3d& T, const std::vector<Eigen::Vector4d>& points) {
  std::ostringstream s;
  s.precision(17);
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d t = T.translation();
  s << cols << "\n" << rows << "\n" << t.x() << " " << t.y() << " " << t.z() << "\n";
  for (int c = 0; c < 3; ++c) s << R(0, c) << " " << R(1, c) << " " << R(2, c) << "\n";  // the scanner's axes
  for (int c = 0; c < 3; ++c) s << R(0, c) << " " << R(1, c) << " " << R(2, c) << " 0\n";  // line c = column c
  s << t.x() << " " << t.y() << " " << t.z() << " 1\n";
  for (const auto& p : points) s << p.x() << " " << p.y() << " " << p.z() << " " << p.w() << "\n";
  return s.str();
}

}  // namespace

TEST(Ptx, RegistrationIsThePoseAndMissingReturnsAreDropped) {
  TempDir t;
  Eigen::Isometry3d T1 = Eigen::Isometry3d::Identity(), T2 = Eigen::Isometry3d::Identity();
  T1.linear() = Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T1.translation() = Eigen::Vector3d(10, -4, 1.5);
  T2.linear() = Eigen::AngleAxisd(-1.2, Eigen::Vector3d(0.1, 0.2, 1).normalized()).toRotationMatrix();
  T2.translation() = Eigen::Vector3d(25, 3, 1.2);
  const std::vector<Eigen::Vector4d> a = {{1, 2, 3, 0.5}, {0, 0, 0, 0.5}, {-4, 5, 0.25, 0.75}, {7, -1, 2, 1.0}};
  const std::vector<Eigen::Vector4d> b = {{2, 1, 0.5, 0.25}, {3, 3, 3, 0.125}};
  const std::string one = t.write("one.ptx", ptx_scan(2, 2, T1, a));
  const LoadedCloud c = read_cloud(one);
  EXPECT_EQ(c.info.format, CloudFormat::Ptx);
  ASSERT_TRUE(c.info.T_world_scan.has_value());
  EXPECT_LT((c.info.T_world_scan->matrix() - T1.matrix()).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(c.info.width, 2u);
  EXPECT_EQ(c.info.height, 2u);
  EXPECT_EQ(c.info.declared_points, 4u);
  EXPECT_EQ(c.info.dropped_nonfinite, 1u);  // the 0 0 0 missing return
  ASSERT_EQ(c.cloud.size(), 3u);
  EXPECT_EQ(c.cloud.points[1], Eigen::Vector3f(-4, 5, 0.25f));  // in the scanner's frame, untouched
  EXPECT_EQ(c.cloud.intensity[2], 1.0f);
  EXPECT_EQ(c.cloud.sensor_origin, Eigen::Vector3f::Zero());
  // Two scans in one file: the second's points are moved into the first's frame, T1^-1 T2 p.
  const LoadedCloud two = read_cloud(t.write("two.ptx", ptx_scan(2, 2, T1, a) + ptx_scan(1, 2, T2, b)));
  ASSERT_EQ(two.cloud.size(), 5u);
  EXPECT_EQ(two.info.encoding, "ascii, 2 scans");
  for (std::size_t k = 0; k < b.size(); ++k) {
    const Eigen::Vector3d want = T1.inverse() * (T2 * b[k].head<3>());
    EXPECT_LT((two.cloud.points[3 + k].cast<double>() - want).norm(), 1e-5) << k;
  }
  // The command shows it like any cloud.
  const CmdResult r = slidemap_cli("info --json '" + one + "'");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(nlohmann::json::parse(r.output)[0]["points"], 3);
}

// ---------------------------------------------------------------------------------------------------
// Hostile input: every file of tests/data/bad/ and the big or special ones made here get a clear error
// (exit 1, the file named) within 2 s, with no crash; none takes more than 100 MB.

namespace {

struct Timed {
  CmdResult r;
  double seconds = 0;
};

Timed timed_cli(const std::string& args) {
  const auto t0 = std::chrono::steady_clock::now();
  Timed t;
  // A hang is killed after 20 s (and shows as exit 137), so the test reports it instead of hanging.
  t.r = run("timeout -s KILL 20 '" + std::string(SLIDEMAP_BINARY) + "' " + args);
  t.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return t;
}

#ifdef SLIDEMAP_SANITIZED
constexpr double kHostileSeconds = 20.0, kHostileMb = 1000.0;  // ASan's shadow memory and slow-down
#else
constexpr double kHostileSeconds = 2.0, kHostileMb = 100.0;
#endif

void expect_refused(const std::string& path, const std::string& needle = "") {
  const Timed t = timed_cli("info '" + path + "'");
  SCOPED_TRACE(path);
  EXPECT_EQ(t.r.code, 1) << t.r.output;
  EXPECT_NE(t.r.output.find("slidemap: error: " + path + ": "), std::string::npos) << t.r.output;
  if (!needle.empty()) {
    EXPECT_NE(t.r.output.find(needle), std::string::npos) << t.r.output;
  }
  EXPECT_LT(t.seconds, kHostileSeconds);
}

double children_max_rss_mb() {
  rusage u{};
  ::getrusage(RUSAGE_CHILDREN, &u);
  return u.ru_maxrss / 1024.0;  // KiB on Linux
}

}  // namespace

TEST(Hostile, EveryFileOfTheBadCorpusIsRefusedQuickly) {
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(data("bad")))
    if (e.path().extension() != ".md") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 50u);
  for (const auto& f : files) {
    const std::string ext = fs::path(f).extension().string();
    if (ext == ".pose") {
      EXPECT_THROW(read_3dtk_pose(f), Error) << f;
    } else if (f.find("poses") != std::string::npos || f.find("kitti") != std::string::npos) {
      EXPECT_THROW(read_poses(f), Error) << f;
    } else {
      expect_refused(f);
    }
  }
  EXPECT_LT(children_max_rss_mb(), kHostileMb);
}

TEST(Hostile, BigAndSpecialFiles) {
  TempDir t;
  // The 3DTK resolution line that made std::regex recurse once per character: now a valid header.
  const std::string spaces = t.write("spaces.3d", std::string(200000, ' ') + "1 x 1\n1 2 3\n");
  const Timed ok = timed_cli("info '" + spaces + "'");
  EXPECT_EQ(ok.r.code, 0) << ok.r.output;
  EXPECT_LT(ok.seconds, kHostileSeconds);
  expect_refused(t.write("digits.3d", std::string(60000, '7') + "\n"), "no finite points");
  // One line of 3 MB: refused after the first MiB, naming the line.
  expect_refused(t.write("long.xyz", "1 2 3\n" + std::string(3 << 20, '5') + "\n"), "line 2: longer than 1 MiB");
  expect_refused(t.write("long.pcd", std::string(3 << 20, '#') + "\n"), "line 1: longer than 1 MiB");
  // A 2 GB file of zeros (sparse: nothing written): its header is refused without reading the body.
  for (const char* name : {"zeros.pcd", "zeros.ply", "zeros.xyz", "zeros.las", "zeros.ptx", "zeros.3d"}) {
    const std::string z = t.file(name);
    { std::ofstream(z, std::ios::binary) << ""; }
    fs::resize_file(z, std::size_t(2) << 30);
    expect_refused(z);
  }
  // Devices, a FIFO and a directory named like scans: refused by stat() before open(), at once.
  fs::create_symlink("/dev/zero", t.file("zero.pcd"));
  expect_refused(t.file("zero.pcd"), "is a character device, not a regular file");
  fs::create_symlink("/dev/urandom", t.file("random.ply"));
  expect_refused(t.file("random.ply"), "is a character device, not a regular file");
  ASSERT_EQ(::mkfifo(t.file("fifo.xyz").c_str(), 0600), 0);
  expect_refused(t.file("fifo.xyz"), "is a FIFO (named pipe), not a regular file");
  fs::create_directory(t.file("folder.las"));
  expect_refused(t.file("folder.las"), "is a directory");
#ifdef SLIDEMAP_HAVE_REGISTRATION
  // A FIFO as the --config file or the --init matrix: refused, not waited on.
  ASSERT_EQ(::mkfifo(t.file("fifo.json").c_str(), 0600), 0);
  const std::string in = data("pcl/fastgicp_sub_binary_compressed.pcd");
  for (const std::string opt : {"--config", "--init"}) {
    const Timed r = timed_cli("register '" + in + "' '" + in + "' " + opt + " '" + t.file("fifo.json") + "'");
    EXPECT_EQ(r.r.code, 1) << r.r.output;
    EXPECT_NE(r.r.output.find(t.file("fifo.json") + ": "), std::string::npos) << r.r.output;
    EXPECT_NE(r.r.output.find("FIFO"), std::string::npos) << r.r.output;
    EXPECT_LT(r.seconds, kHostileSeconds);
  }
#endif
  // The same through the library and through `map`'s folder listing (which never opens a FIFO).
  EXPECT_THROW(read_cloud(t.file("fifo.xyz")), Error);
  const auto listing = list_scan_folder(t.path().string());
  for (const auto& f : listing.scans) EXPECT_NE(fs::path(f).filename(), "fifo.xyz");
  EXPECT_LT(children_max_rss_mb(), kHostileMb);
}

TEST(Hostile, FileNamesThatAreNotUtf8) {
  EXPECT_TRUE(is_valid_utf8("plain/ascii.pcd"));
  EXPECT_TRUE(is_valid_utf8("gr\xC3\xBC\xC3\x9F/\xE2\x82\xAC/\xF0\x9F\x98\x80"));  // 2-, 3- and 4-byte forms
  EXPECT_FALSE(is_valid_utf8("\xC0\xAF"));          // overlong '/'
  EXPECT_FALSE(is_valid_utf8("\xED\xA0\x80"));      // a surrogate
  EXPECT_FALSE(is_valid_utf8("\xF4\x90\x80\x80"));  // past U+10FFFF
  EXPECT_EQ(valid_utf8("a\xFF" "b\xE2\x82"), "a\xEF\xBF\xBD" "b\xEF\xBF\xBD\xEF\xBF\xBD");
  EXPECT_EQ(valid_utf8("\xE2\x82\xAC"), "\xE2\x82\xAC");
  TempDir t;
  const std::string name = t.file("scan_\xFF\xFE_latin1_\xE9.pcd");
  write_cloud(name, small_cloud(true, 20));
  const CmdResult r = slidemap_cli("info --json '" + name + "'");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);  // throws on invalid UTF-8
  EXPECT_EQ(j[0]["path"].get<std::string>(), valid_utf8(name));
  EXPECT_EQ(j[0]["points"], 20);
  // Field names come from the file too: a header line with a byte that is not UTF-8.
  const std::string header = t.write("header.csv", "x,y,z,\xFFintensity\n1,2,3,4\n");
  const CmdResult h = slidemap_cli("info --json '" + header + "'");
  ASSERT_EQ(h.code, 0) << h.output;
  EXPECT_EQ(nlohmann::json::parse(h.output)[0]["fields"][3].get<std::string>(), "\xEF\xBF\xBDintensity");
  // An error naming such a file is printed, not thrown.
  const CmdResult e = slidemap_cli("info '" + t.file("missing_\xFF.pcd") + "'");
  EXPECT_EQ(e.code, 1) << e.output;
  EXPECT_NE(e.output.find("missing_\xFF.pcd: no such file"), std::string::npos) << e.output;
}

// ---------------------------------------------------------------------------------------------------
// Numeric options: NaN, infinities and grids the memory cannot hold are usage errors naming the option.

TEST(Options, NumericValuesAreCheckedWithTheirRange) {
  const std::string in = data("pcl/fastgicp_sub_binary_compressed.pcd");
  TempDir t;
  auto usage = [&](const std::string& args, const std::string& option) {
    const Timed r = timed_cli(args);
    EXPECT_EQ(r.r.code, 2) << args << "\n" << r.r.output;
    EXPECT_NE(r.r.output.find(option), std::string::npos) << args << "\n" << r.r.output;
    EXPECT_LT(r.seconds, kHostileSeconds) << args;
  };
  for (const char* v : {"nan", "inf", "-inf", "0", "-1", "1e-12", "1e300", "abc"})
    usage("convert '" + in + "' '" + t.file("o.pcd") + "' --voxel " + v, "--voxel");
  const CmdResult fine = slidemap_cli("convert '" + in + "' '" + t.file("o.pcd") + "' --voxel 0.05");
  EXPECT_EQ(fine.code, 0) << fine.output;
#ifdef SLIDEMAP_HAVE_AXIS
  usage("axis '" + in + "' --spacing 1e-12", "--spacing");
  usage("axis '" + in + "' --spacing nan", "--spacing");
  usage("axis '" + in + "' --spacing 0.001", "--spacing");  // finer than 1 cm: seconds per scan for nothing
  usage("axis '" + in + "' --voxel nan", "--voxel");
  usage("axis '" + in + "' --gravity 0 0 nan", "--gravity");
  usage("axis '" + in + "' --gravity 0 0 0", "--gravity");
#endif
#ifdef SLIDEMAP_HAVE_REGISTRATION
  usage("register '" + in + "' '" + in + "' --set slide.images.box_spacing_m=1e-12", "slide.images.box_spacing_m");
  usage("register '" + in + "' '" + in + "' --set slide.images.box_spacing_m=0.001", "slide.images.box_spacing_m");
  usage("register '" + in + "' '" + in + "' --set icp.voxel_m=nan", "icp.voxel_m");
  usage("register '" + in + "' '" + in + "' --set icp.trim_fraction=2", "icp.trim_fraction");
  usage("register '" + in + "' '" + in + "' --set no.such.key=1", "no.such.key");
  usage("register '" + in + "' '" + in + "' --gravity 0,0,nan", "--gravity");
#endif
#ifdef SLIDEMAP_HAVE_MAPPING
  usage("map '" + in + "' --out '" + t.file("m") + "' --map-voxel 1e-300", "--map-voxel");
  usage("map '" + in + "' --out '" + t.file("m") + "' --map-voxel nan", "--map-voxel");
#endif
#ifdef SLIDEMAP_HAVE_SIMULATION
  usage("simulate tunnel --out '" + t.file("s") + "' --spacing nan", "--spacing");
  usage("simulate tunnel --out '" + t.file("s") + "' --noise inf", "--noise");
#endif
}

#ifdef SLIDEMAP_HAVE_MAPPING
TEST(MapVoxel, KeysDoNotWrapAndTooFineIsAnError) {
  // Two points 2^21 voxels apart: a 21-bit packed key wrapped them onto one voxel.
  PointCloud scan;
  const double voxel = 1e-3;
  scan.points = {Eigen::Vector3f(0.0005f, 0, 0), Eigen::Vector3f(float(2097152 * voxel + 0.0005), 0, 0),
                 Eigen::Vector3f(0.0005f, float(2097152 * voxel + 0.0005), 0), Eigen::Vector3f(0.0006f, 0, 0)};
  const auto map = merge_scans(1, [&](std::size_t) { return scan; }, {Eigen::Isometry3d::Identity()}, voxel);
  EXPECT_EQ(map.cloud.size(), 3u);  // the last point shares the first one's voxel
  EXPECT_THROW(merge_scans(1, [&](std::size_t) { return scan; }, {Eigen::Isometry3d::Identity()}, 1e-300), Error);
  EXPECT_THROW(merge_scans(1, [&](std::size_t) { return scan; }, {Eigen::Isometry3d::Identity()}, std::nan("")), Error);
}
#endif

TEST(ScanListing, LasAndPtxAreScansLazIsNamedAsUnsupported) {
  TempDir t;
  fs::copy_file(data("las/simple.las"), t.file("scan_2.las"));
  fs::copy_file(data("las/simple.laz"), t.file("scan_3.laz"));
  t.write("scan_1.ptx", ptx_scan(1, 1, Eigen::Isometry3d::Identity(), {{1, 2, 3, 0.5}}));
  t.write("scan_4.las", "not a las file");
  const ScanListing l = list_scan_folder(t.path().string());
  ASSERT_EQ(l.scans.size(), 2u);
  EXPECT_EQ(fs::path(l.scans[0]).filename(), "scan_1.ptx");
  EXPECT_EQ(fs::path(l.scans[1]).filename(), "scan_2.las");
  std::map<std::string, std::string> ignored;
  for (const auto& i : l.ignored) ignored[fs::path(i.path).filename().string()] = i.reason;
  EXPECT_NE(ignored["scan_3.laz"].find("LAZ (compressed LAS) is not supported"), std::string::npos) << ignored["scan_3.laz"];
  EXPECT_NE(ignored["scan_4.las"].find("not a LAS file"), std::string::npos) << ignored["scan_4.las"];
}
