"""Warm the numba on-disk cache at image build, so the first visitor waits for no compilation.

Runs a tiny simulation of every model, the dashboard service's default run (full and locked
absorber) and the multiple-scales solution, then reports numba's cache statistics.  ``--verify``
(used by tests/serving/test_docker_steps.py) exits 1 if any compiled function had to be compiled again
instead of loading from the cache.

``NUMBA_CACHE_DIR`` must point at a directory the runtime user owns (the Dockerfile sets it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _dispatchers():
    from numba.core.registry import CPUDispatcher

    for name, mod in list(sys.modules.items()):
        if not name.startswith("pendabsorb") or mod is None:
            continue
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher) and obj.signatures:
                yield f"{name}.{obj.py_func.__name__}", obj


def warm() -> list[str]:
    import numpy as np

    from pendabsorb import MODELS, Parameters, simulate
    from pendabsorb.perturbation import solve
    from pendabsorb.service import RunRequest, SimulationService

    done = []
    p = Parameters(phi0=0.1, F=0.01, Omega1=2.0, a=0.001, b=0.001, Omega=2.0, C1=0.01, C2=0.01)
    for model in MODELS:
        traj = simulate(p, model=model, t_end=1.0, points=11)
        if not traj.success:
            raise SystemExit(f"warm-up simulate({model}) failed: {traj.message}")
        done.append(f"simulate[{model}]")
    service = SimulationService()
    for model in ("centered", "exact", "printed"):
        service.run(RunRequest(Parameters(), model=model, t_end=2.0, points=51, locked=True))
        done.append(f"service[{model}]")
    solve(Parameters(), model="centered", resonance="none", t=np.linspace(0.0, 1.0, 11))
    done.append("mst")
    return done


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--verify", action="store_true", help="fail if anything was compiled instead of loaded")
    args = ap.parse_args(argv)
    if not os.environ.get("NUMBA_CACHE_DIR"):
        print("warm: NUMBA_CACHE_DIR is not set; the cache goes next to the sources", file=sys.stderr)
    t0 = time.perf_counter()
    done = warm()
    hits = misses = 0
    missed = []
    for name, d in _dispatchers():
        h, m = sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())
        hits, misses = hits + h, misses + m
        if m:
            missed.append(name)
    report = {"warmed": done, "seconds": round(time.perf_counter() - t0, 2), "cache_hits": hits,
              "cache_misses": misses, "compiled": sorted(missed), "cache_dir": os.environ.get("NUMBA_CACHE_DIR")}
    print(json.dumps(report))
    if args.verify and (misses or not hits):
        print("warm: the numba cache was not used for: " + ", ".join(missed or ["(no cached function ran)"]),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
