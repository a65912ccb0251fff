"""Benchmark of the multiple-scales engine (docs/benchmarks.md), with ratios against the full equations.

* 5000-point MST time solution (target <= 10 ms) vs ``pendabsorb.simulate`` of the same request;
* 400-point MST resonance curve with stability (target <= 50 ms) vs the full equations'
  periodic-orbit branch (``orbits.resonance_rows``, timed on fewer points, per point);
* 400-point MST curves with every branch (branch points, switching, global search) and
  stability (target <= 100 ms), as a ratio against the single-branch curve of before;
* ``--validity``: the MST-vs-full-equation amplitude error against a1 behind the validity range.
* cold derivation of the largest case in a fresh interpreter (target <= 60 s).

* the dashboard's default view (``LabState()``: t = 0..200 s, 5000 samples): one service run
  and one ``solve()``.
* ``--orders``: orders 3, 4, 5 in the same run (400-point curve, 5000-point solution; ratios
  against order 3, wall and CPU time); ``--orders --derive``: also cold order-4 and order-5
  derivations of the largest case (target <= 60 s and <= 300 s).
* ``--against REV``: the same run on commit REV's tree first, then on this one (before/after
  in one session).

Every timing is taken after a warm-up (numba caches loaded) as the median of repeats (the
default view: best of interleaved rounds).

Run: ``python bench/mst.py [--no-derive] [--view-only] [--branches] [--validity] [--orders [--derive]]
[--against REV]``
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import numpy as np

from pendabsorb import Parameters, simulate
from pendabsorb.perturbation import resonance_curve, solve

BEST = {}


CPU = {}


def median_time(fn, repeats=9):
    """Median of repeats after one warm-up call; the best time is kept in BEST and the median
    process CPU time in CPU (on a shared machine wall time also counts the other processes' turns)."""
    fn()
    ts, cs = [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    BEST[fn] = min(ts)
    CPU[fn] = statistics.median(cs)
    return statistics.median(ts)


# ---- the dashboard's default view ----------------------------------------------------------------
# Before/after comparisons run this script on another commit's tree in the same session
# (``--against REV``), not on a frozen copy of old code kept here.


def default_view(rounds=7, repeats=5):
    """ms per service run and per solve() of the dashboard's default view (best of interleaved rounds)."""
    from pendabsorb.service import RunRequest, ServiceOptions, SimulationService
    from pendabsorb.ui.state import LabState

    s = LabState()
    p, model, resonance = s.to_parameters(), s.model, s.resonance
    req = RunRequest(p, model=model, resonance=resonance)
    t = req.t
    fns = {"run": lambda: SimulationService(ServiceOptions(cache_size=0)).run(req),
           "solve": lambda: solve(p, model=model, resonance=resonance, t=t)}
    for f in fns.values():  # warm-up: numba caches
        f()
    best = {k: np.inf for k in fns}
    for _ in range(rounds):  # interleaved rounds, best of all: the machine is shared
        for k, f in fns.items():
            for _ in range(repeats):
                t0 = time.perf_counter()
                f()
                best[k] = min(best[k], time.perf_counter() - t0)
    print(f"dashboard default view ({model}, {resonance}, t = 0..{req.t_end:g} s, {req.points} samples; "
          f"best of {rounds * repeats}, interleaved): service run (full equations + MST) {1e3 * best['run']:.2f} ms, "
          f"MST solve() on the grid {1e3 * best['solve']:.2f} ms")


def against(rev: str, args: list) -> None:
    """Run this benchmark with ``args`` on the tree of commit ``rev`` (its ``src`` extracted to a
    temporary folder, its own numba cache), then on this one: both figures in one session."""
    import os
    import tempfile

    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory(prefix="pendabsorb-bench-") as tmp:
        subprocess.run(f"git -C {repo} archive {rev} src | tar -x -C {tmp}", shell=True, check=True)
        for label, path in ((rev, os.path.join(tmp, "src")), ("this tree", os.path.join(repo, "src"))):
            print(f"== {label} (load average {open('/proc/loadavg').read().split()[:3]})", flush=True)
            env = dict(os.environ, PYTHONPATH=path)
            subprocess.run([sys.executable, os.path.abspath(__file__), *args], env=env, check=True)


def all_branches():
    """400-point MST curves with every branch (switching at branch points, global search) and
    stability, against the single-branch curve of before (seeds at the ends and three interior
    values, no switching, no search) in the same process."""
    from pendabsorb.perturbation.cases import get_case
    from pendabsorb.perturbation.curves import _curve_compiled

    cases = [("1:1 absorber, f_hat = 5, sigma1 in [-4, 4]", "internal-1to1", "primary,internal-1to1", 5.0, "sigma1",
              -4.0, 4.0),
             ("1:1 absorber, f_hat = 6 (oracle case), Omega1/omega1 in [0.99916, 0.99964]", "internal-1to1",
              "primary,internal-1to1", 6.0, "Omega1", 0.99916, 0.99964),
             ("2:1, f_hat = 1 (oracle case), Omega1/omega1 in [0.994, 1.006]", "internal-2to1",
              "primary,internal-2to1", 1.0, "Omega1", 0.994, 1.006)]
    for label, preset, res, fh, vary, a, b in cases:
        p = Parameters.preset(preset, "centered").with_values(eps=0.05, c1_hat=0.5, c2_hat=0.5, f_hat=fh)
        if vary == "Omega1":
            w1 = p.omega_linear("centered")[0]
            a, b = a * w1, b * w1
        case = get_case("centered", res)

        def full(p=p, case=case, vary=vary, a=a, b=b):
            return _curve_compiled(case, p, vary, a, b, 400, 2)

        def single(p=p, case=case, vary=vary, a=a, b=b):
            return _curve_compiled(case, p, vary, a, b, 400, 0, 5)

        c = full()
        t_full, t_single = median_time(full), median_time(single)
        print(f"resonance curve with all branches, {label}: {len(c.branches)} branches, "
              f"{len(c.branch_points)} branch points, {c.counts['points']} points; median {1e3 * t_full:.1f} ms, "
              f"best {1e3 * BEST[full]:.1f} ms (target <= 100 ms); single-branch curve of before (depth 0, 5 seed "
              f"values) median {1e3 * t_single:.1f} ms: ratio {t_full / t_single:.2f}")


def validity(n_per_branch=12):
    """The measurement behind ``steady.AMPLITUDE_RANGE``: MST steady states against periodic orbits
    of the full equations (shooting from the MST state) at the same Omega, pivot-pendulum preset,
    eps = 0.05, along the stable branches, points within 0.3 eps^2 of a fold left out."""
    from pendabsorb.dynamics.orbits import periodic_orbit
    from pendabsorb.perturbation.cases import get_case
    from pendabsorb.perturbation.solution import evaluate, series_at

    for model, b_hat, lo, hi in (("centered", 4.0, -4.0, 12.0), ("exact", 1.0, -12.0, 6.0)):
        p = Parameters.preset("pivot", model).with_values(eps=0.05, b_hat=b_hat)
        w1 = p.omega_linear(model)[0]
        e2 = p.eps**2
        c = resonance_curve(p, model=model, resonance="pivot-pendulum", vary="Omega", start=w1 + lo * e2,
                            stop=w1 + hi * e2, points=400)
        case = get_case(model, "pivot-pendulum")
        print(f"validity: {model}, pivot preset, b_hat = {b_hat}, eps = 0.05")
        for b in c.branches:
            folds = [b.values[i] for i, lab in enumerate(b.labels) if lab == "fold"]
            idx = [i for i in range(len(b.values)) if b.stable[i] and b.a1[i] > 0.5
                   and all(abs(b.values[i] - f) > 0.3 * e2 for f in folds)]
            for i in idx[::max(1, len(idx) // n_per_branch)]:
                q = p.with_values(Omega=float(b.values[i]))
                y = series_at(evaluate(case, q), np.array([0.0]), b.x[i][None, :])[:, 0]
                x0 = [q.eps * y[0], q.eps * y[1], q.u_s(model) + q.eps * y[2], q.eps * y[3]]
                orb = periodic_orbit(q, model=model, x0=x0)
                if orb.status == "failed":
                    continue
                full = orb.stats["phi_amp"]
                if abs(b.phi_amp[i] - full) > 0.3 * full:
                    print(f"  a1 = {b.a1[i]:.3f}: shooting from the MST state converged to another orbit "
                          f"(phi_amp {full:.3g}); not compared")
                    continue
                print(f"  a1 = {b.a1[i]:.3f}  sigma2 = {(b.values[i] - w1) / e2:+6.2f}  phi_amp MST {b.phi_amp[i]:.5g}"
                      f"  full {full:.5g}  error {100 * (b.phi_amp[i] - full) / full:+.2f} %  (full stable: "
                      f"{orb.stable})")


def orders(derive_cases=()):
    """Orders 3, 4, 5 in one run: 400-point resonance curve and 5000-point time solution (warm,
    committed modules of centered/primary), ratios against order 3; optionally cold derivations."""
    from pendabsorb.model.presets import preset
    from pendabsorb.perturbation.cases import get_case

    p = preset("primary", "centered", eps=0.05)
    base = {}
    for n in (3, 4, 5):
        case = get_case("centered", "primary", None, n)

        def curve(n=n):
            return resonance_curve(p, model="centered", resonance="primary", vary="sigma1", start=-4, stop=4,
                                   points=400, order=n)

        def sol(n=n):
            return solve(p, model="centered", resonance="primary", t_end=100.0, points=5000, order=n)

        curve(), sol()
        tc, ts = median_time(curve), median_time(sol)
        base.setdefault("c", tc)
        base.setdefault("s", ts)
        base.setdefault("cc", CPU[curve])
        print(f"order {n} ({case.source}, {len(case.MOD_AMP)} modulation terms, {len(case.SER_VAR)} series terms): "
              f"curve of 400 points median {1e3 * tc:.1f} ms (x{tc / base['c']:.2f} of order 3; target at order 5 "
              f"<= 100 ms; best {1e3 * BEST[curve]:.1f} ms, CPU {1e3 * CPU[curve]:.1f} ms, "
              f"x{CPU[curve] / base['cc']:.2f}), time solution 5000 points {1e3 * ts:.1f} ms (x{ts / base['s']:.2f})")
    for model, res, n in derive_cases:
        code = ("import time; t=time.perf_counter(); from pendabsorb.perturbation import codegen; "
                f"codegen.generate({model!r}, {res!r}, order={n}); print(time.perf_counter()-t)")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        print(f"cold derivation ({model}, {res}, order {n}, fresh interpreter): {float(out.stdout):.1f} s "
              f"(target <= {60 if n == 4 else 300} s)")


def main(argv):
    if "--against" in argv:
        k = argv.index("--against")
        against(argv[k + 1], argv[:k] + argv[k + 2:])
        return
    if "--orders" in argv:
        big = [("exact", "pivot-absorber,internal-2to1", n) for n in (4, 5)] if "--derive" in argv else []
        orders(big)
        return
    if "--validity" in argv:
        validity()
        return
    if "--branches" in argv:
        all_branches()
        return
    default_view()
    if "--view-only" in argv:
        return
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
    all_branches()
    try:
        from pendabsorb.dynamics.orbits import resonance_rows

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
