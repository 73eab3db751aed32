#include "cli_common.hpp"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <csignal>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstring>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <new>

#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"

namespace pelt::cli {

CLI::Validator finite_range(double lo, double hi) {
    char desc[96];
    std::snprintf(desc, sizeof desc, "NUMBER in [%g - %g]", lo, hi);
    return CLI::Validator(
        [lo, hi](std::string& text) -> std::string {
            char* end = nullptr;
            errno = 0;
            const double v = std::strtod(text.c_str(), &end);
            char why[160];
            if (text.empty() || end != text.c_str() + text.size() || !std::isfinite(v)) {
                std::snprintf(why, sizeof why, "'%.40s' is not a finite number", text.c_str());
                return why;
            }
            if (v < lo || v > hi) {
                std::snprintf(why, sizeof why, "%.40s is outside [%g, %g]", text.c_str(), lo, hi);
                return why;
            }
            return {};
        },
        desc);
}

void add_common_options(CLI::App& cmd, CommonOptions& o) {
    cmd.add_option("--threads", o.threads, "Worker threads; 0 uses every core")
        ->default_val(0)
        ->check(finite_range(0, 1024));
    cmd.add_flag("--json", o.json, "Print one JSON object with the results on stdout");
    cmd.add_option("--max-megapixels", o.max_megapixels, "Refuse input images larger than this")
        ->default_val(100.0)
        ->check(finite_range(0.0001, 100000.0));
}

namespace {
// The running LongTask's command and control, for the Ctrl-C handler and run_guarded.
std::atomic<TaskControl*> g_control{nullptr};
std::atomic<const char*> g_command{nullptr};
extern "C" void on_interrupt(int) {
    if (TaskControl* c = g_control.load()) c->cancel();
}
}  // namespace

LongTask::LongTask(const char* command, bool progress) : progress_(progress), start_(std::chrono::steady_clock::now()) {
    g_command.store(command);
    g_control.store(&control_);
    old_handler_ = std::signal(SIGINT, on_interrupt);
    control_.on_progress = [this](float f) { draw(f); };
}

LongTask::~LongTask() {
    std::signal(SIGINT, old_handler_ == SIG_ERR ? SIG_DFL : old_handler_);
    g_control.store(nullptr);
    done();
}

void LongTask::stage(const char* name) {
    std::lock_guard<std::mutex> lock(m_);
    stage_ = name;
    start_ = std::chrono::steady_clock::now();
    last_ = {};
}

void LongTask::draw(float f) {
    if (!progress_) return;
    std::lock_guard<std::mutex> lock(m_);
    const auto now = std::chrono::steady_clock::now();
    if (f < 1.0f && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    f = std::clamp(f, 0.0f, 1.0f);
    const double el = std::chrono::duration<double>(now - start_).count();
    const double eta = f > 0.01f ? el * (1.0 - f) / f : 0.0;
    const int width = 30, fill = int(f * width + 0.5f);
    std::fprintf(stderr, "\r%-9s [%.*s%*s] %5.1f%%  %s%.0f s left ", stage_, fill, "##############################", width - fill, "",
                 100.0 * f, f > 0.01f ? "" : "~", eta);
    std::fflush(stderr);
    drawn_ = true;
}

void LongTask::done() {
    std::lock_guard<std::mutex> lock(m_);
    if (drawn_) std::fprintf(stderr, "\n");
    drawn_ = false;
}

int run_guarded(const std::function<int()>& body) {
    try {
        return body();
    } catch (const CancelledError&) {
        const char* c = g_command.load();
        std::cerr << "pelt-cli: " << (c ? c : "work") << " cancelled; nothing written\n";
        return 1;
    } catch (const Error& e) {
        std::cerr << "pelt-cli: error: " << e.what() << "\n";
        return exit_code_for(e.kind());
    } catch (const std::bad_alloc&) {
        std::cerr << "pelt-cli: error: out of memory\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "pelt-cli: error: " << e.what() << "\n";
        return 1;
    }
}

void print_json(const nlohmann::json& j) { std::cout << j.dump() << std::endl; }

std::string extension_of(const std::string& path) {
    std::string e = std::filesystem::path(path).extension().string();
    for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
    return e;
}

void require_extension(const std::string& path, const std::vector<std::string>& exts, const char* option, const char* what) {
    const std::string e = extension_of(path);
    for (const std::string& x : exts)
        if (e == x) return;
    std::string list;
    for (const std::string& x : exts) list += (list.empty() ? "" : " or ") + x;
    throw UsageError(std::string(option) + " '" + path + "': writes " + what + ", so its name must end in " + list +
                     " (the format follows the extension; got '" + (e.empty() ? std::string("no extension") : e) + "')");
}

void require_extension(const std::string& path, const std::string& ext, const char* flag) {
    if (extension_of(path) != ext) throw UsageError(std::string(flag) + " must name a " + ext + " file (got '" + path + "')");
}

namespace {

struct FileId {
    dev_t dev;
    ino_t ino;
    bool operator==(const FileId&) const = default;
};

bool file_id(const std::string& path, FileId& id) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) return false;
    id = {st.st_dev, st.st_ino};
    return true;
}

}  // namespace

