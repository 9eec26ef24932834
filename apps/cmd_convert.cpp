// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap convert IN OUT [--voxel SIZE] [--ascii|--compressed|--big-endian]`.
#include <iostream>
#include <map>
#include <memory>
#include <optional>

#include "apps/command.hpp"
#include "apps/option_checks.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/voxel_grid.hpp"

namespace slidemap::app {

Command add_convert_command(CLI::App& root) {
  struct Options {
    std::string in, out;
    std::optional<double> voxel;
    VoxelMode mode = VoxelGridConfig{}.mode;
    bool ascii = false, compressed = false, big_endian = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* app = root.add_subcommand("convert", "Convert a point cloud to PCD, PLY or LAS (by OUT's extension), optionally voxel-downsampled");
  app->add_option("IN", opt->in, "Input file (.pcd .ply .xyz .txt .csv .pts .3d .las .ptx)")->required();
  app->add_option("OUT", opt->out, "Output file (.pcd, .ply or .las); written atomically")->required();
  app->add_option("--voxel", opt->voxel, "Voxel grid downsampling with this voxel size (m)")->check(cell_length_m());
  const std::map<std::string, VoxelMode> modes{{"center", VoxelMode::Center}, {"centroid", VoxelMode::Centroid}, {"first", VoxelMode::First}};
  app->add_option("--voxel-mode", opt->mode, "Point kept per voxel: center, centroid or first")
      ->transform(CLI::CheckedTransformer(modes, CLI::ignore_case))
      ->default_str("center");
  auto* a = app->add_flag("--ascii", opt->ascii, "Write ascii (PCD or PLY)");
  auto* c = app->add_flag("--compressed", opt->compressed, "Write PCD binary_compressed (LZF)");
  auto* b = app->add_flag("--big-endian", opt->big_endian, "Write PLY binary_big_endian");
  a->excludes(c)->excludes(b);
  c->excludes(b);
  return {app, [opt] {
            const io::CloudFormat out_format = io::format_from_path(opt->out);
            if (opt->compressed && out_format != io::CloudFormat::Pcd) throw Error(opt->out, "--compressed applies to .pcd output only");
            if (opt->big_endian && out_format != io::CloudFormat::Ply) throw Error(opt->out, "--big-endian applies to .ply output only");
            io::LoadedCloud in = io::read_cloud(opt->in);
            PointCloud cloud = std::move(in.cloud);
            const std::size_t n_in = cloud.size();
            if (opt->voxel) cloud = voxel_downsample(cloud, VoxelGridConfig{*opt->voxel, opt->mode});
            io::WriteOptions w;
            if (opt->ascii) w.pcd_encoding = io::PcdEncoding::Ascii, w.ply_encoding = io::PlyEncoding::Ascii;
            if (opt->compressed) w.pcd_encoding = io::PcdEncoding::BinaryCompressed;
            if (opt->big_endian) w.ply_encoding = io::PlyEncoding::BinaryBigEndian;
            io::write_cloud(opt->out, cloud, w);
            std::cerr << "slidemap convert: " << opt->in << " (" << n_in << " points";
            if (in.info.dropped_nonfinite) std::cerr << ", " << in.info.dropped_nonfinite << " NaN/inf dropped";
            std::cerr << ") -> " << opt->out << " (" << cloud.size() << " points)\n";
            return kExitOk;
          }};
}

}  // namespace slidemap::app
