// The `leman` command line: subcommands and their options.
#pragma once

namespace leman::app {

/// Runs the command line; returns the process exit code (0 ok, 1 failure, 2 usage error).
int run_cli(int argc, char** argv);

}  // namespace leman::app
