#!/bin/sh
# Install pendabsorb with its pinned runtime dependencies into the current Python environment.
# The Dockerfile runs this; tests/serving/test_docker_steps.py runs the same script in a fresh venv.
#   PYTHON   interpreter to install into (default: python)
#   SRC      source tree holding pyproject.toml, requirements.lock, src/ (default: this script's ..)
set -eu
PYTHON="${PYTHON:-python}"
SRC="${SRC:-$(cd "$(dirname "$0")/.." && pwd)}"
export PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# exact pins first, then the package itself without letting pip pick other versions
"$PYTHON" -m pip install --no-cache-dir --requirement "$SRC/requirements.lock"
"$PYTHON" -m pip install --no-cache-dir --no-deps "$SRC"
"$PYTHON" -m pip check
