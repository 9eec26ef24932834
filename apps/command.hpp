// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The `slidemap` command line: each subcommand lives in its own cmd_<name>.cpp and registers itself
/// with `add_<name>_command`, returning the function that runs it after parsing.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace slidemap::app {

struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;  ///< returns the exit code; throws slidemap::Error on bad input
};

/// Exit codes: 0 success, 1 bad input or failed run, 2 usage error.
constexpr int kExitOk = 0;
constexpr int kExitBadInput = 1;
constexpr int kExitUsage = 2;
/// A registration the data do not decide: the answer and its alternatives are printed (status "ambiguous").
constexpr int kExitAmbiguous = 3;

Command add_info_command(CLI::App& root);
Command add_convert_command(CLI::App& root);
Command add_simulate_command(CLI::App& root);
Command add_register_command(CLI::App& root);
Command add_axis_command(CLI::App& root);
Command add_map_command(CLI::App& root);
Command add_eval_command(CLI::App& root);
Command add_demo_command(CLI::App& root);
Command add_experiment_command(CLI::App& root);

}  // namespace slidemap::app
