// pelt-cli: the command-line face of pelt_core.
#include <iostream>
#include <map>

#include "cli_common.hpp"
#include "commands.hpp"

int main(int argc, char** argv) {
    CLI::App app{"pelt-cli " PELT_VERSION ": paint fur directly into photographs, from the command line.\n"
                 "Exit codes: 0 success, 1 processing failure, 2 usage error, 3 bad input file."};
    app.set_version_flag("--version", std::string("pelt-cli ") + PELT_VERSION);
    app.require_subcommand(1);
    app.get_formatter()->column_width(34);

    std::map<CLI::App*, pelt::cli::Runner> runners;
    auto add = [&](pelt::cli::Runner r) { runners[app.get_subcommands({}).back()] = std::move(r); };
    add(pelt::cli::add_depth_command(app));
    add(pelt::cli::add_orientation_command(app));
    add(pelt::cli::add_groom_command(app));
    add(pelt::cli::add_render_command(app));
    add(pelt::cli::add_prepare_command(app));
    add(pelt::cli::add_new_command(app));
    add(pelt::cli::add_info_command(app));
    add(pelt::cli::add_validate_command(app));
    add(pelt::cli::add_pack_command(app));
    add(pelt::cli::add_unpack_command(app));
    add(pelt::cli::add_compare_command(app));
    add(pelt::cli::add_evaluate_command(app));
    add(pelt::cli::add_outputs_command(app));

    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        std::cerr << "pelt-cli: usage error: " << e.what() << "\nRun 'pelt-cli --help' for usage.\n";
        return 2;
    }
    for (auto& [cmd, run] : runners)
        if (cmd->parsed()) return pelt::cli::run_guarded(run);
    return 2;
}
