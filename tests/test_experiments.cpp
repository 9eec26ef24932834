// SPDX-License-Identifier: GPL-3.0-or-later
// experiments/: the table math against hand-computed values, the intersection pairs against a
// hand-made centerline topology, merge of shards against an unsharded run, and a tiny end-to-end run
// of every experiment, its numbers checked against the simulated ground truth.
#include <gtest/gtest.h>

#include "tests/temp_root.hpp"
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "experiments/dataset.hpp"
#include "experiments/experiment.hpp"
#include "experiments/table.hpp"
#include "experiments/topology.hpp"
#include "geometry/error.hpp"
#include "mapping/evaluation.hpp"

namespace fs = std::filesystem;
using namespace slidemap;
using namespace slidemap::experiments;

namespace {

std::string run(const std::string& cmd, int* code) {
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  std::string out;
  char buf[4096];
  while (p && fgets(buf, sizeof buf, p)) out += buf;
  const int st = p ? pclose(p) : -1;
  *code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

std::string slidemap_cmd(const std::string& args) { return std::string(SLIDEMAP_BINARY) + " " + args; }

fs::path temp_dir(const std::string& name) {
  const fs::path d = slidemap::testing::process_temp_root("experiments") / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

bool have_matplotlib() {
  int code = 0;
  run("/usr/bin/python3 -c 'import matplotlib, numpy'", &code);
  return code == 0;
}

const std::string kHandmade = std::string(SLIDEMAP_TEST_DATA) + "/experiments/handmade";

/// results.csv without the time column (wall time differs between runs; everything else must not).
std::string without_time(const fs::path& results) {
  CsvTable t = parse_csv(read_text(results), results.string());
  const std::size_t c = t.column("time_ms");
  for (auto& r : t.rows) r[c].clear();
  return format_csv(t);
}

double cell(const CsvTable& t, std::size_t row, const std::string& col) { return std::stod(t.rows[row][t.column(col)]); }

}  // namespace

// Hand-made per-pair errors (tests/data/experiments/handmade/results.csv):
//   pair       0    1    2    3 (intersection)
//   slide     10   20   30   40
//   icp      100   50   10  200
TEST(ExperimentTable, HandMadeResultsGiveTheHandComputedTable) {
  const CsvTable t = parse_csv(read_text(kHandmade + "/results.csv"), "results.csv");
  TableSpec spec;
  spec.methods = {{"slide", "Slide"}, {"icp", "ICP"}};
  spec.deltas = {{"icp", "slide", "Delta (ICP - Slide)"}};
  const Table all = make_table(collect_errors(t, "error_cm", {{"dataset", "tunnel"}}, "results.csv"), spec);
  ASSERT_EQ(all.rows.size(), 3u);
  // Slide: mean 25, sample std sqrt((225+25+25+225)/3) = sqrt(500/3).
  EXPECT_EQ(all.rows[0].stats.count, 4u);
  EXPECT_NEAR(all.rows[0].stats.mean, 25.0, 1e-12);
  EXPECT_NEAR(all.rows[0].stats.std, std::sqrt(500.0 / 3.0), 1e-12);
  EXPECT_NEAR(all.rows[0].stats.min, 10.0, 1e-12);
  EXPECT_NEAR(all.rows[0].stats.max, 40.0, 1e-12);
  EXPECT_NEAR(all.rows[0].stats.median, 25.0, 1e-12);
  // ICP: mean 90, deviations 10, -40, -80, 110: std sqrt(20200/3); median (50+100)/2.
  EXPECT_NEAR(all.rows[1].stats.mean, 90.0, 1e-12);
  EXPECT_NEAR(all.rows[1].stats.std, std::sqrt(20200.0 / 3.0), 1e-12);
  EXPECT_NEAR(all.rows[1].stats.median, 75.0, 1e-12);
  // Delta per pair: 90, 30, -20, 160: mean 65, deviations 25, -35, -85, 95: std sqrt(18100/3).
  EXPECT_NEAR(all.rows[2].stats.mean, 65.0, 1e-12);
  EXPECT_NEAR(all.rows[2].stats.std, std::sqrt(18100.0 / 3.0), 1e-12);
  EXPECT_NEAR(all.rows[2].stats.min, -20.0, 1e-12);
  EXPECT_NEAR(all.rows[2].stats.max, 160.0, 1e-12);
  EXPECT_NE(table_markdown(all).find("| Slide | 25.0 | 12.9 | 10.0 | 40.0 | 25.0 | 4 |"), std::string::npos) << table_markdown(all);

  // Without the intersection pair: slide 10, 20, 30 (mean 20, std 10); delta 90, 30, -20 (mean 100/3).
  const Table w = make_table(collect_errors(t, "error_cm", {{"dataset", "tunnel"}, {"intersection", "0"}}, "results.csv"), spec);
  EXPECT_NEAR(w.rows[0].stats.mean, 20.0, 1e-12);
  EXPECT_NEAR(w.rows[0].stats.std, 10.0, 1e-12);
  EXPECT_NEAR(w.rows[2].stats.mean, 100.0 / 3.0, 1e-12);
  EXPECT_NEAR(w.rows[2].stats.std, std::sqrt((3211.0 + 1.0 / 9.0 + 11.0 + 1.0 / 9.0 + 2844.0 + 4.0 / 9.0) / 2.0), 1e-9);
}

TEST(ExperimentTable, DeltaUsesOnlyPairsBothMethodsHave) {
  PairErrors e;
  e["a"] = {{"d/0", 5.0}, {"d/1", 7.0}};
  e["b"] = {{"d/1", 3.0}};
  TableSpec spec;
  spec.deltas = {{"a", "b", "a - b"}, {"a", "missing", "a - missing"}};
  const Table t = make_table(e, spec);
  EXPECT_EQ(t.rows[0].stats.count, 1u);
  EXPECT_DOUBLE_EQ(t.rows[0].stats.mean, 4.0);
  EXPECT_EQ(t.rows[1].stats.count, 0u);
  EXPECT_NE(table_markdown(t).find("| a - missing | – |"), std::string::npos);
}

TEST(ExperimentTable, SpearmanOfHandRankedSeries) {
  // Ranks of b: 1 2 4 3; sum d^2 = 2; rho = 1 - 6 * 2 / (4 * 15) = 0.8.
  EXPECT_NEAR(spearman({1, 2, 3, 4}, {10, 20, 40, 30}), 0.8, 1e-12);
  EXPECT_NEAR(spearman({1, 2, 3}, {3, 2, 1}), -1.0, 1e-12);
  EXPECT_EQ(spearman({1, 2}, {1, 2}), 0.0);
}

TEST(ExperimentTable, BadCsvNamesTheFileAndLine) {
  try {
    parse_csv("a,b\n1,2\n3\n", "x/results.csv");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.subject(), "x/results.csv");
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
  const CsvTable t = parse_csv("dataset,pair,method,error_cm\nd,0,slide,abc\n", "r.csv");
  EXPECT_THROW(collect_errors(t, "error_cm", {}, "r.csv"), Error);
  EXPECT_THROW(collect_errors(t, "no_such", {}, "r.csv"), Error);
  EXPECT_THROW(parse_csv("", "empty.csv"), Error);
}

// A straight main passage along x, a crossing at x = 10 and a side room whose nearest point is at
// x = 20.8; sensors every 2.5 m from x = 0. With a 1 m margin a pair (a, b) spans [2.5a - 1, 2.5b + 1]:
// (3,4) [6.5, 11] and (4,5) [9, 13.5] hold 10; (7,8) [16.5, 21] and (8,9) [19, 23.5] hold 20.8;
// (2,3) [4, 8.5] and (6,7) [14, 18.5] hold neither.
TEST(ExperimentTopology, IntersectionPairsFromTheCenterlines) {
  std::vector<sim::Centerline> lines(3);
  lines[0].branch_id = 0;
  for (int i = 0; i <= 300; ++i) lines[0].points.emplace_back(0.1 * i, 0, 0);
  lines[1].branch_id = 1;
  for (int i = -50; i <= 50; ++i) lines[1].points.emplace_back(10, 0.1 * i, 0);
  lines[2].branch_id = 2;
  for (int i = 0; i <= 30; ++i) lines[2].points.emplace_back(20.8, 1.5 + 0.1 * i, 0);
  const auto j = junction_arc_lengths(lines);
  ASSERT_EQ(j.size(), 2u);
  EXPECT_NEAR(j[0], 10.0, 1e-9);
  EXPECT_NEAR(j[1], 20.8, 1e-9);
  std::vector<Eigen::Isometry3d> poses;
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  for (int i = 0; i < 11; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(2.5 * i, 0.05 * (i % 2), 0.4);
    poses.push_back(T);
    if (i) pairs.emplace_back(i - 1, i);
  }
  const auto flags = intersection_pairs(lines, poses, pairs, 1.0);
  const std::vector<bool> expected = {false, false, false, true, true, false, false, true, true, false};
  EXPECT_EQ(flags, expected);
  // No side passages: nothing is an intersection pair.
  EXPECT_EQ(intersection_pairs({lines[0]}, poses, pairs, 1.0), std::vector<bool>(pairs.size(), false));
}

TEST(ExperimentDataset, BadFoldersAreNamed) {
  const fs::path d = temp_dir("bad_dataset");
  EXPECT_THROW(load_dataset((d / "missing").string(), {}), Error);
  fs::create_directories(d / "scans");
  try {
    load_dataset(d.string(), {});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("scans"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_centerlines("branch_id,x,y,z\n0,1,2,zz\n", "centerline.csv"), Error);
}

// `slidemap experiment merge` of the hand-made folder: the table.md carries the hand-computed rows,
// the Table IV.3 variant drops the intersection pair.
TEST(ExperimentCli, MergeOfHandMadeResultsWritesTheKnownTables) {
  const fs::path out = temp_dir("handmade_merged");
  int code = 0;
  const std::string log = run(slidemap_cmd("experiment merge " + kHandmade + " --out " + out.string() + " --no-plot"), &code);
  ASSERT_EQ(code, 0) << log;
  const std::string md = read_text(out / "table.md");
  EXPECT_NE(md.find("| Slide Image Registration | 25.0 | 12.9 | 10.0 | 40.0 | 25.0 | 4 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| Iterative Closest Point | 90.0 | 82.1 | 10.0 | 200.0 | 75.0 | 4 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| Delta (ICP - Slide Image) | 65.0 | 77.7 | -20.0 | 160.0 | 60.0 | 4 |"), std::string::npos) << md;
  EXPECT_NE(md.find("**tunnel without intersections**"), std::string::npos) << md;
  EXPECT_NE(md.find("| Slide Image Registration | 20.0 | 10.0 | 10.0 | 30.0 | 20.0 | 3 |"), std::string::npos) << md;
  EXPECT_NE(md.find("Left out as intersection pairs (from the ground-truth centerlines): 3->4"), std::string::npos) << md;
  const CsvTable tc = parse_csv(read_text(out / "table.csv"), "table.csv");
  EXPECT_EQ(tc.rows.size(), 6u);
  EXPECT_NE(log.find("make them with"), std::string::npos) << log;  // says how to make the figures

  // Without matplotlib the tables are still written, and the message says how to make the figures.
  const fs::path out2 = temp_dir("handmade_no_python");
  const std::string log2 =
      run(slidemap_cmd("experiment merge " + kHandmade + " --out " + out2.string() + " --python /nonexistent/python3"), &code);
  ASSERT_EQ(code, 0) << log2;
  EXPECT_EQ(read_text(out2 / "table.md"), md);
  EXPECT_NE(log2.find("cannot import matplotlib"), std::string::npos) << log2;
  EXPECT_NE(log2.find("scripts/plot_experiments.py " + out2.string()), std::string::npos) << log2;
  EXPECT_FALSE(fs::exists(out2 / "figures"));
}

TEST(ExperimentCli, BadInputIsAClearErrorWithExitCode) {
  const fs::path bad = temp_dir("bad_results");
  fs::copy_file(kHandmade + "/params.json", bad / "params.json");
  {
    std::ofstream o(bad / "results.csv");
    o << read_text(kHandmade + "/results.csv") << "9,tunnel,default\n";
  }
  int code = 0;
  std::string log = run(slidemap_cmd("experiment merge " + bad.string() + " --out " + (bad / "m").string() + " --no-plot"), &code);
  EXPECT_EQ(code, 1) << log;
  EXPECT_NE(log.find((bad / "results.csv").string()), std::string::npos) << log;
  EXPECT_NE(log.find("line 14"), std::string::npos) << log;
  log = run(slidemap_cmd("experiment no-such-thing"), &code);
  EXPECT_EQ(code, 2) << log;
  log = run(slidemap_cmd("experiment fusion --shard 3/2 --out " + (bad / "x").string()), &code);
  EXPECT_EQ(code, 1) << log;
  EXPECT_NE(log.find("--shard"), std::string::npos) << log;
  log = run(slidemap_cmd("experiment fusion --dataset " + (bad / "nowhere").string() + " --out " + (bad / "y").string()), &code);
  EXPECT_EQ(code, 1) << log;
  EXPECT_NE(log.find("nowhere"), std::string::npos) << log;
  log = run(slidemap_cmd("experiment ablation --sweep no.such.key --dataset tunnel --scans 2 --out " + (bad / "z").string()), &code);
  EXPECT_EQ(code, 1) << log;
  EXPECT_NE(log.find("no.such.key"), std::string::npos) << log;
}

// End to end on a tiny simulated tunnel (3 scans, one way, written once by `slidemap simulate`).
class TinyTunnel : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = temp_dir("e2e");
    int code = 0;
    const std::string log = run(slidemap_cmd("simulate tunnel --forward --scans 3 --out " + (root_ / "tunnel").string()), &code);
    ASSERT_EQ(code, 0) << log;
  }
  static std::string dataset() { return (root_ / "tunnel").string(); }
  static fs::path root_;
};
fs::path TinyTunnel::root_;

TEST_F(TinyTunnel, FusionRowsMatchTheGroundTruthAndShardsMergeToTheUnshardedRun) {
  int code = 0;
  const fs::path full = root_ / "fusion", s1 = root_ / "fusion-1", s2 = root_ / "fusion-2", merged = root_ / "fusion-merged";
  std::string log = run(slidemap_cmd("experiment fusion --dataset " + dataset() + " --out " + full.string()), &code);
  ASSERT_EQ(code, 0) << log;
  for (const auto& [k, dir] : {std::pair{1, s1}, std::pair{2, s2}}) {
    log = run(slidemap_cmd("experiment fusion --dataset " + dataset() + " --shard " + std::to_string(k) + "/2 --quiet --out " + dir.string()), &code);
    ASSERT_EQ(code, 0) << log;
    EXPECT_FALSE(fs::exists(dir / "table.md"));  // a shard writes rows, merge writes the tables
  }
  log = run(slidemap_cmd("experiment merge " + s1.string() + " " + s2.string() + " --out " + merged.string()), &code);
  ASSERT_EQ(code, 0) << log;
  EXPECT_EQ(without_time(merged / "results.csv"), without_time(full / "results.csv"));
  EXPECT_EQ(read_text(merged / "table.md"), read_text(full / "table.md"));

  // params.json echoes every value, the seed and the version.
  const auto params = nlohmann::json::parse(read_text(full / "params.json"));
  EXPECT_EQ(params["experiment"], "fusion");
  EXPECT_TRUE(params.contains("slidemap_version"));
  EXPECT_TRUE(params.contains("seed"));
  EXPECT_TRUE(params["registration"]["slide"]["images"].contains("box_spacing_m"));
  EXPECT_EQ(params["jobs_total"], 4);  // 2 pairs x (icp, slide+fusion)

  // Each row's error is the thesis's mean point error of its transform against the true poses.
  const Dataset d = load_dataset(dataset(), {});
  const CsvTable t = parse_csv(read_text(full / "results.csv"), "results.csv");
  ASSERT_EQ(t.rows.size(), 6u);  // per pair: icp, slide, fusion
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    const std::size_t b = std::stoul(t.rows[r][t.column("base")]), n = std::stoul(t.rows[r][t.column("new")]);
    std::istringstream in(t.rows[r][t.column("T_base_new")]);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int i = 0; i < 12; ++i) in >> T.matrix()(i / 4, i % 4);
    const double truth = 100.0 * mean_point_error(T, d.T_world_scan[b].inverse() * d.T_world_scan[n], d.scans[n]);
    EXPECT_NEAR(cell(t, r, "error_cm"), truth, 1e-3) << r;
    if (t.rows[r][t.column("method")] == "fusion") {
      EXPECT_LT(cell(t, r, "error_cm"), 10.0) << "fusion on a plain tunnel pair";
    }
  }
  // The figures when matplotlib is present.
  if (have_matplotlib()) {
    EXPECT_TRUE(fs::exists(full / "figures" / "errors_tunnel.png")) << log;
    EXPECT_TRUE(fs::exists(merged / "figures" / "overlay_improved_tunnel.png"));
  } else {
    GTEST_LOG_(INFO) << "matplotlib missing for /usr/bin/python3: figures not checked";
  }
}

