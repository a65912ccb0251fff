"""Benchmark: speed-up of a 2-D dask map from 1 to 2 local workers (target >= 1.7 on 2 cores).

Each point settles a heavily damped primary resonance (a few ms), so the map measures the
distribution, not the physics.  Two LocalClusters (1 and 2 single-threaded worker processes)
are started and warmed up (worker start, numba cache load).  The machine is shared, so the
10 000 points are timed in rounds that alternate between the clusters (default 5 rounds of a
40 x 50 = 2000-point map on each, 10 points per task -- settling costs differ tenfold between
points, so small tasks keep both workers busy to the end): each round gives a ratio under nearly
the same load; the median round ratio and the total-time ratio are printed.

Run: ``python bench/dask_map.py [rounds nx ny]``
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np
from distributed import Client, LocalCluster

from pendabsorb.dynamics.sweeps import SweepOptions
from pendabsorb.model.presets import preset
from pendabsorb.service.distributed import run_map


def main(rounds: int = 5, nx: int = 40, ny: int = 50, chunk: int = 10):
    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=20.0, c2_hat=20.0)
    w1 = p.Omega1
    opts = SweepOptions(settle_tol=1e-4, chunk_periods=10, min_periods=10)
    yv = np.linspace(0.001, 0.01, ny)
    clusters = {}
    with tempfile.TemporaryDirectory() as tmp:
        try:
            for n in (1, 2):
                cl = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=40)
                client = Client(cl)
                client.wait_for_workers(n)
                run_map(p, model="centered", x="Omega1", x_values=w1 * np.linspace(0.9, 1.1, 4), y="F",
                        y_values=yv[:2 * n], out=os.path.join(tmp, f"warm{n}.csv"), options=opts, client=client,
                        chunk=1, progress=False)
                clusters[n] = (cl, client)
            tot = {1: 0.0, 2: 0.0}
            ratios = []
            npts = 0
            for r in range(rounds):
                # a different slice of the Omega1 axis each round: 10 000 distinct points in all
                xv = w1 * np.linspace(0.9 + 0.2 * r / rounds, 0.9 + 0.2 * (r + 1) / rounds, nx, endpoint=False)
                el = {}
                for n in (1, 2):
                    t = time.perf_counter()
                    res = run_map(p, model="centered", x="Omega1", x_values=xv, y="F", y_values=yv,
                                  out=os.path.join(tmp, f"map{n}_{r}.csv"), options=opts, client=clusters[n][1],
                                  chunk=chunk, progress=False)
                    el[n] = time.perf_counter() - t
                    assert res.success, res.message
                    tot[n] += el[n]
                npts += res.n_points
                ratios.append(el[1] / el[2])
                print(f"round {r}: {res.n_points} points, 1 worker {el[1]:.2f} s, 2 workers {el[2]:.2f} s, "
                      f"ratio {ratios[-1]:.2f} (load average {os.getloadavg()[0]:.1f})")
        finally:
            for cl, client in clusters.values():
                client.close()
                cl.close()
    print(f"{npts} points per cluster: 1 worker {tot[1]:.1f} s ({1e3 * tot[1] / npts:.2f} ms/point), "
          f"2 workers {tot[2]:.1f} s")
    print(f"speed-up 1 -> 2 workers: median round {np.median(ratios):.2f}x, total {tot[1] / tot[2]:.2f}x "
          f"(target >= 1.7; os.cpu_count() = {os.cpu_count()})")


if __name__ == "__main__":
    main(*[int(v) for v in sys.argv[1:5]])  # rounds nx ny chunk
