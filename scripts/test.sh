#!/usr/bin/env bash
# Install everything the test suite needs on a fresh machine, then run it.
#   bash scripts/test.sh [pytest args...]
# - Debian's chromium for the browser tests (apt, when run as root and it is missing);
# - a virtual environment .venv with the package and its test extras;
# - the whole suite, browser tests (marker `ui`) included, on every core (pytest-xdist).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing Debian's chromium for the browser tests" >&2
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
  else
    echo "warning: chromium not found and cannot be installed; browser tests will be skipped" >&2
  fi
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
# runtime dependencies at the exact versions the Docker image uses (requirements.lock)
.venv/bin/python -m pip install -q -c requirements.lock -e ".[test]"

# the venv's tools first (hadolint, ruff are installed there; a fresh shell has no venv active)
export PATH="$PWD/.venv/bin:$PATH"
export PYTHONHASHSEED=0
# one pytest worker per core (PENDABSORB_TEST_WORKERS, default 2; 0 runs in this process): a browser
# test mostly waits on its server and chromium, a numerical test keeps one core busy. Tests sharing
# module-scoped servers stay on one worker (tests/conftest.py: one xdist group per module, one per
# preset for the scenario suite), sent in collection order (xdist would otherwise send the groups with
# the most tests first, leaving the few-test but slowest image-steps module for the end).
exec .venv/bin/python -m pytest -n "${PENDABSORB_TEST_WORKERS:-2}" --dist loadgroup --no-loadscope-reorder "$@"
