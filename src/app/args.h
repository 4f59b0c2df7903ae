// What every subcommand shares: its options parsed, numbers read with messages that name the
// option, progress on stderr, and Ctrl-C / SIGTERM asking long work to stop.
#pragma once
#include <map>
#include <set>
#include <string>
#include <vector>

#include "core/error.h"
#include "rig/rig.h"

namespace leman::app {

/// A mistake in the command line: the message, then "(see leman CMD --help)"; exit code 2.
struct Usage : Error {
  using Error::Error;
};

/// Parsed arguments: positionals and --options (flags have no value).
struct Args {
  std::vector<std::string> pos;
  std::map<std::string, std::string> opt;
  bool has(const std::string& k) const { return opt.count(k) > 0; }
  /// The option's value; Usage when it is missing.
  std::string get(const std::string& k) const;
};

/// Parses argv[first..]: `valued` options take the next argument, `flags` none; anything else
/// starting with "--" is a Usage error.
Args parse(int argc, char** argv, int first, const std::set<std::string>& valued,
           const std::set<std::string>& flags);
/// A finite decimal number, the whole string (core/numbers.h parse_decimal: no hexadecimal, no
/// "inf"); Usage naming `what` otherwise.
double parse_number(const std::string& s, const std::string& what);
/// A decimal integer within [lo, hi] (digits only: "0x10" and "1e3" are refused); Usage naming
/// `what` otherwise.
int parse_int(const std::string& s, const std::string& what, int lo, int hi);
/// The value of the output option `key`: Usage when it is empty or names one of `inputs` (the
/// scene, a script...) - an output never replaces an input.
std::string output_path(const Args& a, const std::string& key,
                        const std::vector<std::string>& inputs);
/// --size WxH into width and height, each within [lo, 8192].
void parse_size(const Args& a, int& width, int& height, int lo_w, int lo_h, const char* example);
/// The one SCENE positional of `cmd`.
std::string one_scene(const Args& a, const char* cmd);
/// A command line as a shell reads it back: words with spaces, quotes or other special
/// characters single-quoted.
std::string shell_words(const std::vector<std::string>& words);
/// The folder of the sample characters' data: `share/leman` beside the installed binary
/// (<prefix>/bin/leman -> <prefix>/share/leman), else the source tree's `data/` this binary was
/// built from. The characters are in its `characters/` folder.
std::string data_dir();

/// Long work stopped by Ctrl-C / SIGTERM after keeping what it could: what to tell the user (where
/// it stopped, how to go on). run_cli prints it and ends the process by that signal.
struct Stopped {
  std::string message;
};

/// Makes Ctrl-C (SIGINT) and SIGTERM ask long work to stop cleanly through its progress callback.
void stop_on_signals();
/// The signal (SIGINT or SIGTERM) that asked to stop, 0 while none has.
int stop_signal();
/// "Ctrl-C (SIGINT)" or "SIGTERM": the signal `sig` as a message names it.
std::string signal_name(int sig);
/// Ends the process as the signal `sig` would, after flushing stdout and stderr: the shell sees
/// 128 + sig (130 after Ctrl-C, 143 after SIGTERM), and a shell loop or make stops as it does
/// for any interrupted program (an ordinary exit(130) would let it go on).
[[noreturn]] void end_by_signal(int sig);
/// Progress on stderr: a live line on a terminal, a line per 10 % in a log. False once a signal
/// asked to stop.
bool stderr_progress(double f, const std::string& stage);
/// Ends a live progress line on a terminal, so that the next message starts a line of its own.
void end_progress_line();
/// Warns when skin generation dropped pieces of the surface (muscles that do not touch).
void warn_about_skin(const model::Rig& rig);

}  // namespace leman::app
