"""Benchmark: a ~200-point branch of periodic orbits with Floquet multipliers (target <= 1 s).

Baseline in the same process: the same shooting done with scipy (``solve_ivp`` DOP853 on
``models.rhs_python``, monodromy by forward differences, Newton at each branch point from the
neighbour's orbit), measured on a few branch points and extrapolated per point.

Second part, against the single-branch tracker of ``BASELINE_REV`` (its orbits.py loaded from git
into this process as ``pendabsorb._orbits_baseline``):

* the 1:1 tuned absorber above threshold (the oracle's case): a whole curve with branch
  switching (:func:`pendabsorb.dynamics.orbits.resonance_orbits`) over the time of the old single branch
  on the same range (target <= 3x; CPU seconds, least of four interleaved runs, and RHS
  evaluations);
* a narrow linear peak (``tests/dynamics/test_orbit_branches.py``) at ``--points 200``: steps of the new step control
  over the old one's (target <= 1.5x), with the peak's relative error of both.

Run: ``python bench/orbits.py``
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from pendabsorb.dynamics.orbits import OrbitOptions, follow_orbits, resonance_orbits
from pendabsorb.model import equations as models
from pendabsorb.model.presets import preset

BASELINE_REV = "4bc6042"  # the last single-branch tracker (pendabsorb.dynamics.continuation with a fixed step scale)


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


def load_baseline():
    """The old orbits module, or None when git cannot show it."""
    root = Path(__file__).resolve().parents[1]
    try:
        src = subprocess.run(["git", "show", f"{BASELINE_REV}:src/pendabsorb/orbits.py"], cwd=root,
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "orbits_baseline.py"
    path.write_text(src)
    # the baseline imports its siblings from the flat package of its day: alias them to today's homes
    for flat, home in (("models", "model.equations"), ("choices", "dynamics.choices"),
                       ("continuation", "dynamics.continuation"), ("parameters", "model.parameters")):
        sys.modules.setdefault(f"pendabsorb.{flat}", importlib.import_module(f"pendabsorb.{home}"))
    spec = importlib.util.spec_from_file_location("pendabsorb._orbits_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _cpu(fn):
    """(CPU seconds of one call of ``fn``, its result)."""
    c = time.process_time()
    out = fn()
    return time.process_time() - c, out


def _least(fn, n=3):
    """The least CPU seconds of ``n`` calls of ``fn``, and the last call's result."""
    runs = [_cpu(fn) for _ in range(n)]
    return min(t for t, _ in runs), runs[-1][1]


def switching():
    old = load_baseline()
    if old is None:
        print(f"baseline {BASELINE_REV} not available (git show failed): switching ratios skipped")
        return
    p = preset("internal-1to1", "centered", eps=0.05).with_values(f_hat=6.0, c1_hat=0.5, c2_hat=0.5)
    w1 = p.omega_linear("centered")[0]
    kw = dict(model="centered", vary="Omega1", start=0.9975 * w1, stop=1.0005 * w1, points=200)
    old.follow_orbits(p, **kw)  # warm-up
    resonance_orbits(p, **kw)
    # interleaved, the least of four each: the machine is shared, so both see the same load
    t_old = t_new = math.inf
    for _ in range(4):
        t, b_old = _least(lambda: old.follow_orbits(p, **kw), 1)
        t_old = min(t_old, t)
        t, c = _least(lambda: resonance_orbits(p, **kw), 1)
        t_new = min(t_new, t)
    rhs_new = max(B.n_rhs for B in c.branches)  # one shooting object serves every branch: running count
    print(f"1:1 absorber, Omega1/omega1 in [0.9975, 1.0005], points=200 (load {os.getloadavg()[0]:.1f}):")
    print(f"  old single branch: {t_old:.2f} s CPU, {len(b_old)} orbits, {b_old.n_rhs} RHS evaluations, "
          f"labels {sorted({lab for _, lab in b_old.labels})}")
    print(f"  new, with switching: {t_new:.2f} s CPU, {len(c.branches)} branches "
          f"({', '.join(str(len(B)) for B in c.branches)} orbits), {rhs_new} RHS evaluations; {c.message}")
    print(f"  ratio new/old: {t_new / t_old:.2f}x CPU, {rhs_new / b_old.n_rhs:.2f}x RHS (target <= 3x)")
    q = preset("primary", "linear", eps=0.05).with_values(c1_hat=0.5, c2_hat=0.5, f_hat=2)
    r = q.reduced
    I0 = r.inertia0["linear"]
    k = q.g * (1 / r.ellc + r.beta * r.u_s["linear"])
    wp = math.sqrt((2 * k * I0 - r.c1**2) / (2 * I0**2))
    peak = r.f / abs(k - I0 * wp * wp + 1j * r.c1 * wp)
    kw = dict(model="linear", vary="Omega1", start=2.4883, stop=2.6483)
    for pts in (60, 200):
        bo = old.follow_orbits(q, points=pts, **kw)
        bn = follow_orbits(q, points=pts, **kw)
        print(f"case c, points={pts}: old {bo.n_steps} steps, peak error {bo.phi_amp.max() / peak - 1:+.2e}; new "
              f"{bn.n_steps} steps, peak error {bn.phi_amp.max() / peak - 1:+.2e}; steps ratio "
              f"{bn.n_steps / bo.n_steps:.2f}x" + (" (target <= 1.5x)" if pts == 200 else ""))


if __name__ == "__main__":
    main()
    switching()
