// SPDX-License-Identifier: GPL-3.0-or-later
// map (mapping/mapper.hpp): a whole scan sequence, from clouds in memory, files, a folder or a list
// file, with the merged map cloud (mapping/map_render.hpp). MapResult, EdgeRecord and the structs they
// hold are bound field by field from the header (gen_config_bindings.py).
#include "mapping/mapper.hpp"

#include <filesystem>
#include <variant>

#include "common.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/scan_listing.hpp"
#include "mapping/map_render.hpp"

namespace slidemap::python {

namespace {

/// Scan i: a cloud held by Python (copied when loaded) or a file read when needed.
using ScanSource = std::variant<const PointCloud*, std::string>;

PointCloud load_scan(const ScanSource& s) {
  if (const auto* c = std::get_if<const PointCloud*>(&s)) return **c;
  return io::read_cloud(std::get<std::string>(s)).cloud;
}

}  // namespace

void bind_mapping(py::module_& m) {
  m.def(
      "_map",
      [](const py::object& scans, const MapConfig& config, double map_voxel_m, const py::object& progress) {
        std::vector<ScanSource> sources;
        std::vector<std::string> files;
        py::list keep;  // the clouds converted from arrays, alive for the call
        if (py::isinstance<py::str>(scans)) {
          const std::string path = scans.cast<std::string>();
          if (std::filesystem::is_directory(path)) {
            files = io::list_scan_folder(path).scans;
            if (files.empty()) throw Error(path, "no scan files in this folder (docs/formats.md says which files are scans)");
          } else if (io::is_scan_list_path(path)) {
            files = io::read_scan_list(path);
          } else {
            throw Error(path, "expected a folder of scans or a list file (.lst, .list)");
          }
          for (const auto& f : files) sources.emplace_back(f);
        } else {
          std::size_t i = 0;
          for (const py::handle item : scans) {
            if (py::isinstance<py::str>(item)) {
              files.push_back(item.cast<std::string>());
              sources.emplace_back(files.back());
            } else {
              py::object held;
              const std::string what = "scans[" + std::to_string(i) + "]";
              const PointCloud& c = cloud_arg(item, held, what.c_str());
              keep.append(held);
              sources.emplace_back(&c);
            }
            ++i;
          }
        }
        if (!(map_voxel_m > 0)) throw Error("map_voxel_m", "must be positive");
        const auto load = [&sources](std::size_t i) { return load_scan(sources.at(i)); };
        MapCallbacks callbacks;
        if (!progress.is_none())
          callbacks.progress = [&progress](const MapProgress& p) {
            py::gil_scoped_acquire acquire;
            progress(p.stage, p.done, p.total);
          };
        MapResult result;
        io::MapCloud map;
        {
          py::gil_scoped_release release;
          result = build_map(sources.size(), load, config, {}, callbacks);
          map = merge_scans(sources.size(), load, result.T_world, map_voxel_m);
        }
        py::array_t<std::uint32_t> scan_of(static_cast<py::ssize_t>(map.scan.size()), map.scan.data());
        py::array_t<std::uint8_t> colour({static_cast<py::ssize_t>(map.colour.size()), py::ssize_t{3}});
        auto c = colour.mutable_unchecked<2>();
        for (std::size_t i = 0; i < map.colour.size(); ++i)
          for (int k = 0; k < 3; ++k) c(static_cast<py::ssize_t>(i), k) = map.colour[i][static_cast<std::size_t>(k)];
        return py::make_tuple(py::cast(std::move(result)), wrap_cloud(std::move(map.cloud)), scan_of, colour, files);
      },
      py::arg("scans"), py::arg("config"), py::arg("map_voxel_m"), py::arg("progress") = py::none());
}

}  // namespace slidemap::python
