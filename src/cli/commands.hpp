// pelt-cli subcommands: each registers itself on the app and returns its runner.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace pelt::cli {

using Runner = std::function<int()>;

Runner add_depth_command(CLI::App& app);
Runner add_groom_command(CLI::App& app);
Runner add_render_command(CLI::App& app);

}  // namespace pelt::cli
