"""Benchmark: a ~200-point branch of periodic orbits with Floquet multipliers (target <= 1 s).

Baseline in the same process: the same shooting done with scipy (``solve_ivp`` DOP853 on
``models.rhs_python``, monodromy by forward differences, Newton at each branch point from the
neighbour's orbit), measured on a few branch points and extrapolated per point.

Run: ``python bench/orbits.py``
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
from scipy.integrate import solve_ivp

from pendabsorb import models
from pendabsorb.orbits import OrbitOptions, follow_orbits
from pendabsorb.presets import preset


def scipy_shoot(p, model, x, T, rtol, atol, tol=1e-10, max_iter=20):
    f = models.rhs_python(p, model)

    def flow(y):
        return solve_ivp(f, (0, T), y, method="DOP853", rtol=rtol, atol=atol).y[:, -1]

    for _ in range(max_iter):
        y1 = flow(x)
        r = y1 - x
        h = 1e-7
        M = np.column_stack([(flow(x + h * e) - y1) / h for e in np.eye(4)])
        dx = np.linalg.solve(M - np.eye(4), -r)
        x = x + dx
        if np.max(np.abs(dx)) < tol:
            break
    mu = np.linalg.eigvals(M)
    return x, mu


def main():
    p = preset("primary", "centered", eps=0.1).with_values(f_hat=3.0)
    w1 = p.Omega1
    opts = OrbitOptions()
    kw = dict(model="centered", vary="Omega1", start=0.98 * w1, stop=1.03 * w1, options=opts)
    br = follow_orbits(p, points=200, **kw)  # warm-up (JIT cache load) and step calibration
    pts = max(20, int(round(200 * 200 / len(br))))
    runs, cpus = [], []
    for _ in range(3):  # the machine is shared: the least-disturbed of three runs
        t, c = time.perf_counter(), time.process_time()
        br = follow_orbits(p, points=pts, **kw)
        runs.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    el = min(runs)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; runs "
          f"{', '.join(f'{r:.3f}' for r in runs)} s wall, {', '.join(f'{r:.3f}' for r in cpus)} s CPU")
    print(f"continuation: {len(br)} orbits (status {br.status}), {len(br.indices('fold'))} folds, "
          f"{br.n_integrations} integrations, {br.n_rhs} RHS evaluations")
    print(f"  time {el:.3f} s = {1e3 * el / len(br):.2f} ms per orbit (target: 200 orbits with Floquet <= 1 s)")
    # scipy baseline on 5 branch points
    idx = np.linspace(0, len(br) - 1, 5).astype(int)
    t = time.perf_counter()
    gaps = []
    for i in idx:
        P = p.with_values(Omega1=float(br.lam[i]))
        x0 = br.x0[i] + 1e-6  # a perturbed start, as from the neighbour
        x, mu = scipy_shoot(P, "centered", x0, 2 * math.pi / br.lam[i], opts.rtol, opts.atol)
        gaps.append(np.max(np.abs(x - br.x0[i])))
    el_sp = (time.perf_counter() - t) / len(idx)
    print(f"scipy shooting baseline: {1e3 * el_sp:.1f} ms per orbit (measured on {len(idx)} points, same tolerances; "
          f"max |x_scipy - x| = {max(gaps):.2e})")
    print(f"  extrapolated 200-orbit baseline {200 * el_sp:.1f} s; ratio baseline/compiled per orbit = "
          f"{el_sp / (el / len(br)):.0f}x")


if __name__ == "__main__":
    main()
