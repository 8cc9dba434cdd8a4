// The `sparsepose demo` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_demo.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_demo_command() { return demo_command(); }
