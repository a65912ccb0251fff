"""Server CPU to build one dashboard session: ``App()``, Panel's ``server_doc``, ``Document.to_json``.

Run: ``python bench/session_build.py [--builds 8] [--rounds 3]``.  Building a session is what a
joining student costs the server before the page can be sent (a class arriving at once queues
behind it, and it is part of the cold start: docs/benchmarks.md, "Class server").  Each round
runs two fresh interpreters side by side -- the shipped configuration and a baseline with
``PENDABSORB_BOKEH_PATCHES=0`` and Bokeh's callback diagnostics on (Bokeh as it comes) -- and
prints the median per phase and their ratio.  The first build of a process (imports, numba
cache loading) is reported apart.
Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time
from bokeh.document import Document
from panel.io.state import set_curdoc
from pendabsorb.ui import App

def build():
    doc = Document()
    t0 = time.perf_counter()
    with set_curdoc(doc):
        app = App(sync=False, doc=doc)
        t1 = time.perf_counter()
        app.__panel__().server_doc(doc)
    t2 = time.perf_counter()
    doc.to_json()
    t3 = time.perf_counter()
    app._shutdown(None)
    return {"app": t1 - t0, "server_doc": t2 - t1, "to_json": t3 - t2, "total": t3 - t0, "models": len(doc.models)}

first = build()
rest = [build() for _ in range(int(sys.argv[1]))]
print(json.dumps({"first": first, "rest": rest}))
"""


def run(builds: int, patches: bool) -> dict:
    # the shipped configuration is what ``pendabsorb serve`` runs (serving.server turns Bokeh's callback
    # signature diagnostics off); the baseline is Bokeh's defaults
    env = {**os.environ, "PENDABSORB_BOKEH_PATCHES": "1" if patches else "0",
           "BOKEH_PERFORM_ERROR_DIAGNOSTICS": "false" if patches else "true"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(builds)], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--builds", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    res = {True: [], False: []}
    firsts = {True: [], False: []}
    for _ in range(args.rounds):  # interleaved, so the machine's drift hits both alike
        for mode in (False, True):
            r = run(args.builds, mode)
            res[mode] += r["rest"]
            firsts[mode].append(r["first"]["total"])
    phases = ("app", "server_doc", "to_json", "total")
    med = {m: {k: statistics.median(b[k] for b in res[m]) for k in phases} for m in res}
    n = res[True][0]["models"]
    print(f"session build, median of {len(res[True])} builds per configuration ({n} models per session)")
    print(f"{'phase':<12}{'shipped (ms)':>14}{'Bokeh as is (ms)':>18}{'ratio':>8}")
    for k in phases:
        print(f"{k:<12}{1e3 * med[True][k]:>14.0f}{1e3 * med[False][k]:>18.0f}{med[True][k] / med[False][k]:>8.2f}")
    print(f"first build of a process: {1e3 * statistics.median(firsts[True]):.0f} ms shipped, "
          f"{1e3 * statistics.median(firsts[False]):.0f} ms Bokeh as is")


if __name__ == "__main__":
    main()