TEST_F(TinyTunnel, SlideVsIcpResumesFromRowsAndMakesItsTables) {
  int code = 0;
  const fs::path out = root_ / "svi";
  std::string log = run(slidemap_cmd("experiment slide-vs-icp --dataset " + dataset() + " --pairs 1 --out " + out.string()), &code);
  ASSERT_EQ(code, 0) << log;
  const CsvTable t = parse_csv(read_text(out / "results.csv"), "results.csv");
  EXPECT_EQ(t.rows.size(), 3u);  // one pair: icp, slide, fusion
  EXPECT_NE(read_text(out / "table.md").find("Delta (ICP - Slide Image)"), std::string::npos);
  // Resume: nothing left to run, identical rows.
  const std::string before = without_time(out / "results.csv");
  log = run(slidemap_cmd("experiment slide-vs-icp --dataset " + dataset() + " --pairs 1 --resume --no-plot --out " + out.string()), &code);
  ASSERT_EQ(code, 0) << log;
  EXPECT_NE(log.find("0 jobs run, 2 resumed"), std::string::npos) << log;
  EXPECT_EQ(without_time(out / "results.csv"), before);
  if (have_matplotlib()) {
    EXPECT_TRUE(fs::exists(out / "figures" / "overlay_example_tunnel.png"));
  }
}

