// Shared pieces of the pelt-cli subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <nlohmann/json.hpp>
#include <cstdint>
#include <string>
#include <vector>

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

// An output a command will write, with the option that named it (for messages).
struct Output {
    std::string path;
    const char* option;
};

// Refuses (UsageError, exit 2), before any work, an output that is the same file as an input
// (device and inode: through symbolic and hard links alike) or as another output, and an output
// whose folder is missing or not writable. Empty paths are skipped.
void check_outputs(const std::vector<std::string>& inputs, const std::vector<Output>& outputs);

// A seed given on the command line, read as the document reads one: a whole decimal number from 0
// to 2^64 - 1, nothing else (no sign, exponent or clamping). Throws UsageError naming `option`.
std::uint64_t parse_seed(const std::string& text, const char* option);

}  // namespace pelt::cli
