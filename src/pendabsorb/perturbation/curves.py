"""Resonance curves and bifurcation diagrams of the modulation equations' steady states.

Every branch along the varied parameter, its stability (docs/physics.md §7), folds and branch
points, from the coefficients tabulated once (:mod:`table`); the compiled continuation is
:mod:`branches` / :mod:`arclength`, the cross-check through the shared Python continuation
:mod:`curve_shared`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from . import validity as V
from .arclength import branch_properties
from .cases import get_case
from .curve_result import ResonanceBranch, ResonanceCurve
from .curve_shared import _curve_impl
from .solution import evaluate
from .steady import _STARTS_FEW, _find_fixed_points, _kinds
from .table import _check_vary, _rows, _Table


def resonance_curve(params: Parameters, *, model: str = "centered", resonance: str = "primary", vary: str = "Omega1",
                    start: float, stop: float, points: int = 400, engine: str = "compiled",
                    depth: int = 2, ordering=None, order: int = 3) -> ResonanceCurve:
    """Every steady-state branch of the modulation equations along ``vary`` in [start, stop].

    Branches are seeded with every fixed point at the ends and a few interior values and
    followed by pseudo-arclength continuation, folds flagged.  Simple branch points (e.g. the
    pitchfork a2 = 0 -> a2 != 0 of the 1:1 absorber) are located and labelled ``BP``, and the
    bifurcating branches followed from them (``depth`` levels); a global multistart search at
    sampled parameter values adds branches not connected to the others (isolas).  Each point
    carries eigenvalue stability, the Routh-Hurwitz verdict and whether its amplitudes are
    inside the expansion's range (``valid``).  See :mod:`pendabsorb.perturbation.branches`.

    Parameters
    ----------
    engine : {"compiled", "shared"}
        ``compiled`` (default): the same Keller predictor-corrector as
        :mod:`pendabsorb.dynamics.continuation`, compiled with numba over the tabulated coefficients
        (a 400-point curve in milliseconds); ``shared``: the shared Python continuation itself
        (folds and branch points located by its secant iterations, no switching) -- slower,
        used to cross-check.
    depth : int
        Levels of branch switching at branch points (0: locate and label them only).
    ordering : dict, optional
        eps exponents of small parameters, e.g. ``{"c2": 1}`` for ``c2 = eps c2_hat`` (1, 2 or 3
        for c1, c2; 2 or 3 for f, a, b; default docs/physics.md §4's: c at eps^2, f, a, b at
        eps^3).  A hatted value is then the physical one over its own power of eps.  An ordering
        whose solvability conditions leave a drive unbalanced is refused
        (``ParameterError("ordering")``).  Not committed orderings are derived once (seconds) and
        cached in the user cache dir.
    order : {3, 4, 5}
        Order of the multiple-scales expansion (corrections to O(eps^(order-1)); 3: docs/physics.md
        §5).  Orders above 3 are derived on demand (tens of seconds once, then cached).

    Returns
    -------
    ResonanceCurve
        ``branches`` (numbered, with ``parent``/``origin``), ``branch_points``, ``validity``.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if engine not in ("compiled", "shared"):
        raise ParameterError("engine", engine, "'compiled' or 'shared'")
    case = get_case(model, resonance, ordering, order)
    _check_vary(case, vary, start, stop, points)
    if not (isinstance(depth, (int, np.integer)) and 0 <= depth <= 5):
        raise ParameterError("depth", depth, "an integer in [0, 5] (levels of branch switching)")
    if engine == "compiled":
        return _curve_compiled(case, params, vary, float(start), float(stop), int(points), int(depth))
    return _curve_impl(case, params, vary, float(start), float(stop), int(points))