TEST_F(TinyTunnel, AxisStudyRunsEveryDetectorAndMeasuresItsAxisError) {
  int code = 0;
  const fs::path out = root_ / "axis";
  const std::string log = run(slidemap_cmd("experiment axis-study --dataset " + dataset() + " --pairs 1 --out " + out.string()), &code);
  ASSERT_EQ(code, 0) << log;
  const CsvTable t = parse_csv(read_text(out / "results.csv"), "results.csv");
  std::set<std::string> detectors;
  for (const auto& r : t.rows) detectors.insert(r[t.column("variant")]);
  EXPECT_EQ(detectors.size(), std::size(kAxisMethods));
  for (AxisMethod m : kAxisMethods) EXPECT_TRUE(detectors.count(method_name(m))) << method_name(m);
  // The default detector's axis lies within a few cm of the true (hull-middle) centerline.
  bool checked = false;
  for (std::size_t r = 0; r < t.rows.size(); ++r)
    if (t.rows[r][t.column("variant")] == "slices" && !t.rows[r][t.column("axis_error_base_cm")].empty()) {
      EXPECT_LT(cell(t, r, "axis_error_base_cm"), 15.0);
      checked = true;
    }
  EXPECT_TRUE(checked);
  EXPECT_NE(read_text(out / "table.md").find("slices axis error"), std::string::npos);
  if (have_matplotlib()) {
    EXPECT_TRUE(fs::exists(out / "figures" / "axis_study.png"));
  }
}

