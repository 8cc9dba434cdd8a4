// The `sparsepose fixtures` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_fixtures.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_fixtures_command() { return fixtures_command(); }
