// The `sparsepose` command: dispatches to the subcommands listed in tools/commands.hpp.
#include <algorithm>
#include <iostream>
#include <sparsepose/core/malloc_tuning.hpp>
#include <sparsepose/version.hpp>
#include <string>
#include <vector>

#include "cli.hpp"
#include "commands.hpp"

namespace {

std::vector<sparsepose::cli::Command> commands() { return sparsepose::cli::all_commands(); }

void print_usage(std::ostream& os) {
    os << "usage: sparsepose <command> [options]     (sparsepose <command> --help for details)\n\n"
       << "Full-body motion reconstruction from a VR headset and two controllers.\n\ncommands:\n";
    for (const auto& c : commands()) os << "  " << c.name << std::string(12 - std::min<size_t>(c.name.size(), 11), ' ') << c.summary << "\n";
    os << "\nexit codes: 0 success, 1 a check failed, 2 bad usage or bad input\n";
}

}  // namespace

int main(int argc, char** argv) {
    using namespace sparsepose::cli;
    sparsepose::tune_malloc_for_training();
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
