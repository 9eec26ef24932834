// SPDX-License-Identifier: GPL-3.0-or-later
// simulate (simulation/sequence.hpp): a world, a robot's scan sequence through it and the true poses,
// in memory.
#include "simulation/sequence.hpp"

#include <optional>

#include "common.hpp"
#include "geometry/error.hpp"
#include "simulation/hall_world.hpp"
#include "simulation/mine_world.hpp"
#include "simulation/survey_world.hpp"
#include "simulation/tunnel_world.hpp"

namespace slidemap::python {

void bind_simulation(py::module_& m) {
  m.def(
      "_simulate",
      [](const std::string& name, const sim::SequenceConfig& config, const py::object& world_config,
         const py::object& survey_map) {
        sim::World world;
        std::optional<sim::SurveyWorld> survey;
        std::vector<sim::SequenceScan> scans;
        sim::SequenceResult result;
        auto collect = [&](sim::SequenceScan&& s) { scans.push_back(std::move(s)); };
        if (name == "tunnel") {
          const auto c = world_config.cast<sim::TunnelConfig>();
          py::gil_scoped_release release;
          world = sim::make_tunnel_world(c);
        } else if (name == "hall") {
          const auto c = world_config.cast<sim::HallConfig>();
          py::gil_scoped_release release;
          world = sim::make_hall_world(c);
        } else if (name == "mine") {
          const auto c = world_config.cast<sim::MineConfig>();
          py::gil_scoped_release release;
          world = sim::make_mine_world(c);
        } else if (name == "survey") {
          if (survey_map.is_none()) throw Error("survey", "needs survey=CLOUD (a point cloud map, or its path)");
          py::object keep;
          const PointCloud& map = cloud_arg(survey_map, keep, "survey");
          const auto c = world_config.cast<sim::SurveyConfig>();
          py::gil_scoped_release release;
          survey.emplace(map, c);
        } else {
          throw Error("world", "unknown world '" + name + "' (tunnel, hall, mine, survey)");
        }
        {
          py::gil_scoped_release release;
          result = survey ? sim::simulate_survey_sequence(*survey, config, collect)
                          : sim::simulate_sequence(world, config, collect);
        }
        const sim::World& w = survey ? survey->world() : world;
        py::dict out;
        out["world"] = name;
        py::list clouds, stats;
        std::vector<Eigen::Isometry3d> poses;
        for (auto& s : scans) {
          poses.push_back(s.T_world_sensor);
          py::dict st;
          st["rays"] = s.stats.rays;
          st["returns"] = s.stats.returns;
          st["no_hit"] = s.stats.no_hit;
          st["dropouts"] = s.stats.dropouts;
          st["slipped_passes"] = s.stats.slipped_passes;
          st["max_slip_deg"] = s.stats.max_slip_deg;
          st["seconds"] = s.seconds;
          stats.append(st);
          clouds.append(wrap_cloud(std::move(s.cloud)));
        }
        out["scans"] = clouds;
        out["poses"] = matrices4(poses);
        out["scan_stats"] = stats;
        py::list lines;
        for (const auto& c : w.centerlines) {
          py::dict l;
          l["branch_id"] = c.branch_id;
          l["points"] = rows3(c.points);
          lines.append(l);
        }
        out["centerlines"] = lines;
        out["drive_path"] = rows3(w.drive_path);
        out["length_m"] = w.length_m;
        out["total_rays"] = result.total_rays;
        out["total_points"] = result.total_points;
        out["seconds"] = result.seconds;
        return out;
      },
      py::arg("world"), py::arg("config"), py::arg("world_config"), py::arg("survey") = py::none());
}

}  // namespace slidemap::python
