// Shared pieces of the pelt-cli subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

namespace pelt::cli {

// Options every processing subcommand takes.
struct CommonOptions {
    int threads = 0;            // 0: all cores
    bool json = false;
    double max_megapixels = 100.0;
};

void add_common_options(CLI::App& cmd, CommonOptions& options);

// Runs a subcommand body, turning pelt errors into a message on stderr and the documented exit
// code: 0 success, 1 processing failure, 2 usage error, 3 bad input file.
int run_guarded(const std::function<int()>& body);

// Prints a JSON object on stdout (one line).
void print_json(const nlohmann::json& j);

double now_seconds();

// Throws UsageError unless `path` ends in `ext` (".exr"; case-insensitive), naming `flag`.
void require_extension(const std::string& path, const std::string& ext, const char* flag);
// The lower-case extension of `path`, with its dot.
std::string extension_of(const std::string& path);

}  // namespace pelt::cli
