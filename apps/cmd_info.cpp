// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap info FILE... [--json]`: what each file holds, as the readers see it.
#include <iomanip>
#include <memory>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "apps/command.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/utf8.hpp"

namespace slidemap::app {

namespace {

nlohmann::ordered_json describe_json(const std::string& path, const io::LoadedCloud& c) {
  const BoundingBox box = bounding_box(c.cloud);
  nlohmann::ordered_json j;
  j["path"] = io::valid_utf8(path);
  j["format"] = io::format_name(c.info.format);
  j["encoding"] = c.info.encoding;
  j["points"] = c.cloud.size();
  j["declared_points"] = c.info.declared_points;
  auto fields = nlohmann::ordered_json::array();  // names come from the file's bytes: made valid UTF-8
  for (const auto& f : c.info.fields) fields.push_back(io::valid_utf8(f));
  j["fields"] = fields;
  j["has_intensity"] = c.cloud.has_intensity();
  j["dropped_nonfinite"] = c.info.dropped_nonfinite;
  j["organized"] = c.info.organized() ? nlohmann::ordered_json{{"width", c.info.width}, {"height", c.info.height}} : nlohmann::ordered_json(nullptr);
  j["bbox"] = {{"min", {box.min.x(), box.min.y(), box.min.z()}}, {"max", {box.max.x(), box.max.y(), box.max.z()}}};
  return j;
}

std::string describe_text(const std::string& path, const io::LoadedCloud& c) {
  const BoundingBox box = bounding_box(c.cloud);
  std::ostringstream s;
  s << std::setprecision(6) << path << "\n"
    << "  format:    " << io::format_name(c.info.format) << " (" << c.info.encoding << ")\n"
    << "  points:    " << c.cloud.size();
  if (c.info.declared_points != c.cloud.size()) s << " (declared " << c.info.declared_points << ")";
  s << "\n  fields:   ";
  for (const auto& f : c.info.fields) s << " " << f;
  s << "\n  dropped:   " << c.info.dropped_nonfinite << " NaN/inf points\n";
  if (c.info.organized()) s << "  organized: " << c.info.width << " x " << c.info.height << "\n";
  s << "  bbox min:  " << box.min.x() << " " << box.min.y() << " " << box.min.z() << "\n"
    << "  bbox max:  " << box.max.x() << " " << box.max.y() << " " << box.max.z() << "\n";
  return s.str();
}

}  // namespace

Command add_info_command(CLI::App& root) {
  struct Options {
    std::vector<std::string> files;
    bool json = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* app = root.add_subcommand("info", "Describe point cloud files: format, points, fields, bounds, dropped NaN/inf");
  app->add_option("FILE", opt->files, "Point cloud files (.pcd .ply .xyz .txt .csv .pts .3d .las .ptx)")->required();
  app->add_flag("--json", opt->json, "Print a JSON array, one object per file");
  return {app, [opt] {
            // Read everything before printing, so a bad file yields an error and no partial JSON.
            std::vector<io::LoadedCloud> clouds;
            for (const auto& f : opt->files) clouds.push_back(io::read_cloud(f));
            if (opt->json) {
              nlohmann::ordered_json out = nlohmann::ordered_json::array();
              for (std::size_t i = 0; i < clouds.size(); ++i) out.push_back(describe_json(opt->files[i], clouds[i]));
              std::cout << out.dump(2) << "\n";
            } else {
              for (std::size_t i = 0; i < clouds.size(); ++i) std::cout << describe_text(opt->files[i], clouds[i]);
            }
            return kExitOk;
          }};
}

}  // namespace slidemap::app
