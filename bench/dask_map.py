"""Benchmark: speed-up of a 2-D dask map from 1 to 2 local workers (target >= 1.7 on 2 cores).

Each point settles a heavily damped primary resonance (a few ms), so the map measures the
distribution, not the physics.  Both clusters are warmed up first (worker start, numba cache
load) on a small map; then the same N-point map (default 100 x 100 = 10 000 points, 100 points
per task) is timed on each.  The ratio is printed against the 1-worker baseline of this run.

Run: ``python bench/dask_map.py [nx ny]``
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np
from distributed import Client, LocalCluster

from pendabsorb.distributed import run_map
from pendabsorb.presets import preset
from pendabsorb.sweeps import SweepOptions


def timed_map(n_workers: int, p, xv, yv, opts, tmp: str) -> float:
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cl, Client(cl) as client:
        client.wait_for_workers(n_workers)
        run_map(p, model="centered", x="Omega1", x_values=xv[:4], y="F", y_values=yv[:2 * n_workers],
                out=os.path.join(tmp, f"warm{n_workers}.csv"), options=opts, client=client, chunk=1, progress=False)
        t = time.perf_counter()
        res = run_map(p, model="centered", x="Omega1", x_values=xv, y="F", y_values=yv,
                      out=os.path.join(tmp, f"map{n_workers}.csv"), options=opts, client=client, chunk=100,
                      progress=False)
        el = time.perf_counter() - t
        assert res.success, res.message
        print(f"{n_workers} worker(s): {res.n_points} points in {el:.2f} s ({1e3 * el / res.n_points:.2f} ms/point, "
              f"{res.n_tasks} tasks)")
        return el


def main(nx: int = 100, ny: int = 100):
    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=20.0, c2_hat=20.0)
    w1 = p.Omega1
    xv = w1 * np.linspace(0.9, 1.1, nx)
    yv = np.linspace(0.001, 0.01, ny)
    opts = SweepOptions(settle_tol=1e-4, chunk_periods=10, min_periods=10)
    with tempfile.TemporaryDirectory() as tmp:
        t1 = timed_map(1, p, xv, yv, opts, tmp)
        t2 = timed_map(2, p, xv, yv, opts, tmp)
    print(f"speed-up 1 -> 2 workers: {t1 / t2:.2f}x (target >= 1.7; os.cpu_count() = {os.cpu_count()})")


if __name__ == "__main__":
    a = [int(v) for v in sys.argv[1:3]]
    main(*a)
