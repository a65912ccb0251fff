"""Docker HEALTHCHECK: exit 0 when the lab server's /liveness answers, 1 otherwise (no curl needed)."""

import json
import os
import sys
import urllib.request

port = os.environ.get("PENDABSORB_PORT", "5006")
try:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/liveness", timeout=4) as r:
        ok = r.status == 200 and json.loads(r.read()) == {"/liveness": True}
except (OSError, ValueError):
    ok = False
sys.exit(0 if ok else 1)
