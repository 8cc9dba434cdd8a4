// The `sparsepose eval` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_eval.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_eval_command() { return eval_command(); }
