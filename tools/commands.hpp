#pragma once
// The subcommands of the `sparsepose` tool. Each lives in tools/cmd_<name>.hpp (argument parsing and calls
// into the library) and is compiled in its own translation unit, tools/cmd_<name>.cpp, so the tool builds
// on every core and a change to one command rebuilds one unit.
#include <vector>

#include "cli.hpp"

namespace sparsepose::cli {

Command make_gradcheck_command();
Command make_prepare_command();
Command make_fk_command();
Command make_fixtures_command();
Command make_eval_command();
Command make_export_command();
Command make_demo_command();
Command make_train_command();
Command make_view_command();
Command make_track_command();
Command make_devices_command();

// In the order `sparsepose --help` lists them.
inline std::vector<Command> all_commands() {
    return {make_gradcheck_command(), make_prepare_command(), make_fk_command(),   make_fixtures_command(),
            make_eval_command(),      make_export_command(),  make_demo_command(), make_train_command(),
            make_view_command(),      make_track_command(),   make_devices_command()};
}

}  // namespace sparsepose::cli
