// SPDX-License-Identifier: GPL-3.0-or-later
// The `slidemap` command: parses the command line, runs one subcommand, and turns every error into
// `slidemap: error: <subject>: <reason>` with exit code 1 (bad input) or 2 (usage).
#include <exception>
#include <iostream>
#include <new>

#include "apps/command.hpp"
#include "apps/option_checks.hpp"
#include "geometry/error.hpp"
#include "slidemap_version.hpp"

#ifdef __GLIBC__
#include <malloc.h>
#endif

int main(int argc, char** argv) {
#ifdef __GLIBC__
  // Large buffers (point arrays, sort keys, search trees) come from the heap and are reused, instead of
  // glibc's default of a fresh mmap per buffer over 128 KiB: on this project's VMs every such buffer
  // paid its page faults again (a 150k-point voxel grid: 16 -> 3.5 ms; see docs/benchmarks.md).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
#endif
  using namespace slidemap::app;
  CLI::App root{"slidemap: map tunnels from 3D laser scans by slide image registration"};
  root.set_version_flag("--version", std::string("slidemap ") + SLIDEMAP_VERSION);
  root.require_subcommand(1);
  root.footer("Run `slidemap SUBCOMMAND --help` for the options of each subcommand.");

  std::vector<Command> commands;
  commands.push_back(add_info_command(root));
  commands.push_back(add_convert_command(root));
#ifdef SLIDEMAP_HAVE_SIMULATION
  commands.push_back(add_simulate_command(root));
#endif
#ifdef SLIDEMAP_HAVE_AXIS
  commands.push_back(add_axis_command(root));
#endif
#ifdef SLIDEMAP_HAVE_REGISTRATION
  commands.push_back(add_register_command(root));
#endif
#ifdef SLIDEMAP_HAVE_MAPPING
  commands.push_back(add_map_command(root));
  commands.push_back(add_eval_command(root));
#endif
#ifdef SLIDEMAP_HAVE_DEMO
  commands.push_back(add_demo_command(root));
#endif
#ifdef SLIDEMAP_HAVE_EXPERIMENTS
  commands.push_back(add_experiment_command(root));
#endif

  try {
    root.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return root.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return root.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return root.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "slidemap: error: " << e.what() << "\n"
              << "Run `slidemap --help` for usage.\n";
    return kExitUsage;
  }

  try {
    for (const auto& c : commands)
      if (c.app->parsed()) return c.run();
  } catch (const UsageError& e) {  // a value out of range, found after parsing
    std::cerr << "slidemap: error: " << e.what() << "\n";
    return kExitUsage;
  } catch (const slidemap::Error& e) {
    std::cerr << "slidemap: error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::bad_alloc&) {
    std::cerr << "slidemap: error: out of memory\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "slidemap: error: " << e.what() << "\n";
    return kExitBadInput;
  }
  return kExitUsage;
}
