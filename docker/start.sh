#!/bin/sh
# Start the lab server; configuration comes from PENDABSORB_* variables (see docs/server.md).
# exec: the server becomes PID 1 of the container and receives `docker stop`'s SIGTERM itself.
set -eu
PYTHON="${PYTHON:-python}"
exec "$PYTHON" -m pendabsorb.cli serve --no-show "$@"
