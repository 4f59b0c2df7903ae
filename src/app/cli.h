// app/: the `leman` executable - its subcommands, one file per group, and the modeler's folder;
// uses every module. This header: the command line's entry.
#pragma once

namespace leman::app {

/// Runs the command line; returns the process exit code (0 ok, 1 failure, 2 usage error).
int run_cli(int argc, char** argv);

}  // namespace leman::app
