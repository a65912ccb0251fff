"""A resonance curve through the shared Python continuation (``resonance_curve(engine="shared")``).

Slower than the compiled tracer, without branch switching; kept to cross-check it with
:mod:`pendabsorb.dynamics.continuation`'s own fold and branch-point detection.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..dynamics import continuation as C
from . import numeric as N
from . import validity as V
from .curve_result import ResonanceBranch, ResonanceCurve
from .solution import evaluate
from .steady import _STARTS_FEW, _find_fixed_points, _kind, response_amplitudes, stability
from .table import _rows, _Table


def _on_traced(traced, x, lam, window) -> bool:
    """Is the fixed point ``x`` at ``lam`` already on a traced branch ``(values, a1, a2)``?

    Seeds that land on a branch already followed are skipped; ``window`` is the parameter
    distance within which branch points are compared.
    """
    a1, a2 = 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])
    for vals, A1, A2 in traced:
        k = np.abs(vals - lam) <= window
        if np.any(k) and np.min(np.abs(A1[k] - a1) + np.abs(A2[k] - a2)) < 0.02 * max(1.0, a1 + a2):
            return True
    return False


def _curve_impl(case, params, vary, start, stop, points):
    lo, hi = min(start, stop), max(start, stop)
    span = hi - lo
    tab = _Table(case, params, vary, lo - 0.02 * span, hi + 0.02 * span, _rows(vary, points))
    amp, mono = case.MOD_AMP, case.MOD_MONO
    r = np.empty(4)
    Jx = np.empty((4, 4))
    counts = {"residual": 0, "jacobian": 0}

    def residual(x, lam):
        modc, la, _, _ = tab.coef(lam)
        N.mod_rhs(x, modc, amp, mono, la, r)
        counts["residual"] += 1
        return r.copy()

    def jacobian(x, lam):
        modc, la, dm, dl = tab.coef(lam)
        N.mod_jac(x, modc, amp, mono, la, Jx)
        N.mod_rhs(x, dm, amp, mono, dl, r)  # the equations are linear in the coefficients
        counts["jacobian"] += 1
        return Jx.copy(), r.copy()

    ds = 1.0 / points
    opts = C.ContinuationOptions(ds=ds, ds_min=1e-6 * ds, ds_max=1.5 * ds, max_steps=8 * points, lam_scale=span,
                                 newton_tol=1e-11, max_turn=0.3, detect_branch_points=True)
    branches = []
    seeds_lam = [start, stop] + list(np.linspace(start, stop, 5)[1:-1])
    traced = []  # (values, a1, a2) of traced branches, to skip seeds already on one

    def on_traced(x, lam):
        return _on_traced(traced, x, lam, 1.5 * span * 4 * ds)

    for lam_s in seeds_lam:
        ev = tab.evaluated(case, lam_s)
        for x in _find_fixed_points(case, ev, _STARTS_FEW):
            if on_traced(x, lam_s):
                continue
            parts = []
            xs_ = max(1.0, float(np.max(np.abs(x))))  # large responses: arclength in units of the seed
            o = dataclasses.replace(opts, x_scale=(xs_,) * 4)
            for end in (stop, start):
                if end == lam_s:
                    continue
                b = C.continuation(residual, x, lam_s, end, o, jacobian=jacobian, name=vary)
                parts.append(b)
            if not parts:
                continue
            # join: reversed backward part + forward part
            if len(parts) == 2:
                f, bk = parts
                lamv = np.concatenate([bk.lam[::-1], f.lam[1:]])
                xs = np.vstack([bk.x[::-1], f.x[1:]])
                nb = len(bk.lam)
                folds = [nb - 1 - i for i in bk.folds()] + [nb - 1 + i for i in f.folds() if i > 0]
                bps = [nb - 1 - i for i in bk.branch_points()] + [nb - 1 + i for i in f.branch_points() if i > 0]
                status = "done" if (f.success and bk.success) else f"{f.status}/{bk.status}"
                msg = f.message if not f.success else bk.message
            else:
                b = parts[0]
                lamv, xs, folds, bps, status, msg = b.lam, b.x, b.folds(), b.branch_points(), b.status, b.message
                if lam_s == stop:
                    lamv, xs = lamv[::-1], xs[::-1]
                    folds = [len(lamv) - 1 - i for i in folds]
                    bps = [len(lamv) - 1 - i for i in bps]
            branches.append(_branch_arrays(case, tab, lamv, xs, folds, status, msg, bps, len(branches)))
            br = branches[-1]
            traced.append((br.values, br.a1, br.a2))
    ev0 = evaluate(case, params)
    found = V.unique(V.of_case(params, ev0) + V.curve_range(vary, branches))
    ok = all(b.status == "done" for b in branches)
    counts.update({"branches": len(branches), "points": int(sum(len(b.values) for b in branches)),
                   "branch_points": sum(lab == "BP" for b in branches for lab in b.labels)})
    return ResonanceCurve(vary=vary, start=start, stop=stop, branches=branches,
                          status="ok" if ok and branches else ("warning" if branches else "failed"),
                          message=f"{len(branches)} branch(es)" + ("" if ok else "; some branches stopped early"),
                          params=params, model=case.model, resonance=case.resonance, validity=V.words(found),
                          findings=tuple(found), counts=counts)


def _branch_arrays(case, tab, lamv, xs, folds, status, msg, bps=(), index=0):
    n = len(lamv)
    phi_amp, u_amp, a1, a2 = (np.empty(n) for _ in range(4))
    st, st_rh = np.empty(n, bool), np.empty(n, bool)
    kinds = []
    J = np.empty((4, 4))
    for i in range(n):
        ev = tab.evaluated(case, lamv[i])
        x = np.ascontiguousarray(xs[i])
        N.mod_jac(x, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
        _eig, s1, rh = stability(J)
        st[i], st_rh[i] = s1, rh["stable"]
        a1[i], a2[i] = 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])
        phi_amp[i], u_amp[i] = response_amplitudes(ev, x)
        kinds.append(_kind(a1[i], a2[i]))
    labels = [""] * n
    for i in folds:
        if 0 <= i < n:
            labels[i] = "fold"
    for i in bps:
        if 0 <= i < n:
            labels[i] = "BP"
            st[i] = st_rh[i] = False  # a zero eigenvalue: not asymptotically stable
    valid, notes = V.curve_points(a1, a2)
    return ResonanceBranch(values=np.asarray(lamv, float), phi_amp=phi_amp, u_amp=u_amp, a1=a1, a2=a2, stable=st,
                           stable_rh=st_rh, labels=labels, kind=kinds, status=status, message=msg, index=index,
                           valid=valid, notes=notes, x=np.asarray(xs, float))
