// The `sparsepose train` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_train.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_train_command() { return train_command(); }
