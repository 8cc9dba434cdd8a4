// The `sparsepose prepare` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_prepare.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_prepare_command() { return prepare_command(); }
