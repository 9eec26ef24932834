// SPDX-License-Identifier: GPL-3.0-or-later
// slidemap-bench-pose-graph: times optimize_pose_graph on the synthetic graph of
// mapping/synthetic_graph.hpp (by default the 10,000 poses, ~31,000 edges, 5% wrong) and
// checks the answer against the truth. Prints the parameters, one JSON line per run and a Markdown
// table (docs/mapping.md, "Pose graph at scale"): wall and CPU time are the medians over --repeats.
//   slidemap-bench-pose-graph [--nodes N] [--loops L] [--wrong F] [--loss cauchy|huber|none]
//                             [--no-graduated] [--sparse auto|eigen|suitesparse|cxsparse] [--threads T]
//                             [--repeats R] [--json FILE]
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <thread>

#include "geometry/transform.hpp"
#include "mapping/pose_graph.hpp"
#include "mapping/synthetic_graph.hpp"

using namespace slidemap;

int main(int argc, char** argv) {
  CLI::App app("Times the pose graph solver on a synthetic graph with ground truth and wrong edges");
  SyntheticGraphConfig graph;
  PoseGraphConfig solver;
  std::string loss = "cauchy", json_path;
  bool no_graduated = false;
  int repeats = 3;
  app.add_option("--nodes", graph.nodes, "Poses")->capture_default_str();
  app.add_option("--last", graph.last_k, "Sequential edges per pose (to the last K)")->capture_default_str();
  app.add_option("--loops", graph.loop_edges, "Loop closure edges")->capture_default_str();
  app.add_option("--wrong", graph.wrong_fraction, "Share of edges replaced by wrong transforms")->capture_default_str();
  app.add_option("--seed", graph.seed, "Random seed")->capture_default_str();
  app.add_option("--loss", loss, "Robust loss")->check(CLI::IsMember({"cauchy", "huber", "none"}))->capture_default_str();
  app.add_option("--scale", solver.loss_scale, "Loss scale (sigmas)")->capture_default_str();
  app.add_flag("--no-graduated", no_graduated, "Cauchy at its scale from the start (no graduated stages)");
  std::string sparse = "auto";
  app.add_option("--sparse", sparse, "Sparse Cholesky library")
      ->check(CLI::IsMember({"auto", "eigen", "suitesparse", "cxsparse"}))
      ->capture_default_str();
  app.add_option("--threads", solver.threads, "Solver threads (0 = the hardware's)")->capture_default_str();
  app.add_option("--repeats", repeats, "Timed solves (the median is reported)")->check(CLI::Range(1, 100))->capture_default_str();
  app.add_option("--json", json_path, "Also append the JSON lines to this file");
  CLI11_PARSE(app, argc, argv);
  solver.loss = loss == "cauchy" ? RobustLoss::Cauchy : loss == "huber" ? RobustLoss::Huber : RobustLoss::None;
  solver.graduated = !no_graduated;
  solver.sparse_library = sparse == "eigen"         ? SparseLibrary::EigenSparse
                          : sparse == "suitesparse" ? SparseLibrary::SuiteSparse
                          : sparse == "cxsparse"    ? SparseLibrary::CxSparse
                                                    : SparseLibrary::Auto;

  const auto tg = std::chrono::steady_clock::now();
  const SyntheticGraph g = make_synthetic_pose_graph(graph);
  const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - tg).count();
  std::cout << "# slidemap-bench-pose-graph: nodes " << graph.nodes << ", last " << graph.last_k << ", loops " << graph.loop_edges
            << ", wrong " << graph.wrong_fraction << ", seed " << graph.seed << ", loss " << loss << " scale " << solver.loss_scale
            << (solver.graduated ? " graduated from " + std::to_string(int(solver.graduated_start_scale)) + " / " +
                                       std::to_string(int(solver.graduated_step)) + " a step"
                                 : std::string(" not graduated"))
            << ", sparse " << sparse
            << ", threads " << solver.threads << " (hardware " << std::thread::hardware_concurrency() << "), repeats " << repeats
            << "\n# graph: " << g.edges.size() << " edges (" << g.sequential_edges << " sequential, " << g.loop_edges << " loops, "
            << g.wrong_edges << " wrong), built in " << std::fixed << std::setprecision(3) << build_s << " s\n";

  std::vector<double> times, cpu_times;
  PoseGraphResult r;
  std::ofstream json_out;
  if (!json_path.empty()) json_out.open(json_path, std::ios::app);
  for (int k = 0; k < repeats; ++k) {
    const std::clock_t c0 = std::clock();  // CPU time of every thread: the machine is shared
    r = optimize_pose_graph(g.T_world_initial, g.edges, solver);
    const double cpu_s = double(std::clock() - c0) / CLOCKS_PER_SEC;
    times.push_back(r.seconds);
    cpu_times.push_back(cpu_s);
    double worst_m = 0, sum2 = 0, worst_deg = 0, wrong_w = 0;
    for (std::size_t i = 0; i < r.T_world.size(); ++i) {
      const double d = (r.T_world[i].translation() - g.T_world_true[i].translation()).norm();
      worst_m = std::max(worst_m, d);
      sum2 += d * d;
      worst_deg = std::max(worst_deg, rotation_angle(g.T_world_true[i].linear().transpose() * r.T_world[i].linear()) * 180 / M_PI);
    }
    for (std::size_t e = 0; e < g.edges.size(); ++e)
      if (g.wrong[e]) wrong_w = std::max(wrong_w, r.edge_weights[e]);
    const nlohmann::ordered_json line = {
        {"nodes", graph.nodes}, {"edges", g.edges.size()}, {"wrong_edges", g.wrong_edges}, {"loss", loss},
        {"graduated", solver.graduated}, {"threads", solver.threads}, {"linear_solver", r.linear_solver},
        {"seconds", r.seconds}, {"cpu_seconds", cpu_s}, {"solves", r.solves}, {"iterations", r.iterations}, {"converged", r.converged},
        {"rmse_m", std::sqrt(sum2 / double(r.T_world.size()))}, {"max_error_m", worst_m}, {"max_error_deg", worst_deg},
        {"max_wrong_edge_weight", wrong_w}, {"message", r.message}};
    std::cout << line.dump() << "\n";
    if (json_out) json_out << line.dump() << "\n";
  }
  std::sort(times.begin(), times.end());
  std::sort(cpu_times.begin(), cpu_times.end());
  std::cout << "\n| poses | edges | wrong | loss | linear solver | solves | iterations | wall (s) | CPU (s) | max error (m) |\n"
            << "|---|---|---|---|---|---|---|---|---|---|\n";
  double worst_m = 0;
  for (std::size_t i = 0; i < r.T_world.size(); ++i)
    worst_m = std::max(worst_m, (r.T_world[i].translation() - g.T_world_true[i].translation()).norm());
  std::cout << "| " << graph.nodes << " | " << g.edges.size() << " | " << g.wrong_edges << " | " << loss
            << (solver.graduated && solver.loss == RobustLoss::Cauchy ? " (graduated)" : "") << " | " << r.linear_solver << " | " << r.solves << " | "
            << r.iterations << " | " << std::setprecision(2) << times[times.size() / 2] << " | " << cpu_times[cpu_times.size() / 2] << " | "
            << std::setprecision(3) << worst_m
            << " |\n";
  return 0;
}
