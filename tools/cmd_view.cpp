// The `sparsepose view` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_view.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_view_command() { return view_command(); }
