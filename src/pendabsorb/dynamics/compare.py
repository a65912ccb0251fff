"""Full-equation resonance rows, and their comparison with the multiple-scales engine.

Public names are re-exported by :mod:`pendabsorb.dynamics.orbits`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from .continuation import ContinuationOptions, newton
from .follow import follow_orbits
from .forcing import check_vary
from .shooting import OrbitOptions, _Shooting
from .sweeps import sweep
from .switching import resonance_orbits
from .tracker import OrbitBranch

__all__ = ["ROW_KEYS", "resonance_rows", "compare_with_mst", "compare_resonance"]

# ---- rows for the resonance CLI -----------------------------------------------------------------
ROW_KEYS = ("branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label", "multipliers")


def resonance_rows(params: Parameters, *, model: str = "centered", vary: str = "Omega1", start: float,
                   stop: float, points: int = 200, method: str = "orbits", options: OrbitOptions | None = None,
                   follow_pd: bool = False) -> list[dict]:
    """Resonance-curve rows of the full equations, the same columns as the multiple-scales rows.

    Parameters
    ----------
    method : {"orbits", "sweep"}
        ``orbits``: every branch of :func:`resonance_orbits` (``branch`` 0 from ``start``, then
        the branches switched onto at branch points, and the period-doubled branch when
        ``follow_pd``), with stability from the Floquet multipliers and bifurcation labels
        (``fold``, ``BP``, ``period-doubling``, ``neimark-sacker``); rows thinned to about
        ``points`` per branch.  Use :func:`resonance_orbits` for the status and message.
        ``sweep``: an up sweep (``branch`` 0) and a down sweep (``branch`` 1) of ``points`` values
        each, settled by the stroboscopic-map criterion of :mod:`pendabsorb.dynamics.sweeps`; ``stable``
        is True where the sweep settled, ``multipliers`` is empty.

    Returns
    -------
    list of dict
        Keys ``<vary>, branch, phi_amp, u_amp, a1, a2, stable, label, multipliers``.
    """
    if method not in ("orbits", "sweep"):
        raise ParameterError("method", method, "orbits or sweep (mst is the perturbation engine's)")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 2 <= points <= 100_000:
        raise ParameterError("points", points, "an integer in [2, 100000]")
    if method == "sweep":
        check_vary(vary, start, stop)
        res = sweep(params, model=model, vary=vary, values=np.linspace(start, stop, points), direction="both")
        rows = []
        for b, part in enumerate((res.up, res.down)):
            for i in range(len(part.values)):
                rows.append({vary: float(part.values[i]), "branch": b, "phi_amp": float(part.phi_amp[i]),
                             "u_amp": float(part.u_amp[i]), "a1": float(part.a1[i]), "a2": float(part.a2[i]),
                             "stable": bool(part.settled[i]), "label": "", "multipliers": ""})
        return rows
    return resonance_orbits(params, model=model, vary=vary, start=start, stop=stop, points=points,
                            options=options, follow_pd=follow_pd).rows()


# ---- comparison with the multiple-scales engine -----------------------------------------------
def compare_with_mst(full, mst_lam, mst_amp, mst_stable, *, mst_folds=(), quantity: str = "phi_amp",
                     fold_margin: float = 0.002, refine: bool = True) -> dict:
    """Discrepancy between a multiple-scales branch and full-equation branch(es).

    Parameters
    ----------
    full : OrbitBranch or sequence of OrbitBranch
    mst_lam, mst_amp, mst_stable : array_like
        The MST branch (e.g. from ``pendabsorb.perturbation.resonance_curve``): parameter
        values, amplitudes comparable with ``full.<quantity>`` (half peak-to-peak), stability.
    mst_folds : sequence of float
        Parameter values of the MST folds.
    fold_margin : float
        Fraction of the parameter range around each fold (widened to cover the MST/full fold
        gap) where a stable point has no counterpart on the same branch of the other solution:
        those points are left out of the amplitude gap (the fold gap measures them instead).
    refine : bool
        Shoot for the full-equation orbit at each compared MST parameter value (from the
        interpolated branch state), so the gap carries no interpolation error of the branch.

    Returns
    -------
    dict
        ``max_rel_gap``: max over the compared stable MST points of ``|A_mst - A_full|/A_full``,
        ``A_full`` the nearest stable full-equation amplitude at that lam (interpolated along
        stable segments), at ``worst_at``; ``n_compared``, ``n_excluded``; ``full_folds``, ``mst_folds`` and
        ``fold_gaps`` (each MST fold minus the nearest full fold).
    """
    branches = [full] if isinstance(full, OrbitBranch) else list(full)
    mst_lam = np.asarray(mst_lam, float)
    mst_amp = np.asarray(mst_amp, float)
    mst_stable = np.asarray(mst_stable, bool)
    ffolds = sorted(float(B.lam[i]) for B in branches for i in B.indices("fold"))
    mfolds = [float(m) for m in mst_folds]
    fold_gaps = [float(m - min(ffolds, key=lambda f: abs(f - m))) for m in mfolds] if ffolds else []
    lo = min(float(np.min(B.lam)) for B in branches)
    hi = max(float(np.max(B.lam)) for B in branches)
    margin = fold_margin * (hi - lo)
    zones = []
    for m, g in zip(mfolds, fold_gaps or [0.0] * len(mfolds)):
        zones.append((min(m, m - g) - margin, max(m, m - g) + margin))
    for f in ffolds:
        zones.append((f - margin, f + margin))
    gaps, where, excluded = [], [], 0
    for lam, A in zip(mst_lam[mst_stable], mst_amp[mst_stable]):
        if any(a <= lam <= b for a, b in zones):
            excluded += 1
            continue
        cands = []
        for B in branches:
            lam_f, amp_f, st_f = np.asarray(B.lam), np.asarray(getattr(B, quantity)), np.asarray(B.stable)
            for i in range(len(lam_f) - 1):
                if not (st_f[i] and st_f[i + 1]):
                    continue
                l0, l1 = lam_f[i], lam_f[i + 1]
                if min(l0, l1) <= lam <= max(l0, l1) and l1 != l0:
                    w = (lam - l0) / (l1 - l0)
                    cands.append((amp_f[i] + w * (amp_f[i + 1] - amp_f[i]), B, i, w))
        if cands:
            Af, B, i, w = min(cands, key=lambda c: abs(c[0] - A))
            if refine:
                Af = _refined_amplitude(B, i, w, float(lam), quantity, Af)
            if Af > 0:
                gaps.append(abs(A - Af) / Af)
                where.append(float(lam))
    k = int(np.argmax(gaps)) if gaps else -1
    return {"max_rel_gap": float(max(gaps)) if gaps else float("nan"), "worst_at": where[k] if gaps else float("nan"),
            "n_compared": len(gaps),
            "n_excluded": excluded, "full_folds": ffolds, "mst_folds": mfolds, "fold_gaps": fold_gaps}


def _refined_amplitude(B: OrbitBranch, i: int, w: float, lam: float, quantity: str, fallback: float) -> float:
    """``quantity`` of the orbit shot at ``lam`` from the interpolated state of segment ``i``."""
    S = _Shooting(B.params, B.model, B.vary, B.period_multiple, OrbitOptions())
    x, ok, _ = newton(S.residual, B.x0[i] + w * (B.x0[i + 1] - B.x0[i]), lam,
                      ContinuationOptions(newton_tol=1e-10, newton_max_iter=15), jacobian=S.jacobian)
    if not ok:
        return fallback
    d = S.describe(x, lam)
    return float(d.get(quantity, fallback)) if d.get("stable") else fallback


def compare_resonance(params: Parameters, *, model: str = "centered", resonance: str = "primary",
                      vary: str = "Omega1", start: float, stop: float, points: int = 200,
                      options: OrbitOptions | None = None) -> dict:
    """MST resonance curve and full-equation periodic orbits over the same range, compared.

    The MST curve is ``pendabsorb.perturbation.resonance_curve`` (imported on the first call);
    each MST branch is compared with the orbit branch by :func:`compare_with_mst`.

    Returns
    -------
    dict
        ``{"mst": ResonanceCurve, "full": OrbitBranch, "branches": [comparison per MST branch],
        "max_rel_gap": worst over branches}``.
    """
    from ..perturbation import resonance_curve  # lazy: importing the orbits does not load the engine
    mc = resonance_curve(params, model=model, resonance=resonance, vary=vary, start=start, stop=stop, points=points)
    br = follow_orbits(params, model=model, vary=vary, start=start, stop=stop, points=points, options=options)
    comps = []
    for b in mc.branches:
        folds = [float(b.values[i]) for i, lab in enumerate(b.labels) if lab == "fold"]
        comps.append(compare_with_mst(br, b.values, b.phi_amp, b.stable, mst_folds=folds))
    worst = [c["max_rel_gap"] for c in comps if c["n_compared"]]
    return {"mst": mc, "full": br, "branches": comps, "max_rel_gap": max(worst) if worst else float("nan")}


# ---- whole curves: every branch connected to the first, by switching at branch points ---------
