// The `sparsepose export` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_export.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_export_command() { return export_command(); }
