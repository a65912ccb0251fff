"""Benchmark of the multiple-scales engine (docs/benchmarks.md), with ratios against the full equations.

* 5000-point MST time solution (target <= 10 ms) vs ``pendabsorb.simulate`` of the same request;
* 400-point MST resonance curve with stability (target <= 50 ms) vs the full equations'
  periodic-orbit branch (``orbits.resonance_rows``, timed on fewer points, per point);
* 400-point MST curves with every branch (branch points, switching, global search) and
  stability (target <= 100 ms), as a ratio against the single-branch curve of before;
* ``--validity``: the MST-vs-full-equation amplitude error against a1 behind the validity range.
* cold derivation of the largest case in a fresh interpreter (target <= 60 s).

* the dashboard's default view (``LabState()``: t = 0..200 s, 5000 samples): one service run
  and one ``solve()``, against a frozen copy of the code path before the solve-once rework.

Every timing is taken after a warm-up (numba caches loaded) as the median of repeats (the
default-view comparison: best of interleaved rounds).
* ``--orders``: orders 3, 4, 5 in the same run (400-point curve, 5000-point solution; ratios
  against order 3); ``--orders --derive``: also cold order-4 and order-5 derivations of the
  largest case (target <= 60 s and <= 300 s).

Run: ``python bench/mst.py [--no-derive] [--view-only] [--branches] [--validity] [--orders [--derive]]``
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import numpy as np
from numba import njit

from pendabsorb import Parameters, simulate
from pendabsorb.model import equations as models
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


# ---- the dashboard's default view: service run and solve(), against the engine before the rework --
# A frozen copy of the pre-change code path (perturbation engine as of commit 560a4d5, the
# service's chunk loop through simulate()), so "before" and "after" run in one process on the
# same load.  The kernels are copied verbatim (numba does not inline calls between cache=True
# dispatchers, which was part of their cost); only the names changed.


@njit(cache=True)
def _old_pw(z, k):
    r = 1.0 + 0.0j
    for _ in range(k):
        r *= z
    return r


@njit(cache=True)
def _old_m4(z0, z1, z2, z3, mono, k):
    return _old_pw(z0, mono[k, 0]) * _old_pw(z1, mono[k, 1]) * _old_pw(z2, mono[k, 2]) * _old_pw(z3, mono[k, 3])


@njit(cache=True)
def _old_mod_rhs(x, modc, amp, mono, lam, out):
    B1 = x[0] + 1j * x[1]
    B2 = x[2] + 1j * x[3]
    c1 = B1.conjugate()
    c2 = B2.conjugate()
    F1 = -1j * lam[0] * B1
    F2 = -1j * lam[1] * B2
    for k in range(modc.shape[0]):
        v = modc[k] * _old_m4(B1, c1, B2, c2, mono, k)
        if amp[k] == 0:
            F1 += v
        else:
            F2 += v
    out[0], out[1], out[2], out[3] = F1.real, F1.imag, F2.real, F2.imag


@njit(cache=True)
def _old_rk4_step(x, h, modc, amp, mono, lam, k1, k2, k3, k4, tmp):
    _old_mod_rhs(x, modc, amp, mono, lam, k1)
    for q in range(4):
        tmp[q] = x[q] + 0.5 * h * k1[q]
    _old_mod_rhs(tmp, modc, amp, mono, lam, k2)
    for q in range(4):
        tmp[q] = x[q] + 0.5 * h * k2[q]
    _old_mod_rhs(tmp, modc, amp, mono, lam, k3)
    for q in range(4):
        tmp[q] = x[q] + h * k3[q]
    _old_mod_rhs(tmp, modc, amp, mono, lam, k4)
    for q in range(4):
        x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])


@njit(cache=True)
def _old_integrate_rk4(tgrid, x0, modc, amp, mono, lam, hmax, out):
    T = tgrid[tgrid.shape[0] - 1]
    n = max(1, int(np.ceil(T / hmax))) if T > 0 else 1
    h = T / n if T > 0 else 0.0
    xs = np.empty((n + 1, 4))
    fs = np.empty((n + 1, 4))
    x = x0.copy()
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    for q in range(4):
        xs[0, q] = x[q]
    _old_mod_rhs(x, modc, amp, mono, lam, k1)
    for q in range(4):
        fs[0, q] = k1[q]
    for i in range(n):
        _old_rk4_step(x, h, modc, amp, mono, lam, k1, k2, k3, k4, tmp)
        _old_mod_rhs(x, modc, amp, mono, lam, k1)
        for q in range(4):
            xs[i + 1, q] = x[q]
            fs[i + 1, q] = k1[q]
    for j in range(tgrid.shape[0]):
        tj = tgrid[j]
        if h == 0.0:
            for q in range(4):
                out[j, q] = xs[0, q]
            continue
        i = int(tj / h)
        if i >= n:
            i = n - 1
        s = (tj - i * h) / h
        h00 = (1 + 2 * s) * (1 - s) * (1 - s)
        h10 = s * (1 - s) * (1 - s)
        h01 = s * s * (3 - 2 * s)
        h11 = s * s * (s - 1)
        for q in range(4):
            out[j, q] = h00 * xs[i, q] + h10 * h * fs[i, q] + h01 * xs[i + 1, q] + h11 * h * fs[i + 1, q]
    return n


@njit(cache=True)
def _old_powers(z, out, row):
    out[row, 0] = 1.0
    for e in range(1, out.shape[1]):
        out[row, e] = out[row, e - 1] * z


@njit(cache=True)
def _old_reconstruct(t, xB, lam, serc, var, mono, freq, w, out):
    nt = t.shape[0]
    nk = serc.shape[0]
    pmax = 1
    fmax = 1
    for k in range(nk):
        for q in range(4):
            pmax = max(pmax, mono[k, q])
            fmax = max(fmax, abs(freq[k, q]))
    P = np.empty((4, pmax + 1), dtype=np.complex128)
    E = np.empty((4, 2 * fmax + 1), dtype=np.complex128)
    fi = freq + fmax  # column of exp(i f w_b t) in E
    for i in range(nt):
        ti = t[i]
        A1 = (xB[i, 0] + 1j * xB[i, 1]) * np.exp(1j * lam[0] * ti)
        A2 = (xB[i, 2] + 1j * xB[i, 3]) * np.exp(1j * lam[1] * ti)
        _old_powers(A1, P, 0)
        _old_powers(A1.conjugate(), P, 1)
        _old_powers(A2, P, 2)
        _old_powers(A2.conjugate(), P, 3)
        for b in range(4):
            eb = np.exp(1j * w[b] * ti)
            E[b, fmax] = 1.0
            for e in range(1, fmax + 1):
                E[b, fmax + e] = E[b, fmax + e - 1] * eb
                E[b, fmax - e] = E[b, fmax + e].conjugate()
        o0 = 0.0
        o1 = 0.0
        o2 = 0.0
        o3 = 0.0
        for k in range(nk):
            val = (serc[k] * (P[0, mono[k, 0]] * P[1, mono[k, 1]]) * (P[2, mono[k, 2]] * P[3, mono[k, 3]])
                   * (E[0, fi[k, 0]] * E[1, fi[k, 1]]) * (E[2, fi[k, 2]] * E[3, fi[k, 3]]))
            v = var[k]
            if v == 0:
                o0 += val.real
            elif v == 1:
                o1 += val.real
            elif v == 2:
                o2 += val.real
            else:
                o3 += val.real
        out[0, i] = o0
        out[1, i] = o1
        out[2, i] = o2
        out[3, i] = o3


def _old_series_at(ev, t, xB):
    from pendabsorb.perturbation.solution import _half_series, fold_series

    out = np.empty((4, len(t)))
    fold, var, mono, freq = _half_series(ev.case)
    _old_reconstruct(np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(xB), ev.lam,
                     fold_series(fold, ev.serc), var, mono, freq, ev.omega, out)
    return out


def _old_initial_amplitudes(ev, target):
    w1, w2 = ev.omega[0], ev.omega[1]
    x = np.array([target[0] / 2, -target[1] / (2 * w1), target[2] / 2, -target[3] / (2 * w2)])
    t0 = np.zeros(1)
    scale = max(1.0, float(np.max(np.abs(target))))
    ok = False
    for it in range(1, 31):  # noqa: B007 (it is the count returned)
        f = _old_series_at(ev, t0, x[None, :])[:, 0] - target
        if np.max(np.abs(f)) < 1e-13 * scale:
            ok = True
            break
        J = np.empty((4, 4))
        for q in range(4):
            h = 1e-7 * max(1.0, abs(x[q]))
            xp = x.copy()
            xp[q] += h
            J[:, q] = (_old_series_at(ev, t0, xp[None, :])[:, 0] - target - f) / h
        x = x + np.linalg.solve(J, -f)
    return x, ok, it


def old_solve(params, model, resonance, t):
    """``solve()`` as it was: evaluate, Newton, RK4, series, then the numpy polar pass."""
    from pendabsorb.perturbation import solution as S
    from pendabsorb.perturbation import validity as V
    from pendabsorb.perturbation.cases import get_case
    from pendabsorb.perturbation.numeric import mod_jac

    case = get_case(model, resonance)
    t = np.ascontiguousarray(t, dtype=float)
    ev = S.evaluate(case, params)
    e = params.eps
    target = np.array([params.phi0 / e, params.dphi0 / e, params.u0 / e, params.du0 / e])
    x0, ok, it = _old_initial_amplitudes(ev, target)
    xB = np.empty((len(t), 4))
    J = np.empty((4, 4))
    mod_jac(x0, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
    rate = max(float(np.sqrt(np.sum(J * J))), float(np.max(np.abs(ev.lam))), 1e-12)
    _old_integrate_rk4(t, x0, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, 0.002 / rate, xB)
    ser = _old_series_at(ev, t, xB)
    A1 = (xB[:, 0] + 1j * xB[:, 1]) * np.exp(1j * ev.lam[0] * t)
    A2 = (xB[:, 2] + 1j * xB[:, 3]) * np.exp(1j * ev.lam[1] * t)
    a1, a2 = 2 * np.abs(A1), 2 * np.abs(A2)
    th1, th2 = np.unwrap(np.angle(A1)), np.unwrap(np.angle(A2))
    finite = bool(np.all(np.isfinite(ser)))
    warn = V.words(V.of_case(params, ev, (float(np.max(a1)), float(np.max(a2))) if finite else None))
    us = float(ev.inputs[7])
    return {"phi": e * ser[0], "dphi": e * ser[1], "u": us + e * ser[2], "du": e * ser[3], "a1": a1, "a2": a2,
            "theta1": th1, "theta2": th2, "validity": warn}


def old_service_run(req, first_chunk=500, chunk=2500):
    """The compute of the service's chunk loop as it was (MST solved on the first chunk, then again
    on the whole grid; every chunk through simulate(), positions per chunk and for the whole run)."""
    t_all = req.t
    n = t_all.shape[0]
    bounds = [0, min(n, first_chunk)]
    while bounds[-1] < n:
        bounds.append(min(n, bounds[-1] + chunk))
    keys = ("phi", "dphi", "u", "du")
    full = {k: np.full(n, np.nan) for k in keys}
    y = None
    mst = None
    for idx in range(len(bounds) - 1):
        i0, i1 = bounds[idx], bounds[idx + 1]
        j0 = max(i0 - 1, 0)
        seg = t_all[j0:i1]
        kw = dict(model=req.model, t_end=float(seg[-1]), points=int(seg.shape[0]), rtol=req.rtol, atol=req.atol)
        if y is not None:
            kw.update(y0=y, t_start=float(seg[0]))
        tr = simulate(req.params, **kw)
        rows = np.column_stack([tr.phi, tr.dphi, tr.u, tr.du])
        for c, k in enumerate(keys):
            full[k][j0:i1] = rows[:, c]
        y = rows[-1].copy()
        if idx == 0 and len(bounds) > 2:
            mst = old_solve(req.params, req.model, req.resonance, t_all[:i1])
        elif idx <= 1:
            mst = old_solve(req.params, req.model, req.resonance, t_all)
        sl = slice(i0, i1)
        models.positions(t_all[sl], np.nan_to_num(full["phi"][sl]), np.nan_to_num(full["u"][sl]), req.params,
                         req.model)
    models.positions(t_all, np.nan_to_num(full["phi"]), np.nan_to_num(full["u"]), req.params, req.model)
    return full, mst


def default_view(rounds=7, repeats=5):
    """ms per service run and per solve() of the dashboard's default view, before/after, and ratios."""
    from pendabsorb.perturbation import solve as new_solve
    from pendabsorb.service import RunRequest, ServiceOptions, SimulationService
    from pendabsorb.ui.state import LabState

    s = LabState()
    p, model, resonance = s.to_parameters(), s.model, s.resonance
    req = RunRequest(p, model=model, resonance=resonance)
    t = req.t

    def run_new():
        return SimulationService(ServiceOptions(cache_size=0)).run(req)

    fns = {"run before": lambda: old_service_run(req), "run after": run_new,
           "solve before": lambda: old_solve(p, model, resonance, t),
           "solve after": lambda: new_solve(p, model=model, resonance=resonance, t=t)}
    for f in fns.values():  # warm-up: numba caches
        f()
    # the two agree to round-off (the test suite proves it; this guards the copy above)
    old, new = old_solve(p, model, resonance, t), new_solve(p, model=model, resonance=resonance, t=t)
    dev = max(float(np.max(np.abs(old[k] - getattr(new, k)))) for k in ("phi", "dphi", "u", "du", "a1", "a2"))
    best = {k: np.inf for k in fns}
    for _ in range(rounds):  # interleaved rounds, best of all: the machine is shared
        for k, f in fns.items():
            for _ in range(repeats):
                t0 = time.perf_counter()
                f()
                best[k] = min(best[k], time.perf_counter() - t0)
    print(f"dashboard default view ({model}, {resonance}, t = 0..{req.t_end:g} s, {req.points} samples; "
          f"best of {rounds * repeats}, interleaved):")
    for what in ("run", "solve"):
        b, a = best[f"{what} before"], best[f"{what} after"]
        label = "service run (full equations + MST, 3 chunks)" if what == "run" else "MST solve() on the grid"
        print(f"  {label:46s} before {1e3 * b:6.2f} ms  after {1e3 * a:6.2f} ms  ratio before/after {b / a:.2f}")
    print(f"  max |MST before - after| = {dev:.2e}")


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