def bifurcation_diagram(params: Parameters, *, model: str = "centered", resonance: str = "primary",
                        vary: str = "Omega1", start: float, stop: float, points: int = 400,
                        depth: int = 3, ordering=None, order: int = 3) -> ResonanceCurve:
    """The automatic bifurcation diagram: every branch over the range, in one call.

    :func:`resonance_curve` with deeper switching (``depth`` levels) and a denser global search
    (twice as many sampled parameter values): branches, their stability, folds and branch points.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if not (isinstance(depth, (int, np.integer)) and 0 <= depth <= 5):
        raise ParameterError("depth", depth, "an integer in [0, 5] (levels of branch switching)")
    case = get_case(model, resonance, ordering, order)
    _check_vary(case, vary, start, stop, points)
    return _curve_compiled(case, params, vary, float(start), float(stop), int(points), int(depth),
                           2 * SEARCH_SAMPLES - 1)




def _search_values(start, stop, n):
    """Parameter values of the global search, ends first (the seeds of the first branches)."""
    inner = list(np.linspace(start, stop, 5)[1:-1])
    extra = [v for v in np.linspace(start, stop, n) if min(abs(v - w) for w in [start, stop] + inner) > 1e-12 * (
        abs(stop - start))]
    return [(start, "seed"), (stop, "seed")] + [(v, "seed") for v in inner] + [(v, "search") for v in extra]


SEARCH_SAMPLES = 9
"""Parameter values at which the global search looks for fixed points off the traced branches."""


def _curve_compiled(case, params, vary, start, stop, points, depth=2, samples=SEARCH_SAMPLES):
    from .branches import Tracer
    from .solution import _half_series, fold_series

    lo, hi = min(start, stop), max(start, stop)
    span = hi - lo
    tab = _Table(case, params, vary, lo - 0.02 * span, hi + 0.02 * span, _rows(vary, points))
    fold, svar, smono, sfreq = _half_series(case)
    ts = np.ascontiguousarray(fold_series(fold, tab.serc))
    amp, mono = case.MOD_AMP, case.MOD_MONO
    tr = Tracer(case, tab, start, stop, points, depth)
    found = [(lam_s, origin, _find_fixed_points(case, ev, _STARTS_FEW))
             for lam_s, origin in _search_values(start, stop, samples) for ev in [tab.evaluated(case, lam_s)]]
    # one amplitude scale for every branch: the largest fixed point anywhere in the range (a branch
    # seeded at a small amplitude that grows large is then not followed in steps of the small one)
    tr.x_scale = max([1.0] + [float(np.max(np.abs(x))) for _, _, xs in found for x in xs])
    for lam_s, origin, xs in found:
        for x in xs:
            a = 2 * math.hypot(x[0], x[1]) + 2 * math.hypot(x[2], x[3])
            if tr.on_traced(x, lam_s, 2e-3 * max(1.0, a)):
                continue
            tr.seed(x, lam_s, origin)
    # branch points into the point lists, then the properties of every point
    branches, bp_rows = [], []
    for bi, rb in enumerate(tr.raw):
        lamv, xsb, folds = list(rb["lam"]), list(rb["x"]), list(rb["fold"])
        is_bp = [False] * len(lamv)
        is_bp[0] = rb["ends"][0]
        is_bp[-1] = rb["ends"][1] or is_bp[-1]
        bp_at = {}
        for k, j, x, lam in sorted(rb["bps"], key=lambda r: -r[0]):
            lamv.insert(k + 1, lam)
            xsb.insert(k + 1, x)
            folds.insert(k + 1, False)
            is_bp.insert(k + 1, True)
            bp_at = {kk + (1 if kk > k else 0): jj for kk, jj in bp_at.items()}
            bp_at[k + 1] = j
        lamv = np.asarray(lamv, dtype=float)
        xsb = np.ascontiguousarray(np.vstack(xsb))
        nb = len(lamv)
        jac, st_rh = np.empty((nb, 4, 4)), np.empty(nb, np.bool_)
        pa, ua = np.empty(nb), np.empty(nb)
        branch_properties(xsb, lamv, nb, tab.modc, tab.lam, ts, np.ascontiguousarray(tab.omega), tab.lo, tab.h,
                            amp, mono, svar, smono, sfreq, np.ascontiguousarray(tab.eps, dtype=float), 64, jac,
                            st_rh, pa, ua)
        st = np.max(np.linalg.eigvals(jac).real, axis=1) < 0.0
        bpm = np.array(is_bp)
        st[bpm] = False  # an eigenvalue is zero there: not asymptotically stable (and both verdicts agree)
        st_rh[bpm] = False
        a1 = 2 * np.hypot(xsb[:, 0], xsb[:, 1])
        a2 = 2 * np.hypot(xsb[:, 2], xsb[:, 3])
        valid, notes = V.curve_points(a1, a2)
        labels = ["BP" if q else ("fold" if f else "") for q, f in zip(is_bp, folds)]
        branches.append(ResonanceBranch(values=lamv, phi_amp=pa, u_amp=ua, a1=a1, a2=a2, stable=st, stable_rh=st_rh,
                                        labels=labels, kind=_kinds(a1, a2),
                                        status=rb["status"], message=rb["message"], index=bi, parent=rb["parent"],
                                        origin=rb["origin"], depth=rb["depth"], valid=valid, notes=notes, x=xsb))
        for k, j in bp_at.items():
            bp_rows.append((j, bi, k))
    bps = []
    for j, p in enumerate(tr.bps):
        on = [(bi, k) for jj, bi, k in bp_rows if jj == j]
        for bi, br in enumerate(branches):  # switched branches start (and may end) at the branch point
            for k in (0, len(br.values) - 1):
                if br.labels[k] == "BP" and abs(br.values[k] - p["lam"]) <= 1e-9 * span and np.allclose(
                        tr.raw[bi]["x"][0 if k == 0 else -1], p["x"], atol=1e-9):
                    on.append((bi, k))
        bi0, k0 = min(on) if on else (p["branch"], 0)
        br0 = branches[bi0]
        bps.append({"value": float(p["lam"]), "x": np.asarray(p["x"], float), "a1": float(br0.a1[k0]),
                    "a2": float(br0.a2[k0]), "phi_amp": float(br0.phi_amp[k0]), "u_amp": float(br0.u_amp[k0]),
                    "branch": int(p["branch"]), "index": int(k0), "on": sorted(set(on)),
                    "children": list(p["children"])})
    ev0 = evaluate(case, params)
    found = V.unique(V.of_case(params, ev0) + V.curve_range(vary, branches))
    ok = all(b.status == "done" for b in branches)
    counts = {"branches": len(branches), "points": int(sum(len(b.values) for b in branches)),
              "steps": int(tr.n_steps), "branch_points": len(bps)}
    msg = f"{len(branches)} branch(es)" + (f", {len(bps)} branch point(s)" if bps else "")
    return ResonanceCurve(vary=vary, start=start, stop=stop, branches=branches,
                          status="ok" if ok and branches else ("warning" if branches else "failed"),
                          message=msg + ("" if ok else "; some branches stopped early"),
                          params=params, model=case.model, resonance=case.resonance, validity=V.words(found),
                          findings=tuple(found), counts=counts,
                          branch_points=bps, depth=depth)
