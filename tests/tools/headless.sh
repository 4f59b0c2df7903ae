#!/bin/sh
# headless.sh COMMAND [ARG...]: runs COMMAND against a private Xvfb server (1280x720, 24 bits) and
# exits with COMMAND's status.
#
# The server picks its own display number (-displayfd), taking the first free one atomically, so
# tests that start servers at the same moment never race for a number as `xvfb-run -a` does, and
# there is no authority file to clean up. The server's output goes to /dev/null, never to the
# caller's pipes, and it is stopped however COMMAND ends.
set -u

ready=$(mktemp "${TMPDIR:-/tmp}/leman-headless.XXXXXX") || exit 97
server=
stop() {
  if [ -n "$server" ]; then
    kill "$server" 2>/dev/null
    wait "$server" 2>/dev/null
  fi
  rm -f "$ready"
}
trap stop EXIT
trap 'exit 143' TERM
trap 'exit 130' INT

Xvfb -displayfd 3 -screen 0 1280x720x24 -nolisten tcp 3>"$ready" </dev/null >/dev/null 2>&1 &
server=$!

# The server writes its display number once it accepts connections.
i=0
while [ ! -s "$ready" ]; do
  if ! kill -0 "$server" 2>/dev/null; then
    echo "headless.sh: Xvfb exited before it was ready" >&2
    server=
    exit 97
  fi
  i=$((i + 1))
  if [ "$i" -gt 300 ]; then
    echo "headless.sh: Xvfb was not ready after 30 s" >&2
    exit 97
  fi
  sleep 0.1
done
display=$(head -n 1 "$ready")

DISPLAY=":$display" "$@"
status=$?
stop
trap - EXIT
exit "$status"
