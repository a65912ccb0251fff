"""Docker HEALTHCHECK: exit 0 when the lab server is *ready* (``/readiness``), 1 otherwise (no curl needed).

``/readiness`` answers 200 only when this server can build a page and its numba kernels load;
``/liveness`` (the process answers) said healthy while every page was blank.  The first check
builds one page and loads the kernels (a few seconds), later ones answer at once.
"""

import json
import os
import sys
import urllib.request

port = os.environ.get("PENDABSORB_PORT", "5006")
try:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/readiness", timeout=25) as r:
        ok = r.status == 200 and json.loads(r.read()).get("ready") is True
except (OSError, ValueError):
    ok = False
sys.exit(0 if ok else 1)
