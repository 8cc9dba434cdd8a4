// The `sparsepose gradcheck` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_gradcheck.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_gradcheck_command() { return gradcheck_command(); }
