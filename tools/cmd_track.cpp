// The `sparsepose track` subcommand in its own translation unit (the tool's units compile in parallel).
#include "cmd_track.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_track_command() { return track_command(); }
