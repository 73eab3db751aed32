// pelt-cli outputs: whether image outputs were written together, by one command from one piece of
// work (their "pelt:output_set" tags agree; pelt/atomic_file.hpp). A kill between the renames of
// render -o X.exr --png X.png can leave a new EXR beside an old PNG: this tells.
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"

namespace pelt::cli {

namespace {
struct OutputsArgs {
    std::vector<std::string> files;
    bool json = false;
};
}  // namespace

Runner add_outputs_command(CLI::App& app) {
    auto a = std::make_shared<OutputsArgs>();
    CLI::App* cmd = app.add_subcommand("outputs", "Check that image outputs (EXR, PNG) belong to one set, written together by one "
                                                  "command: exit 0 if so, 3 naming the file that does not");
    cmd->add_option("FILE", a->files, "Outputs of one pelt-cli render or depth (EXR, PNG)")->required();
    cmd->add_flag("--json", a->json, "Print {\"whole\": ..., \"files\": [{\"file\", \"set\"}]} on stdout");
    return [a]() -> int {
        nlohmann::json rows = nlohmann::json::array();
        std::vector<std::string> tags;
        for (const std::string& f : a->files) {
            tags.push_back(read_output_set_tag(f));
            rows.push_back({{"file", f}, {"set", tags.back()}});
        }
        std::string problem;
        for (std::size_t i = 0; i < tags.size() && problem.empty(); ++i) {
            if (tags[i].empty()) problem = a->files[i] + ": carries no output-set tag (not written by this pelt-cli's render or depth)";
            else if (tags[i] != tags[0])
                problem = a->files[i] + ": from another run than " + a->files[0] + " (output set " + tags[i] + ", not " + tags[0] +
                          "): a set left half-published, or files of different renders";
        }
        if (a->json) print_json({{"command", "outputs"}, {"whole", problem.empty()}, {"files", rows}});
        else if (problem.empty())
            std::cout << "one set (" << tags[0] << "): " << a->files.size() << " file" << (a->files.size() == 1 ? "" : "s")
                      << " written together\n";
        if (!problem.empty()) throw InputError(problem.substr(0, problem.find(": ")), problem.substr(problem.find(": ") + 2));
        return 0;
    };
}

}  // namespace pelt::cli
