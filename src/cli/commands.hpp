// pelt-cli subcommands: each registers itself on the app and returns its runner.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace pelt::cli {

using Runner = std::function<int()>;

Runner add_depth_command(CLI::App& app);
Runner add_groom_command(CLI::App& app);
Runner add_render_command(CLI::App& app);
Runner add_prepare_command(CLI::App& app);
Runner add_new_command(CLI::App& app);
Runner add_info_command(CLI::App& app);
Runner add_validate_command(CLI::App& app);
Runner add_pack_command(CLI::App& app);
Runner add_unpack_command(CLI::App& app);
Runner add_compare_command(CLI::App& app);
Runner add_evaluate_command(CLI::App& app);
Runner add_outputs_command(CLI::App& app);
Runner add_orientation_command(CLI::App& app);

}  // namespace pelt::cli