void check_outputs(const std::vector<std::string>& inputs, const std::vector<Output>& outputs) {
    std::vector<std::pair<FileId, std::string>> read;
    for (const std::string& in : inputs) {
        FileId id{};
        if (!in.empty() && file_id(in, id)) read.emplace_back(id, in);
    }
    std::vector<std::pair<FileId, const Output*>> written;
    for (const Output& out : outputs) {
        if (out.path.empty()) continue;
        const std::filesystem::path p(out.path);
        const std::string dir = p.parent_path().empty() ? std::string(".") : p.parent_path().string();
        std::error_code ec;
        if (!std::filesystem::is_directory(dir, ec))
            throw UsageError(std::string(out.option) + " '" + out.path + "': folder '" + dir + "' does not exist");
        if (::access(dir.c_str(), W_OK | X_OK) != 0)
            throw UsageError(std::string(out.option) + " '" + out.path + "': folder '" + dir + "' is not writable (" +
                             std::strerror(errno) + ")");
        if (const std::string why = output_target_problem(out.path); !why.empty())
            throw UsageError(std::string(out.option) + " '" + out.path + "' " + why);
        FileId id{};
        if (!file_id(out.path, id)) continue;  // not there yet: nothing to destroy
        for (const auto& [rid, in] : read)
            if (rid == id)
                throw UsageError(std::string(out.option) + " '" + out.path + "' is the same file as '" + in +
                                 "', which this command reads; writing it would destroy the input (choose another output)");
        for (const auto& [wid, other] : written)
            if (wid == id)
                throw UsageError(std::string(out.option) + " '" + out.path + "' and " + other->option + " '" + other->path +
                                 "' are the same file; give each output its own");
        written.emplace_back(id, &out);
    }
    // Two outputs not there yet but named alike.
    for (std::size_t i = 0; i < outputs.size(); ++i)
        for (std::size_t j = i + 1; j < outputs.size(); ++j)
            if (!outputs[i].path.empty() && !outputs[j].path.empty() &&
                std::filesystem::weakly_canonical(outputs[i].path) == std::filesystem::weakly_canonical(outputs[j].path))
                throw UsageError(std::string(outputs[j].option) + " '" + outputs[j].path + "' and " + outputs[i].option + " '" +
                                 outputs[i].path + "' are the same file; give each output its own");
}

std::string image_set_tag(const Image& image) {
    return output_set_tag(image.data(), image.pixel_count() * std::size_t(image.channels()) * sizeof(float));
}

std::uint64_t parse_seed(const std::string& text, const char* option) {
    std::uint64_t v = 0;
    const auto r = std::from_chars(text.data(), text.data() + text.size(), v);
    if (text.empty() || !std::isdigit(static_cast<unsigned char>(text[0])) || r.ec != std::errc() ||
        r.ptr != text.data() + text.size())
        throw UsageError(std::string(option) + " must be a whole number from 0 to 18446744073709551615 (got '" + text + "')");
    return v;
}

double now_seconds() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace pelt::cli
