// A separate process for the save tests that must kill or starve the saver (a forked Catch2 test
// would inherit its thread pool): `pelt_save_helper kill|full PROJECT` loads the project, drops a
// stroke and saves it over itself,
//   kill: SIGKILL after the first chunk of the new file is written;
//   full: under a file size limit of 3/4 of the project (writes fail with EFBIG, as on a full
//         disk); exits 0 if the save failed with a message naming the file, 1 otherwise.
#include <sys/resource.h>

#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include "pelt/error.hpp"
#include "pelt/project.hpp"

int main(int argc, char** argv) {
    if (argc != 3) return 2;
    const std::string mode = argv[1], path = argv[2];
    pelt::Document doc = pelt::load_project(path);
    if (!doc.layers.empty() && !doc.layers.back().strokes.empty()) doc.layers.back().strokes.pop_back();
    pelt::SaveHooks hooks;
    pelt::ProjectSaveOptions o;
    o.hooks = &hooks;
    if (mode == "kill") {
        hooks.after_bytes = [](std::uint64_t) { std::raise(SIGKILL); };
        pelt::save_project(doc, path, o);
        return 1;  // not reached
    }
    if (mode == "full") {
        std::signal(SIGXFSZ, SIG_IGN);
        struct rlimit rl {};
        // Below the project's size, above any temporary image the save writes on the way.
        rl.rlim_cur = rl.rlim_max = rlim_t(std::filesystem::file_size(path) * 3 / 4);
        setrlimit(RLIMIT_FSIZE, &rl);
        try {
            pelt::save_project(doc, path, o);
        } catch (const pelt::Error& e) {
            std::fprintf(stderr, "%s\n", e.what());
            const std::string m = e.what();
            return m.find(path) != std::string::npos && m.find("cannot save") != std::string::npos &&
                           m.find("untouched") != std::string::npos
                       ? 0
                       : 1;
        }
        return 1;
    }
    return 2;
}
