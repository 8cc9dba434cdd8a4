// The `sparsepose fk` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_fk.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_fk_command() { return fk_command(); }
