"""Benchmark: an up+down settled sweep, compiled engine vs a loop of scipy ``solve_ivp`` calls.

Both engines run the same algorithm (``pendabsorb.sweeps``): the same chunks of forcing periods,
the same stroboscopic settle criterion, the same tolerances; ``engine="scipy"`` integrates each
chunk with ``solve_ivp(method="DOP853")`` on the plain-Python ``models.rhs_python``.  The scipy
sweep is far too slow to run in full (minutes per point at light damping), so it is measured on
the first points of the up sweep and the ratio is taken on exactly that work; the full-sweep
baseline is extrapolated per point from it.

Run: ``python bench/sweep.py [points]`` (default 25 values, up and down = 50 settled points).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from pendabsorb.presets import preset
from pendabsorb.sweeps import SweepOptions, sweep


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
    # same work on both engines: the first n_scipy points of the up sweep
    sub = vals[:n_scipy]
    t = time.perf_counter()
    rc = sweep(p, model="centered", vary="Omega1", values=sub, direction="up", options=opts)
    el_c = time.perf_counter() - t
    t = time.perf_counter()
    rs = sweep(p, model="centered", vary="Omega1", values=sub, direction="up",
               options=SweepOptions(engine="scipy"))
    el_s = time.perf_counter() - t
    same = np.max(np.abs(rc.up.phi_amp / rs.up.phi_amp - 1))
    print(f"same {n_scipy} points: compiled {el_c:.2f} s, scipy solve_ivp loop {el_s:.1f} s "
          f"(periods {rc.up.periods.tolist()} vs {rs.up.periods.tolist()}, amplitudes agree to {same:.1e})")
    print(f"  speed-up on identical work: {el_s / el_c:.0f}x (target >= 100x)")
    print(f"  extrapolated scipy up+down sweep: {el_s / n_scipy * n / 60:.1f} min vs compiled {el:.1f} s "
          f"(per-point extrapolation)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 25)
