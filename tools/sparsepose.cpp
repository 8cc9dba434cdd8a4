// The `sparsepose` command. Each subcommand lives in tools/cmd_<name>.hpp and is listed once below.
#include <iostream>
#include <sparsepose/sparsepose.hpp>
#include <vector>

#include "cli.hpp"
#include "cmd_fixtures.hpp"
#include "cmd_fk.hpp"
#include "cmd_gradcheck.hpp"
#include "cmd_prepare.hpp"
#include "cmd_demo.hpp"
#include "cmd_eval.hpp"
#include "cmd_export.hpp"
#include "cmd_train.hpp"
#include "cmd_view.hpp"
#include "cmd_track.hpp"
#include "malloc_tuning.hpp"

namespace {

std::vector<sparsepose::cli::Command> commands() {
    using namespace sparsepose::cli;
    return {
        gradcheck_command(),
        prepare_command(),
        fk_command(),
        fixtures_command(),
        eval_command(),
        export_command(),
        demo_command(),
        train_command(),
        view_command(),
        track_command(),
        devices_command(),
    };
}

void print_usage(std::ostream& os) {
    os << "usage: sparsepose <command> [options]     (sparsepose <command> --help for details)\n\n"
       << "Full-body motion reconstruction from a VR headset and two controllers.\n\ncommands:\n";
    for (const auto& c : commands()) os << "  " << c.name << std::string(12 - std::min<size_t>(c.name.size(), 11), ' ') << c.summary << "\n";
    os << "\nexit codes: 0 success, 1 a check failed, 2 bad usage or bad input\n";
}

}  // namespace

int main(int argc, char** argv) {
    using namespace sparsepose::cli;
    tune_malloc();
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty()) {
        print_usage(std::cerr);
        return kExitUsage;
    }
    if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
        print_usage(std::cout);
        return kExitOk;
    }
    if (args[0] == "--version") {
        std::cout << "sparsepose " << sparsepose::version_string() << "\n";
        return kExitOk;
    }
    for (const auto& c : commands()) {
        if (c.name != args[0]) continue;
        std::vector<std::string> rest(args.begin() + 1, args.end());
        if (wants_help(rest)) {
            std::cout << c.help;
            return kExitOk;
        }
        try {
            return c.run(rest);
        } catch (const UsageError& e) {
            std::cerr << "sparsepose " << c.name << ": " << e.what() << "\n\n" << c.help;
            return kExitUsage;
        } catch (const std::exception& e) {
            std::cerr << "sparsepose " << c.name << ": error: " << e.what() << "\n";
            return kExitUsage;
        }
    }
    std::cerr << "sparsepose: unknown command '" << args[0] << "'\n\n";
    print_usage(std::cerr);
    return kExitUsage;
}
