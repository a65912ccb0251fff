"""Whole resonance curves of periodic orbits: every branch connected to the first one, found by
switching at branch points (BifurcationKit's and AUTO's branch switching).

Public names are re-exported by :mod:`pendabsorb.dynamics.orbits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..integrate import integrate_raw
from ..model import equations as models
from ..model.parameters import Parameters
from .callback import STOPPED
from .continuation import ContinuationOptions
from .follow import _first_orbit, _follow_impl, _scales, follow_period_doubled
from .forcing import _active, check_vary, params_with
from .shooting import _I4, OrbitOptions, _check_common, _Shooting, forcing_period, format_multipliers
from .tracker import OrbitBranch, _branch_result, _Tracker

__all__ = ["OrbitCurve", "resonance_orbits", "thin_indices"]

@dataclass(frozen=True)
class OrbitCurve:
    """All branches of periodic orbits found over a range (a small bifurcation diagram).

    Attributes
    ----------
    vary : str
    start, stop : float
    branches : list of OrbitBranch
        ``branches[k]`` is branch number ``k`` (the ``branch`` column of :meth:`rows`): 0 is the
        branch continued from ``start``; the others were switched onto at branch points (or
        period doubling, with ``follow_pd``).
    parents : list of dict or None
        Per branch: ``None`` for a branch continued from an end of the range (branch 0 from
        ``start``; branch 1 from ``stop`` when branch 0 folds back to ``start``), else
        ``{"branch": parent number, "lam": value at the branch point, "side": +1 or -1
        (direction along the null vector)}``.
    branch_points : list of dict
        Every located BP: ``branch, index, lam, phi_amp, u_amp, depth, children`` (branch numbers
        started there) and ``note`` (why none, e.g. "reached from branch 1", "mirror image").
    status : str
        ``"ok"`` when the branches from the ends covered the requested range and every switch
        was tried;
        ``"incomplete"`` otherwise (``message`` says where and why), ``"stopped"`` when
        ``on_point`` said stop.
    message : str
        The counts of branches and branch points, then the ``problems`` (``"; "`` separated).
    points : int
        The requested output density (rows per branch at most about this many).
    problems : tuple of str
        Where and why the curve is incomplete, one sentence each (parameters by name), empty when
        ``status`` is ``"ok"``: what a caller shows without taking ``message`` apart.
    """

    vary: str
    start: float
    stop: float
    branches: list
    parents: list
    branch_points: list
    status: str
    message: str
    points: int
    problems: tuple = ()

    def rows(self) -> list[dict]:
        """Rows ``<vary>, branch, phi_amp, u_amp, a1, a2, stable, label, multipliers`` of every branch,
        each thinned to about ``points`` rows (labelled points, peaks and ends always kept)."""
        out = []
        for b, B in enumerate(self.branches):
            for i in thin_indices(B, self.points):
                out.append({self.vary: float(B.lam[i]), "branch": b, "phi_amp": float(B.phi_amp[i]),
                            "u_amp": float(B.u_amp[i]), "a1": float(B.a1[i]), "a2": float(B.a2[i]),
                            "stable": bool(B.stable[i]), "label": B.label_at(i),
                            "multipliers": format_multipliers(B.multipliers[i])})
        return out


def thin_indices(B: OrbitBranch, points: int) -> list[int]:
    """About ``points`` indices of ``B``, evenly spread in arclength of (lam, phi_amp, u_amp) scaled
    by their ranges, always keeping both ends, labelled points and local extrema of the amplitudes."""
    k = len(B)
    if k <= points:
        return list(range(k))
    keep = {0, k - 1} | {i for i, _ in B.labels}
    for a in (B.phi_amp, B.u_amp):
        a = np.asarray(a)
        inner = np.nonzero(((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) | ((a[1:-1] < a[:-2]) & (a[1:-1] <= a[2:])))[0]
        keep |= set((inner + 1).tolist())
    cols = [np.asarray(B.lam), np.asarray(B.phi_amp), np.asarray(B.u_amp)]
    Z = np.column_stack([(c - np.nanmin(c)) / max(float(np.nanmax(c) - np.nanmin(c)), 1e-300) for c in cols])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Z, axis=0), axis=1))])
    n_free = max(points - len(keep), 2)
    keep |= set(np.clip(np.searchsorted(s, np.linspace(0.0, s[-1], n_free)), 0, k - 1).tolist())
    if len(keep) < points:  # arclength targets that fell on one orbit: fill up evenly in index
        free = np.array(sorted(set(range(k)) - keep))
        keep |= set(free[np.linspace(0, len(free) - 1, points - len(keep)).astype(int)].tolist())
    return sorted(keep)


def _bp_close(T: _Tracker, a: dict, b: dict) -> bool:
    """Same branch point: states within 2 % and lam within 1e-3 of their scales (a pitchfork met
    along the branch it starts turns in lam there, so its secant location is the looser one)."""
    dx = np.max(np.abs((np.asarray(a["x"]) - np.asarray(b["x"])) / T.sc.xs))
    return bool(dx < 2e-2 and abs(a["lam"] - b["lam"]) / T.sc.ls < 1e-3)


def _on_branches(T: _Tracker, z, branches, tol: float) -> int | None:
    """Number of the branch whose polyline of scaled states ``(x/xs, lam/ls)`` passes within ``tol``."""
    for k, B in enumerate(branches):
        Q = np.column_stack([B.x0 / T.sc.xs[None, :], B.lam / T.sc.ls])
        if len(Q) == 1:
            dist = float(np.linalg.norm(Q[0] - z))
        else:
            A, AB = Q[:-1], np.diff(Q, axis=0)
            w = np.clip(np.einsum("ij,ij->i", z - A, AB) / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300), 0, 1)
            dist = float(np.min(np.linalg.norm(A + w[:, None] * AB - z, axis=1)))
        if dist < tol:
            return k
    return None


def _mirror_pitchfork(T: _Tracker, bp: dict) -> bool:
    """True at a symmetry-breaking BP of the torque-forced system: there the null vector ``v`` of
    ``M - I`` is odd under the half-period map ``G = S Phi(T/2)``, ``S = diag(-1, -1, 1, 1)``
    (``G v = -v``), and the two sides of the BP are mirror images with the same amplitudes."""
    S = T.S
    torque, pivot = _active(S.params_at(bp["lam"]), S.vary)
    if pivot or not torque or S.multiple != 1:
        return False
    pk, Tp = S.setup(bp["lam"])
    x = np.asarray(bp["x"], float)
    Y, n_out, status, *_ = integrate_raw(models.VARIATIONAL + S.mid, np.concatenate([x, _I4]), pk,
                                         np.array([0.0, 0.5 * Tp]), S.opts.rtol, S.opts.atol)
    if status != 0:
        return False
    G = np.diag([-1.0, -1.0, 1.0, 1.0]) @ Y[-1, 4:].reshape(4, 4)
    w, V = np.linalg.eig(G)
    k = int(np.argmin(np.abs(w + 1)))
    return bool(abs(w[k] + 1) < 1e-3)


def _switch_start(T: _Tracker, bp: dict, side: int, parent: OrbitBranch):
    """First point of the branch crossing at ``bp`` on ``side`` of it: (z, tangent, J) or None.

    At a simple branch point ``[dR/dx, dR/dlam]`` has a two-dimensional null space spanned by
    the branch's tangent and a second direction; for the symmetry-breaking BP of the torque-
    forced system that second direction is the null vector of ``M - I`` (with a zero
    lam-component): the orbit's antisymmetric perturbation.  Predictor: ``z_bp + side * delta
    * tau`` with ``tau`` the null direction orthogonal to the tangent; corrector: Newton with
    ``tau . (z - z_bp) = side * delta`` (BifurcationKit's and AUTO's branch switching).
    """
    zb = T.z_of(bp["x"], bp["lam"])
    tp = bp["t"] / np.append(T.sc.xs, T.sc.ls)
    tp = tp / np.linalg.norm(tp)
    r, Jb = T.RJ(zb)
    if r is None:
        return None
    N = np.linalg.svd(Jb)[2][3:5]  # the two smallest right singular vectors (5,)
    c = N @ tp
    tau = N.T @ np.array([-c[1], c[0]])
    if np.linalg.norm(tau) < 1e-12:
        return None
    tau = tau - (tau @ tp) * tp
    tau /= np.linalg.norm(tau)
    for delta in (0.05, 0.02, 0.12, 0.005):
        res = T.correct(zb + side * delta * tau, tau, zb, side * delta)
        if res is None:
            continue
        z1, _, J1 = res
        t1 = T.tangent(J1, side * tau)
        dist = float(np.linalg.norm(z1 - zb))
        if abs(t1 @ tp) > 0.95 or not 0.5 * delta <= dist <= 3 * delta or \
                _on_branches(T, z1, [parent], 0.2 * delta) is not None:
            continue  # back on the branch it crosses
        return z1, t1, J1
    return None


def resonance_orbits(params: Parameters, *, model: str = "centered", vary: str = "Omega1", start: float,
                     stop: float, points: int = 200, switch: bool = True, max_depth: int = 2,
                     follow_pd: bool = False, options: OrbitOptions | None = None, on_point=None,
                     max_steps: int | None = None) -> OrbitCurve:
    """Every branch of periodic orbits over ``[start, stop]`` connected to the one at ``start``.

    Branch 0 is continued from the orbit at ``start`` (:func:`follow_orbits`).  At every branch
    point (``BP``: a Floquet multiplier through +1 where the tangent's lam-component does not
    change sign; ``det([J; t^T])`` of the bordered shooting Jacobian changes sign, located by a
    secant along the arclength) the crossing branch is started on both sides of it
    (:func:`_switch_start`) and continued to the ends of the range, a closed loop, or a branch
    point already known (where it stops: that point's crossing branch is this one).  BPs on
    switched branches are switched again down to ``max_depth`` levels.  A side whose first
    orbit lies on a branch already found (within 1 % of the scales in lam, phi_amp, u_amp) is
    not continued: for the symmetry-breaking pitchfork of the torque-forced system the two sides
    are mirror images, (phi, u)(t) -> (-phi, u)(t + T/2), with the same amplitudes.

    Parameters
    ----------
    points : int
        Rows per branch of :meth:`OrbitCurve.rows` (about; labelled points and extrema are kept).
    switch : bool
        False: branch 0 only (its BPs are still labelled).
    max_depth : int
        Levels of switching (1: only at branch 0's BPs).
    follow_pd : bool
        Also follow the period-2T branch at branch 0's first period doubling.
    on_point : callable, optional
        ``on_point(lam, record) -> bool | None`` per kept orbit (:mod:`.callback`), ``record`` as
        for :func:`follow_orbits` plus ``branch`` (its number in :attr:`OrbitCurve.branches`);
        returning ``False`` stops: every branch so far comes back, status ``"stopped"``.
    max_steps : int, optional
        Cap on tracked steps per branch (default ``40 * max(100, points/2) + 2000``).

    Returns
    -------
    OrbitCurve
        ``status`` ``"incomplete"`` (with where and why in ``message``) when a branch stopped
        short of the range's ends or a switch failed.
    """
    opts = _check_common(params, model, options)
    check_vary(vary, start, stop)
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 2 <= points <= 100_000:
        raise ParameterError("points", points, "an integer in [2, 100000]")
    if isinstance(max_depth, bool) or not isinstance(max_depth, (int, np.integer)) or not 0 <= max_depth <= 10:
        raise ParameterError("max_depth", max_depth, "an integer in [0, 10]")
    p0 = params_with(params, vary, float(start))
    forcing_period(p0, vary=vary, options=opts)
    start, stop = float(start), float(stop)
    current = [0]
    cb = None
    if on_point is not None:
        def cb(lam, record):
            record["branch"] = current[0]
            return on_point(lam, record)

    copts = None
    if max_steps is not None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ParameterError("max_steps", max_steps, "an integer >= 1")
        S0 = _Shooting(p0, model, vary, 1, opts)
        sc0, ds, ds_min, ds_max, _, _ = _scales(S0, _first_orbit(p0, model, vary, start, None, opts, 1), start,
                                                 stop, points, None)
        copts = ContinuationOptions(ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=int(max_steps),
                                    newton_tol=opts.newton_tol, newton_max_iter=12, lam_scale=sc0.ls,
                                    x_scale=tuple(sc0.xs))
    br0, T, _res = _follow_impl(p0, model, vary, start, stop, None, opts, copts, 1, points, cb, want_tracker=True)
    branches, parents, bps = [br0], [None], []
    problems = []
    tol_end = 1e-9 * abs(stop - start)
    stopped = br0.status == STOPPED
    seeds = [(0, _res)]
    if br0.status == "done" and math.isclose(float(br0.lam[-1]), start, rel_tol=0, abs_tol=tol_end):
        # branch 0 folded back to the start: the stretch at the other end is continued from stop
        current[0] = 1
        try:
            p1 = params_with(params, vary, stop)
            brR, _TR, resR = _follow_impl(p1, model, vary, stop, start, None, opts, copts, 1, points, cb,
                                          want_tracker=True)
        except ParameterError as exc:
            problems.append(f"branch 0 folded back to {vary} = {start:.10g} and no orbit was found at {stop:.10g}: "
                            f"{exc}")
        else:
            if _on_branches(T, T.z_of(brR.x0[0], float(brR.lam[0])), [br0], 0.02) is None:
                branches.append(brR)
                parents.append(None)
                seeds.append((1, resR))
                stopped = brR.status == STOPPED
                if brR.status != "done":
                    problems.append(f"branch 1 (from {vary} = {stop:.10g}) stopped at {vary} = "
                                    f"{float(brR.lam[-1]):.10g}: {brR.message}")
    elif br0.status != "done" or not math.isclose(float(br0.lam[-1]), stop, rel_tol=0, abs_tol=tol_end):
        problems.append(f"branch 0 stopped at {vary} = {float(br0.lam[-1]):.10g}: {br0.message}")
    queue = []
    for num, res0 in seeds:
        Bs = branches[num]
        for bp in res0["bps"]:
            rec = {"branch": num, "index": bp["index"], "lam": bp["lam"], "phi_amp": float(Bs.phi_amp[bp["index"]]),
                   "u_amp": float(Bs.u_amp[bp["index"]]), "depth": 1, "children": [], "note": "", "_bp": bp}
            if any(_bp_close(T, b["_bp"], bp) for b in bps):
                continue
            bps.append(rec)
            queue.append(rec)
    while queue and switch and not stopped:
        rec = queue.pop(0)
        if rec["depth"] > max_depth:
            rec["note"] = rec["note"] or f"not switched (max_depth = {max_depth})"
            continue
        if rec["note"]:
            continue  # reached from a switched branch: its crossing branch is known
        mirror = _mirror_pitchfork(T, rec["_bp"])
        for side in (+1, -1):
            if side < 0 and mirror and rec["children"]:
                rec["note"] = "side -1 is the mirror image of side +1: (phi, u)(t) -> (-phi, u)(t + T/2)"
                continue
            st = _switch_start(T, rec["_bp"], side, branches[rec["branch"]])
            if st is None:
                problems.append(f"no branch found on side {side:+d} of the BP at {vary} = {rec['lam']:.10g}")
                continue
            z1, t1, J1 = st
            x1, l1 = T.xl(z1)
            dup = _on_branches(T, z1, branches[1:], 0.02)
            if dup is not None:
                rec["note"] = f"side {side:+d} lies on branch {dup + 1}"
                continue
            known = [b["_bp"] for b in bps]
            current[0] = len(branches)
            res = T.run(z1, t1, J1, stop_bps=known, bp_match=lambda a, b: _bp_close(T, a, b))
            B = _branch_result(res, T, vary, p0, model, 1, start, stop)
            num = len(branches)
            branches.append(B)
            parents.append({"branch": rec["branch"], "lam": rec["lam"], "side": side})
            rec["children"].append(num)
            if res["status"] == STOPPED:
                stopped = True
                break
            if res["status"] not in ("done",):
                problems.append(f"branch {num} stopped at {vary} = {float(B.lam[-1]):.10g}: {B.message}")
            for bp in res["bps"]:
                match = next((b for b in bps if _bp_close(T, b["_bp"], bp)), None)
                if match is not None:
                    match["note"] = match["note"] or f"reached from branch {num}"
                    continue
                new = {"branch": num, "index": bp["index"], "lam": bp["lam"],
                       "phi_amp": float(B.phi_amp[bp["index"]]), "u_amp": float(B.u_amp[bp["index"]]),
                       "depth": rec["depth"] + 1, "children": [], "note": "", "_bp": bp}
                bps.append(new)
                queue.append(new)
    if follow_pd and not stopped and br0.indices("period-doubling"):
        try:
            B = follow_period_doubled(br0, options=opts, points=points)
            parents.append({"branch": 0, "lam": float(br0.lam[br0.indices("period-doubling")[0]]), "side": 0})
            branches.append(B)
        except ParameterError as exc:
            problems.append(f"no period-doubled branch: {exc}")
    for rec in bps:
        rec.pop("_bp", None)
    status = STOPPED if stopped else ("incomplete" if problems else "ok")
    n_bp = len(bps)
    msg = f"{len(branches)} branch{'es' if len(branches) != 1 else ''}, {n_bp} branch point{'s' if n_bp != 1 else ''}"
    if problems:
        msg += "; " + "; ".join(problems)
    return OrbitCurve(vary=vary, start=start, stop=stop, branches=branches, parents=parents, branch_points=bps,
                      status=status, message=msg, points=int(points), problems=tuple(problems))
