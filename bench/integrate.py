"""Benchmark: the compiled DOP853 against scipy's solve_ivp(DOP853) on the same problem.

Run as ``python bench/integrate.py [--preset NAME] [--model MODEL] [--t-end T] [--repeats N]``.

In one process, the same problem (a preset, t = 0..500 s, the same rtol/atol, the same uniform
output grid) is integrated by

* ours: :func:`pendabsorb.simulate` (numba DOP853, compiled RHS), and
* the baseline: ``scipy.integrate.solve_ivp(method="DOP853")`` on the plain-Python RHS
  :func:`pendabsorb.model.equations.rhs_python`;

and it prints both wall times (best of several repeats), their ratio, both max errors against
an rtol = 1e-13 reference (scipy, so the reference owes nothing to our code), the RHS counts,
and the floor: n_rhs x the cost of one compiled RHS evaluation timed in a jitted loop.

Then, in fresh subprocesses with a warm numba cache: ``import pendabsorb`` + first
``simulate`` call, and the wall time of
``pendabsorb simulate --preset primary --t-end 200 --out /tmp/x.csv``.

Targets (docs/benchmarks.md): ours >= 100x faster at equal or smaller error; warm-cache CLI <= 2 s.
Timings are printed, never asserted (they depend on the machine and its load).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from pendabsorb import Parameters, simulate
from pendabsorb.integrate import MAX_STEPS_DEFAULT, PHI_MAX, Y_MAX, guard_numba_cache, samples, stepper
from pendabsorb.integrate.kernel import _dop853_impl
from pendabsorb.model import equations as models


@njit(cache=True)
def _rhs_loop(model, y, p, n, chained, dy):
    """n compiled RHS evaluations at moving t (so nothing is hoisted out of the loop).

    ``chained``: each evaluation's input depends on the previous output, as RK stages do
    (latency-bound); otherwise the evaluations are independent (throughput-bound).
    """
    acc = 0.0
    for k in range(n):
        if chained:
            y[0] += 1e-12 * dy[1]
        models.rhs(model, 1e-3 * k, y, p, dy)
        acc += dy[1] + dy[3]
    return acc


# the loop inlines models.rhs: recompile it when models.py changes (see guard_numba_cache)
guard_numba_cache([_rhs_loop], [models.__file__], "bench-integrate.models-stamp")


def rhs_cost(model_id: int, y0: np.ndarray, p: np.ndarray, chained: bool, n: int = 100_000,
             repeats: int = 10) -> float:
    """Seconds per compiled RHS evaluation (best of ``repeats`` loops of ``n``; short loops, so
    the best of them dodges other jobs' bursts on a shared machine)."""
    y, dy = y0.copy(), np.zeros_like(y0)
    _rhs_loop(model_id, y, p, 10, chained, dy)  # compile / load
    best = np.inf
    for _ in range(repeats):
        y = y0.copy()
        t0 = time.perf_counter()
        _rhs_loop(model_id, y, p, n, chained, dy)
        best = min(best, time.perf_counter() - t0)
    return best / n


def best_of(fn, repeats: int):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run_child(cmd: list[str]) -> tuple[float, float, str]:
    """(wall s, child CPU user+sys s, stdout) of one fresh process.

    The CPU time is printed beside the wall time because on a shared machine the wall time
    also measures everyone else's load.
    """
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, res.stdout.strip()


def fresh_process(cmd: list[str], repeats: int = 3) -> list[tuple[float, float, str]]:
    """:func:`run_child` ``repeats`` times after one warm-up run (which fills the numba cache)."""
    run_child(cmd)
    return [run_child(cmd) for _ in range(repeats)]


def chunked_overhead(params, model, args, first_chunk: int = 500, chunk: int = 2500, rounds: int = 7):
    """The service's chunked run (t = 0..200 s, 5000 samples, chunks of 500 + 2500 + 2000) through
    ``simulate`` per chunk (the first baseline), ``integrate.samples`` per chunk (the second) and
    the resumable ``integrate.stepper`` (what the service does now: no restart per chunk), against
    the bare kernel re-entered on the same chunks (the floor of a restarting run)."""
    t_all = np.linspace(0.0, 200.0, 5000)
    bounds = [0, first_chunk]
    while bounds[-1] < t_all.size:
        bounds.append(min(t_all.size, bounds[-1] + chunk))
    segs = [t_all[max(a - 1, 0):b] for a, b in zip(bounds[:-1], bounds[1:])]
    mid, pk = models.MODEL_ID[model], models.pack(params, model)

    def via_simulate():
        y = None
        for seg in segs:
            kw = dict(model=model, t_end=float(seg[-1]), points=int(seg.size), rtol=args.rtol, atol=args.atol)
            if y is not None:
                kw.update(y0=y, t_start=float(seg[0]))
            tr = simulate(params, **kw)
            y = np.column_stack([tr.phi, tr.dphi, tr.u, tr.du])[-1].copy()

    def via_samples():
        y = None
        for seg in segs:
            Y, _, _ = samples(params, model, seg, y, rtol=args.rtol, atol=args.atol)
            y = Y[-1].copy()

    def via_stepper():
        st = stepper(params, model, 0.0, float(t_all[-1]), rtol=args.rtol, atol=args.atol)
        for a, b in zip(bounds[:-1], bounds[1:]):
            st.step(t_all[a:b])

    def kernel():
        y = models.initial_state(params, model)
        for seg in segs:
            Y = np.full((seg.size, 4), np.nan)
            _dop853_impl(mid, y, pk, seg, args.rtol, args.atol, MAX_STEPS_DEFAULT, PHI_MAX, Y_MAX, 0.0, Y)
            y = Y[-1].copy()

    fns = {"simulate per chunk": via_simulate, "samples per chunk": via_samples, "stepper": via_stepper,
           "kernel only": kernel}
    best = {k: np.inf for k in fns}
    for _ in range(rounds):  # interleaved, best of all: the machine is shared
        for k, f in fns.items():
            b, _ = best_of(f, 5)
            best[k] = min(best[k], b)
    floor = best["kernel only"]
    print(f"service-style chunked run ({len(segs)} chunks, t = 0..200 s, 5000 samples), best of {5 * rounds}:")
    for k in ("simulate per chunk", "samples per chunk", "stepper"):
        print(f"  {k:20s} {1e3 * best[k]:7.3f} ms = kernel + {1e3 * (best[k] - floor):6.3f} ms of Python")
    print(f"  {'kernel only':20s} {1e3 * floor:7.3f} ms;  ratio simulate/samples = "
          f"{best['simulate per chunk'] / best['samples per chunk']:.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="primary")
    ap.add_argument("--model", default="centered")
    ap.add_argument("--t-end", type=float, default=500.0)
    ap.add_argument("--points", type=int, default=5001)
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--atol", type=float, default=1e-11)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--scipy-repeats", type=int, default=4)
    args = ap.parse_args(argv)

    params = Parameters.preset(args.preset, args.model)
    model = args.model
    y0 = models.initial_state(params, model)
    kw = dict(model=model, t_end=args.t_end, points=args.points, rtol=args.rtol, atol=args.atol)
    t_eval = np.linspace(0.0, args.t_end, args.points)
    fun = models.rhs_python(params, model)
    print(f"problem: preset {args.preset!r}, model {model!r}, t = 0..{args.t_end:g} s, {args.points} samples, "
          f"rtol = {args.rtol:g}, atol = {args.atol:g}")

    t0 = time.perf_counter()
    simulate(params, **kw)
    print(f"first call in this process (compile or cache load): {time.perf_counter() - t0:.3f} s")

    # interleaved rounds: on a shared machine (2 cores, others' jobs) load comes and goes, and
    # best-of over rounds spread across the whole measurement compares like with like
    mid, pk = models.MODEL_ID[model], models.pack(params, model)
    t_ours, t_scipy, ratios = np.inf, np.inf, []
    cost, cost_chained, floor_ratios = np.inf, np.inf, []
    for _ in range(args.scipy_repeats):
        t_o, traj = best_of(lambda: simulate(params, **kw), args.repeats)
        c = rhs_cost(mid, y0, pk, chained=False)
        t_s, sol = best_of(lambda: solve_ivp(fun, (0.0, args.t_end), y0, method="DOP853", rtol=args.rtol,
                                             atol=args.atol, t_eval=t_eval), 1)
        cost_chained = min(cost_chained, rhs_cost(mid, y0, pk, chained=True))
        t_o2, _ = best_of(lambda: simulate(params, **kw), args.repeats)
        c = min(c, rhs_cost(mid, y0, pk, chained=False))
        t_o = min(t_o, t_o2)
        ratios.append(t_s / t_o)
        floor_ratios.append(t_o / (traj.n_rhs * c))
        t_ours, t_scipy, cost = min(t_ours, t_o), min(t_s, t_scipy), min(cost, c)
    t0 = time.perf_counter()
    ref = solve_ivp(fun, (0.0, args.t_end), y0, method="DOP853", rtol=1e-13, atol=1e-15, t_eval=t_eval)
    t_ref = time.perf_counter() - t0
    Yours = np.column_stack([traj.phi, traj.dphi, traj.u, traj.du])
    err_ours = np.max(np.abs(Yours - ref.y.T))
    err_scipy = np.max(np.abs(sol.y.T - ref.y.T))
    err_between = np.max(np.abs(Yours - sol.y.T))

    floor = traj.n_rhs * cost

    print()
    print(f"{'':28s}{'ours (numba)':>16s}{'scipy DOP853':>16s}")
    print(f"{'wall time (best) [s]':28s}{t_ours:16.5f}{t_scipy:16.5f}   "
          f"(best of {2 * args.repeats * args.scipy_repeats} / {args.scipy_repeats}, interleaved)")
    print(f"{'max error vs rtol=1e-13 ref':28s}{err_ours:16.3e}{err_scipy:16.3e}   (ref took {t_ref:.1f} s)")
    print(f"{'RHS evaluations':28s}{traj.n_rhs:16d}{sol.nfev:16d}")
    print(f"{'accepted / rejected steps':28s}{traj.n_accepted:>9d}/{traj.n_rejected:<6d}"
          f"{'':>3s}(scipy t_eval run: nfev only)")
    print(f"max |ours - scipy| at equal tolerance: {err_between:.3e}")
    print(f"speed ratio scipy/ours: {t_scipy / t_ours:.1f}x best/best; per interleaved round "
          f"{', '.join(f'{r:.0f}x' for r in ratios)}   (target >= 100x at equal or smaller error; "
          f"error ratio ours/scipy = {err_ours / err_scipy:.3g})")
    print(f"floor: {traj.n_rhs} RHS x {cost * 1e9:.1f} ns (independent evaluations in a jitted loop) = "
          f"{floor * 1e3:.3f} ms; ours = {t_ours * 1e3:.3f} ms = {t_ours / floor:.2f}x the floor "
          f"(per round {', '.join(f'{r:.2f}x' for r in floor_ratios)})")
    print(f"       (chained evaluations, as RK stages are: {cost_chained * 1e9:.1f} ns each -> "
          f"{traj.n_rhs * cost_chained * 1e3:.3f} ms, ours = {t_ours / (traj.n_rhs * cost_chained):.2f}x)")

    print()
    chunked_overhead(params, model, args)

    print()
    code = ("import time; t0 = time.perf_counter(); import pendabsorb; t1 = time.perf_counter(); "
            "p = pendabsorb.Parameters(phi0=0.3, F=0.05, Omega1=2.5); t2 = time.perf_counter(); "
            "tr = pendabsorb.simulate(p, t_end=200.0); t3 = time.perf_counter(); "
            "print(f'{t1 - t0:.3f} {t3 - t2:.3f} ' + tr.status)")
    print(f"load average now: {' '.join(f'{v:.2f}' for v in os.getloadavg())} ({os.cpu_count()} cores)")
    for wall, cpu, out in fresh_process([sys.executable, "-c", code]):
        imp, call, status = out.split()
        print(f"fresh process, warm cache: import pendabsorb {float(imp):.3f} s + first simulate {float(call):.3f} s "
              f"({status}); process wall {wall:.3f} s, CPU {cpu:.3f} s")
    exe = shutil.which("pendabsorb")
    out_csv = os.path.join(tempfile.gettempdir(), "x.csv")
    cmd = ([exe] if exe else [sys.executable, "-m", "pendabsorb.cli"]) + [
        "simulate", "--preset", "primary", "--t-end", "200", "--out", out_csv]
    runs = fresh_process(cmd)
    walls = [w for w, _, _ in runs]
    print(f"`pendabsorb {' '.join(cmd[1:])}`: wall {min(walls):.3f} s best, {max(walls):.3f} s worst of "
          f"{len(walls)}, CPU {min(c for _, c, _ in runs):.3f} s best (target <= 2 s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
