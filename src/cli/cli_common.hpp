// Shared pieces of the pelt-cli subcommands.
#pragma once

#include <CLI/CLI.hpp>
#include <chrono>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <cstdint>
#include <string>
#include <vector>

#include "pelt/image.hpp"
#include "pelt/parallel.hpp"

namespace pelt::cli {

// Options every processing subcommand takes.
struct CommonOptions {
    int threads = 0;            // 0: all cores
    bool json = false;
    double max_megapixels = 100.0;
};

void add_common_options(CLI::App& cmd, CommonOptions& options);

// The check of every number option: a finite number in [lo, hi]. (CLI::Range lets "nan" through,
// since every comparison with NaN is false, and with it --max-megapixels nan switched its guard
// off.) Whole-number options pass it too; their own conversion refuses a fraction.
CLI::Validator finite_range(double lo, double hi);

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
// whose folder is missing or not writable, and a name that holds anything but a regular file (a
// device, FIFO, socket, folder or symbolic link: pelt/atomic_file.hpp's output policy). Empty
// paths are skipped.
void check_outputs(const std::vector<std::string>& inputs, const std::vector<Output>& outputs);

// Throws UsageError unless `path` ends in one of `exts` (".png"), naming `option` and what it writes.
void require_extension(const std::string& path, const std::vector<std::string>& exts, const char* option, const char* what);

// The tag of a set of outputs made from `image` (pelt/atomic_file.hpp: output_set_tag of its
// pixels), which every image output of the set carries as "pelt:output_set".
std::string image_set_tag(const Image& image);

// A seed given on the command line, read as the document reads one: a whole decimal number from 0
// to 2^64 - 1, nothing else (no sign, exponent or clamping). Throws UsageError naming `option`.
std::uint64_t parse_seed(const std::string& text, const char* option);

// Long work on the command line (depth, groom, pictures, render): with `progress`, a line on
// stderr with the stage, a bar and the time left in it, redrawn at most ten times a second; and
// while it lives, Ctrl-C asks the work to stop through control() (checked between rows and
// chunks), so the command throws CancelledError, writes nothing and exits 1 (run_guarded says
// "<command> cancelled; nothing written"). One at a time.
class LongTask {
public:
    LongTask(const char* command, bool progress);
    ~LongTask();
    LongTask(const LongTask&) = delete;
    LongTask& operator=(const LongTask&) = delete;
    // The control to pass to the work (its progress goes to the current stage).
    TaskControl& control() { return control_; }
    // Starts the next stage ("depth", "groom", "render"...): its bar from 0.
    void stage(const char* name);
    // Ends the progress line (before printing results).
    void done();

private:
    void draw(float fraction);
    TaskControl control_;
    bool progress_;
    const char* stage_ = "";
    bool drawn_ = false;
    std::chrono::steady_clock::time_point start_, last_{};
    std::mutex m_;
    void (*old_handler_)(int) = nullptr;
};

}  // namespace pelt::cli
