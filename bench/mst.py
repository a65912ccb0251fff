"""Benchmark of the multiple-scales engine (issue 3), with ratios against the full equations.

* 5000-point MST time solution (target <= 10 ms) vs ``pendabsorb.simulate`` of the same request;
* 400-point MST resonance curve with stability (target <= 50 ms) vs the full equations'
  periodic-orbit branch (``orbits.resonance_rows``, timed on fewer points, per point);
* cold derivation of the largest case in a fresh interpreter (target <= 60 s).

Every timing is taken after a warm-up (numba caches loaded) as the median of repeats.
Run: ``python bench/mst.py [--no-derive]``
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

from pendabsorb import Parameters, simulate
from pendabsorb.perturbation import resonance_curve, solve

BEST = {}


def median_time(fn, repeats=9):
    """Median of repeats after one warm-up call; the best time is kept in BEST (shared machine)."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    BEST[fn] = min(ts)
    return statistics.median(ts)


def main(argv):
    base = Parameters.preset("primary", "centered")
    s = base.scaled
    p = base.with_values(eps=0.05, **{k: getattr(s, k) for k in ("c1_hat", "c2_hat", "f_hat", "gamma0", "xi0")})

    f_mst = lambda: solve(p, model="centered", resonance="primary", t_end=100.0, points=5000)  # noqa: E731
    f_num = lambda: simulate(p, model="centered", t_end=100.0, points=5000, rtol=1e-9, atol=1e-11)  # noqa: E731
    t_mst, t_num = median_time(f_mst), median_time(f_num)
    print(f"time solution, 5000 points on [0, 100] s: MST median {1e3 * t_mst:.2f} ms, best {1e3 * BEST[f_mst]:.2f} ms "
          f"(target <= 10 ms); full equations median {1e3 * t_num:.2f} ms; ratio full/MST = {t_num / t_mst:.2f}")

    def curve():
        return resonance_curve(p, model="centered", resonance="primary", vary="sigma1", start=-4, stop=4, points=400)

    c = curve()
    n_pts = sum(len(b.values) for b in c.branches)
    t_curve = median_time(curve)
    print(f"resonance curve, 400 requested points ({n_pts} on {len(c.branches)} branch(es), stability + "
          f"Routh-Hurwitz at each): MST median {1e3 * t_curve:.1f} ms, best {1e3 * BEST[curve]:.1f} ms "
          f"(target <= 50 ms)")
    try:
        from pendabsorb.orbits import resonance_rows

        w1 = p.omega_linear("centered")[0]
        lo, hi = w1 - 4 * p.eps**2, w1 + 4 * p.eps**2
        npts = 40
        t0 = time.perf_counter()
        rows = resonance_rows(p, model="centered", vary="Omega1", start=lo, stop=hi, points=npts, method="orbits")
        t_orb = time.perf_counter() - t0
        per = t_orb / max(len(rows), 1)
        print(f"  full equations (periodic-orbit continuation, {len(rows)} points): {1e3 * t_orb:.0f} ms, "
              f"{1e3 * per:.1f} ms/point -> about {400 * per:.1f} s for 400 points; "
              f"ratio full/MST = {400 * per / t_curve:.0f}")
    except ImportError as exc:  # pragma: no cover
        print(f"  (orbits not available: {exc})")

    if "--no-derive" not in argv:
        code = ("import time; t=time.perf_counter(); from pendabsorb.perturbation import codegen; "
                "codegen.generate('exact', 'pivot-absorber,internal-2to1'); print(time.perf_counter()-t)")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        print(f"cold derivation (exact, pivot-absorber,internal-2to1, fresh interpreter): {float(out.stdout):.1f} s "
              f"(target <= 60 s)")



if __name__ == "__main__":
    main(sys.argv[1:])
