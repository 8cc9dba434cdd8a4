// The `sparsepose devices` subcommand in its own source file (tools/commands.hpp).
#include "cmd_devices.hpp"
#include "commands.hpp"

sparsepose::cli::Command sparsepose::cli::make_devices_command() { return devices_command(); }
