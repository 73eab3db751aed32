#include "cli_common.hpp"

#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <new>

#include "pelt/error.hpp"

namespace pelt::cli {

void add_common_options(CLI::App& cmd, CommonOptions& o) {
    cmd.add_option("--threads", o.threads, "Worker threads; 0 uses every core")
        ->default_val(0)
        ->check(CLI::Range(0, 1024));
    cmd.add_flag("--json", o.json, "Print one JSON object with the results on stdout");
    cmd.add_option("--max-megapixels", o.max_megapixels, "Refuse input images larger than this")
        ->default_val(100.0)
        ->check(CLI::Range(0.0001, 100000.0));
}

int run_guarded(const std::function<int()>& body) {
    try {
        return body();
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

void require_extension(const std::string& path, const std::string& ext, const char* flag) {
    if (extension_of(path) != ext) throw UsageError(std::string(flag) + " must name a " + ext + " file (got '" + path + "')");
}

double now_seconds() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace pelt::cli