TEST_F(TinyTunnel, AblationSweepsOneKeyWithTheDefaultOnce) {
  int code = 0;
  const fs::path out = root_ / "ablation";
  const std::string log =
      run(slidemap_cmd("experiment ablation --dataset " + dataset() + " --pairs 1 --sweep slide.compare.compression --out " + out.string()), &code);
  ASSERT_EQ(code, 0) << log;
  const auto params = nlohmann::json::parse(read_text(out / "params.json"));
  ASSERT_EQ(params["sweeps"].size(), 1u);
  EXPECT_EQ(params["sweeps"][0]["default"], "10");
  EXPECT_EQ(params["jobs_total"], 3);  // default, m = 1, m = 40
  const std::string md = read_text(out / "table.md");
  EXPECT_NE(md.find("| 10 (default) fusion |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 1 fusion |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 40 slide |"), std::string::npos) << md;
  if (have_matplotlib()) {
    EXPECT_TRUE(fs::exists(out / "figures" / "ablation_slide_compare_compression.png"));
    EXPECT_TRUE(fs::exists(out / "figures" / "ablation_all.png"));
  }
}

TEST_F(TinyTunnel, FiguresWritesTheMethodFigureData) {
  int code = 0;
  const fs::path out = root_ / "figures";
  const std::string log = run(slidemap_cmd("experiment figures --dataset " + dataset() + " --out " + out.string()), &code);
  ASSERT_EQ(code, 0) << log;
  for (const char* f : {"fig_points_tunnel.csv", "fig_axes_tunnel.csv", "fig_boxes_tunnel.csv", "fig_slide_image_tunnel.csv",
                        "fig_d_curve_tunnel.csv", "fig_theta_tunnel.csv"})
    EXPECT_TRUE(fs::exists(out / "data" / f)) << f;
  // The raw slide image is normalised to unit sum (SlideImageConfig::normalize).
  const CsvTable img = parse_csv(read_text(out / "data" / "fig_slide_image_tunnel.csv"), "img");
  double sum = 0;
  for (std::size_t r = 0; r < img.rows.size(); ++r)
    if (img.rows[r][0] == "raw") sum += cell(img, r, "value");
  EXPECT_NEAR(sum, 1.0, 1e-3);
  if (have_matplotlib()) {
    for (const char* f : {"fig_projections_tunnel.png", "fig_boxes_tunnel.png", "fig_slide_images_tunnel.png", "fig_d_curve_tunnel.png"})
      EXPECT_TRUE(fs::exists(out / "figures" / f)) << f;
  } else {
    GTEST_LOG_(INFO) << "matplotlib missing for /usr/bin/python3: figures not checked";
  }
}
