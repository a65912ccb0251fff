"""Benchmark: an up+down settled sweep, compiled engine vs a loop of scipy ``solve_ivp`` calls.

Both engines run the same algorithm (``pendabsorb.dynamics.sweeps``): the same chunks of forcing periods,
the same stroboscopic settle criterion, the same tolerances; ``engine="scipy"`` integrates each
chunk with ``solve_ivp(method="DOP853")`` on the plain-Python ``models.rhs_python``.  The scipy
sweep is far too slow to run in full (minutes per point at light damping), so it is measured on
the first points of the up sweep and the ratio is taken on exactly that work; the full-sweep
baseline is extrapolated per point from it.

Run: ``python bench/sweep.py [points]`` (default 25 values, up and down = 50 settled points).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from pendabsorb.dynamics.sweeps import SweepOptions, settle, sweep
from pendabsorb.model.presets import preset


def main(n_values: int = 25, n_scipy: int = 2):
    p = preset("primary", "centered", eps=0.05)
    w1 = p.Omega1
    vals = w1 * np.linspace(0.995, 1.005, n_values)
    opts = SweepOptions()
    sweep(p, model="centered", vary="Omega1", values=vals[:2], direction="up",
          options=SweepOptions(max_periods=40))  # warm-up: JIT cache load
    t = time.perf_counter()
    res = sweep(p, model="centered", vary="Omega1", values=vals, direction="both", options=opts)
    el = time.perf_counter() - t
    n = res.n_points
    per = np.concatenate([res.up.periods, res.down.periods])
    T = 2 * np.pi / w1
    print(f"compiled up+down sweep: {n} points, {el:.2f} s ({el / n:.3f} s/point); {res.message}")
    print(f"  periods to settle: median {np.median(per):.0f} (~{np.median(per) * T:.0f} s of simulated time), "
          f"max {np.max(per)}; eps = {p.eps}, c1 = {p.reduced.c1:.3g} 1/s")
    gap = np.nanmax(np.abs(res.up.phi_amp - res.down.phi_amp[::-1]))
    print(f"  up/down max |gap| = {gap:.4g} rad; largest up step {np.max(np.abs(np.diff(res.up.phi_amp))):.4g} rad")
    # same work on both engines: the first n_scipy points of the up sweep, each settled from the
    # state the up sweep had there; compiled runs before and after each scipy run (shared machine:
    # the ratio uses the median of the compiled runs around it)
    ratios, cpu_ratios, el_s_tot = [], [], 0.0
    states = [None] + [res.up.states[k] for k in range(n_scipy - 1)]
    for k in range(n_scipy):
        P = p.with_values(Omega1=float(vals[k]))
        tc, cc = [], []
        for _ in range(3):
            t, c = time.perf_counter(), time.process_time()
            a = settle(P, model="centered", y0=states[k], options=opts)
            tc.append(time.perf_counter() - t)
            cc.append(time.process_time() - c)
        t, c = time.perf_counter(), time.process_time()
        b = settle(P, model="centered", y0=states[k], options=SweepOptions(engine="scipy"))
        el_s, cpu_s = time.perf_counter() - t, time.process_time() - c
        for _ in range(2):
            t, c = time.perf_counter(), time.process_time()
            settle(P, model="centered", y0=states[k], options=opts)
            tc.append(time.perf_counter() - t)
            cc.append(time.process_time() - c)
        el_s_tot += el_s
        ratios.append(el_s / float(np.median(tc)))
        cpu_ratios.append(cpu_s / float(np.median(cc)))
        print(f"point {k}: {a['periods']} periods (scipy {b['periods']}), amplitudes agree to "
              f"{abs(a['phi_amp'] / b['phi_amp'] - 1):.1e}; compiled median {np.median(tc):.3f} s wall "
              f"(runs {', '.join(f'{v:.3f}' for v in tc)}), {np.median(cc):.3f} s CPU; scipy {el_s:.1f} s wall, "
              f"{cpu_s:.1f} s CPU: {ratios[-1]:.0f}x wall, {cpu_ratios[-1]:.0f}x CPU "
              f"(load average {os.getloadavg()[0]:.1f})")
    print(f"  speed-up on identical work: {np.median(ratios):.0f}x wall-clock, {np.median(cpu_ratios):.0f}x process "
          f"CPU time (median per point; target >= 100x; CPU time is the robust one on a shared machine)")
    print(f"  extrapolated scipy up+down sweep: {el_s_tot / n_scipy * n / 60:.1f} min vs compiled {el:.1f} s "
          f"(per-point extrapolation: {el_s_tot / n_scipy * n / el:.0f}x)")

if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 25)
