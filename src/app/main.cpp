// Entry point of the `leman` executable.
#include "app/cli.h"

int main(int argc, char** argv) { return leman::app::run_cli(argc, argv); }
