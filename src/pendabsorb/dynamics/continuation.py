"""Generic pseudo-arclength continuation of the solutions of ``R(x, lam) = 0``.

Shared by the multiple-scales steady states (``perturbation``) and the periodic orbits of the
full equations (:mod:`pendabsorb.dynamics.orbits`).  The algorithm is Keller's pseudo-arclength method:

* predictor: ``z_p = z_k + ds t_k`` along the unit tangent ``t_k`` of ``z = (x, lam)``;
* corrector: Newton on ``[R(z); t_k . (z - z_k) - ds] = 0`` (the bordered system stays
  regular at simple folds, where ``dR/dx`` alone is singular);
* new tangent from ``[J_x J_lam; t_k^T] t = [0; 1]``, normalised, which keeps the orientation;
* step control: grow after fast Newton convergence, halve after a failure or a sharp turn;
* folds: the lam-component of the tangent changes sign; the fold is located by a safeguarded
  secant (Illinois) iteration on that component along the arclength of the step;
* simple branch points (``detect_branch_points``): the test function
  ``tau = det [J_x J_lam; t^T]`` changes sign (it keeps its sign at a fold, where only ``J_x``
  is singular); located by the same secant iteration on ``tau``.  :func:`branch_switch` gives
  a point and tangent on the bifurcating branch (the null vector of ``[J_x J_lam]`` orthogonal
  to the branch's tangent) to start :func:`continuation` there with ``tangent0``.

Problem (``residual``), algorithm options (:class:`ContinuationOptions`) and the result
(:class:`Branch`) are separate objects.  This module imports numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from .arclength import (
    ContinuationOptions,
    _bp_test,
    _correct,
    _Counted,
    _locate_bp,
    _locate_fold,
    _newton_fixed,
    _tangent,
    halving_step,
    step_too_small,
)
from .callback import STOPPED, OnPoint, Outcome, Stop, report

__all__ = ["ContinuationOptions", "Branch", "continuation", "newton", "branch_switch"]


@dataclass(frozen=True)
class Branch(Outcome):
    """A continued solution branch.

    Attributes
    ----------
    lam : ndarray (k,)
        Parameter values along the branch (in the caller's units).
    x : ndarray (k, n)
        Solutions.
    stable : ndarray (k,) of bool or None
        Stability per point when the ``monitor`` reported a ``"stable"`` key.
    labels : list of (int, str)
        Special points: ``(index, "fold")``, plus whatever labels the monitor reported.
    info : tuple of dict
        Monitor output per point (empty dicts without a monitor).
    status : str
        ``"done"`` (reached ``lam_end`` or a bound), ``"max_steps"``, ``"step_too_small"``,
        ``"stopped"`` (``on_point`` said stop) or ``"start_failed"``.
    message : str
        Human-readable status.
    n_steps, n_rejected, n_newton, n_residual, n_jacobian : int
        Accepted and rejected steps, Newton iterations, residual and Jacobian evaluations.
    lam0, lam_end : float
        The requested start and end values.
    options : ContinuationOptions
        The options that made the branch.
    bp_tangents : dict
        Index of each located branch point -> the branch's unit tangent there, in the scaled
        variables ``(x/x_scale, lam/lam_scale)`` (what :func:`branch_switch` needs).
    """

    lam: np.ndarray
    x: np.ndarray
    stable: np.ndarray | None
    labels: list
    info: tuple
    n_steps: int
    n_rejected: int
    n_newton: int
    n_residual: int
    n_jacobian: int
    lam0: float
    lam_end: float
    options: ContinuationOptions = field(repr=False)
    bp_tangents: dict = field(default_factory=dict, repr=False)

    def folds(self) -> list[int]:
        """Indices of the located folds."""
        return [i for i, lab in self.labels if lab == "fold"]

    def branch_points(self) -> list[int]:
        """Indices of the located simple branch points."""
        return [i for i, lab in self.labels if lab == "BP"]

    def __len__(self) -> int:
        return len(self.lam)


def newton(residual: Callable, x0, lam: float, options: ContinuationOptions | None = None, jacobian=None):
    """Solve ``residual(x, lam) = 0`` in x at fixed lam by Newton's method.

    Returns
    -------
    (x, ok, iterations)
    """
    opts = options or ContinuationOptions()
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    P = _Counted(residual, jacobian, len(x0), opts)
    X, it, ok = _newton_fixed(P, x0 / P.xs, lam / P.ls, opts)
    return X * P.xs, ok, it


def continuation(residual: Callable, x0, lam0: float, lam_end: float, options: ContinuationOptions | None = None,
                 jacobian: Callable | None = None, monitor: Callable | None = None, *, name: str = "lam",
                 tangent0=None, bounds: tuple | None = None, on_point: OnPoint | None = None) -> Branch:
    """Follow the solution branch of ``residual(x, lam) = 0`` from ``lam0`` towards ``lam_end``.

    Parameters
    ----------
    residual : callable
        ``residual(x, lam) -> ndarray (n,)``.
    x0 : array_like (n,)
        Guess of the solution at ``lam0`` (corrected by Newton first).
    lam0, lam_end : float
        Start and end of the parameter range.  The branch ends at the first crossing of
        ``lam_end``, or (``direction=+1``) when it folds back past ``lam0``; both end points are
        solved exactly at that lam.
    options : ContinuationOptions
    jacobian : callable, optional
        ``jacobian(x, lam) -> (J_x (n, n), J_lam (n,))``; forward differences otherwise.
    monitor : callable, optional
        ``monitor(x, lam) -> dict`` called at every accepted point; a ``"stable"`` key fills
        :attr:`Branch.stable`, a ``"label"`` key (str or None) adds a label.
    name : str
        What the parameter is called in the messages ("reached the end of the range at
        Omega1 = 2.6").
    tangent0 : array_like (n+1,), optional
        Initial direction in the scaled variables (e.g. from :func:`branch_switch`); ``x0`` is
        then taken as a point on the branch (no correction at fixed lam0), and the branch ends
        where it leaves the range between ``lam0`` and ``lam_end`` (or ``bounds``), either side.
    bounds : (float, float), optional
        With ``tangent0``: the range of lam the branch may cover (e.g. the range of the branch
        it bifurcates from); default ``(lam0, lam_end)``.
    on_point : callable, optional
        ``on_point(lam, record) -> bool | None`` after each kept point (:mod:`.callback`):
        ``record`` is the monitor's dict plus ``x`` (the solution), ``index`` (in the branch) and
        ``label`` (``"fold"``, ``"BP"``, the monitor's label or ``""``).  Returning ``False``
        stops: the branch so far, this point included, comes back with status ``"stopped"``.

    Returns
    -------
    Branch
    """
    opts = options or ContinuationOptions()
    if not isinstance(opts, ContinuationOptions):
        raise ParameterError("options", type(opts).__name__, "a ContinuationOptions")
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    if x0.ndim != 1 or x0.size == 0 or not np.all(np.isfinite(x0)):
        raise ParameterError("x0", x0, "a non-empty 1-D array of finite numbers")
    for what, v in (("lam0", lam0), ("lam_end", lam_end)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
            raise ParameterError(what, v, "a finite real number")
    if lam0 == lam_end:
        raise ParameterError("lam_end", lam_end, f"lam_end != lam0 = {lam0!r}")
    if tangent0 is not None:
        tangent0 = np.asarray(tangent0, dtype=float).ravel()
        if tangent0.shape != (x0.size + 1,) or not np.all(np.isfinite(tangent0)) or not np.any(tangent0):
            raise ParameterError("tangent0", tangent0, f"{x0.size + 1} finite numbers, not all zero")
    if bounds is not None:
        try:
            bounds = (float(min(bounds)), float(max(bounds)))
        except (TypeError, ValueError):
            raise ParameterError("bounds", bounds, "two finite numbers") from None
        if not (all(math.isfinite(v) for v in bounds) and bounds[0] <= lam0 <= bounds[1]):
            raise ParameterError("bounds", bounds, f"two finite numbers around lam0 = {lam0!r}")
    return _continuation_impl(residual, x0, float(lam0), float(lam_end), opts, jacobian, monitor, str(name), tangent0,
                              bounds, on_point)


def _continuation_impl(residual, x0, lam0, lam_end, opts, jacobian, monitor, name="lam", tangent0=None,
                       bounds=None, on_point=None) -> Branch:
    n = len(x0)
    P = _Counted(residual, jacobian, n, opts)
    L0, Lend = lam0 / P.ls, lam_end / P.ls
    toward = 1.0 if Lend > L0 else -1.0
    sgn = toward * opts.direction  # required sign of dlam at the start
    n_newton = 0
    n_rej = 0

    if tangent0 is None:
        X, it, ok = _newton_fixed(P, x0 / P.xs, L0, opts)
        n_newton += it
    else:
        X, ok = x0 / P.xs, True
    pts: list[np.ndarray] = []
    infos: list[dict] = []
    labels: list[tuple[int, str]] = []
    bp_t: dict = {}

    def accept(z, label=None):
        pts.append(z.copy())
        x, lam = P.unscale(z)
        d = dict(monitor(x, lam) or {}) if monitor is not None else {}
        infos.append(d)
        if label:
            labels.append((len(pts) - 1, label))
        if d.get("label"):
            labels.append((len(pts) - 1, str(d["label"])))
        if on_point is not None:
            tag = ",".join(lab for i, lab in labels if i == len(pts) - 1)
            report(on_point, lam, {**d, "x": x, "index": len(pts) - 1, "label": tag})

    def finish(status, message):
        Z = np.array(pts)
        xs = Z[:, :-1] * P.xs[None, :]
        lams = Z[:, -1] * P.ls
        stable = None
        if infos and all("stable" in d for d in infos):
            stable = np.array([bool(d["stable"]) for d in infos])
        return Branch(lam=lams, x=xs, stable=stable, labels=sorted(labels), info=tuple(infos), status=status,
                      message=message, n_steps=max(len(pts) - 1, 0), n_rejected=n_rej, n_newton=n_newton,
                      n_residual=P.n_res, n_jacobian=P.n_jac, lam0=lam0, lam_end=lam_end, options=opts,
                      bp_tangents=bp_t)

    if not ok:
        return Branch(lam=np.empty(0), x=np.empty((0, n)), stable=None, labels=[], info=(), status="start_failed",
                      message=f"Newton did not converge at {name} = {lam0:g} from the given starting point",
                      n_steps=0,
                      n_rejected=0, n_newton=n_newton, n_residual=P.n_res, n_jacobian=P.n_jac, lam0=lam0,
                      lam_end=lam_end, options=opts)
    try:  # on_point may say stop at any kept point (a Stop out of accept)
        z = np.append(X, L0)
        accept(z)
        J = P.J(z)
        if tangent0 is None:
            e = np.zeros(n + 1)
            e[-1] = sgn
            t = _tangent(J, e)
            if t[-1] * sgn < 0:
                t = -t
        else:
            t = _tangent(J, tangent0 / np.linalg.norm(tangent0))
        ds = opts.ds
        lo, hi = min(L0, Lend), max(L0, Lend)
        if tangent0 is not None and bounds is not None:
            lo, hi = bounds[0] / P.ls, bounds[1] / P.ls
        tau = _bp_test(J, t) if opts.detect_branch_points else 0.0
        cos_turn = math.cos(opts.max_turn)

        def attempt(ds, z, t, Jz):
            nonlocal n_newton
            zc, it, ok, Jc = _correct(P, z + ds * t, t, z, ds, opts, Jz)
            n_newton += it
            if not ok:
                return None
            t_new = _tangent(Jc, t)
            return t_new @ t, zc, it, Jc, t_new

        Jz = J  # Jacobian at the current point z (the chord corrector's matrix)
        for _step in range(opts.max_steps):
            ds, got, rejected = halving_step(attempt, ds, opts.ds_min, cos_turn, z, t, Jz)
            n_rej += rejected
            if got is None:
                return finish("step_too_small", step_too_small(name, P.unscale(z)[1], opts.ds_min))
            _, zc, it, Jc, t_new = got
            # fold: the lam-component of the oriented tangent changes sign
            if opts.locate_folds and t[-1] * t_new[-1] < 0:
                zf, nn = _locate_fold(P, z, t, ds, opts, Jz)
                n_newton += nn
                if zf is not None and lo <= zf[-1] <= hi:
                    accept(zf, "fold")
                elif zf is None:
                    labels.append((len(pts), "fold"))  # bracketed but not located: label the next point
            if opts.detect_branch_points:
                tau_c = _bp_test(Jc, t_new)
                if tau * tau_c < 0:
                    zb, tb, nn = _locate_bp(P, z, t, ds, tau, opts, Jz)
                    n_newton += nn
                    if zb is not None and lo <= zb[-1] <= hi:
                        accept(zb, "BP")
                        bp_t[len(pts) - 1] = tb
                tau = tau_c
            Lc = zc[-1]
            # end: first crossing of lam_end, or of lam0 after folding back (or, started along
            # tangent0, of either end of the range)
            crossed = None
            if (Lc - Lend) * (z[-1] - Lend) <= 0 and Lc != z[-1] and z[-1] != Lend:
                crossed = Lend
            elif (opts.direction == 1 or tangent0 is not None) and not (lo <= Lc <= hi):
                crossed = lo if Lc < lo else hi
            if crossed is not None:
                w = (crossed - z[-1]) / (Lc - z[-1])
                Xg = z[:-1] + w * (zc[:-1] - z[:-1])
                Xe, it, ok_e = _newton_fixed(P, Xg, crossed, opts)
                n_newton += it
                accept(np.append(Xe, crossed) if ok_e else zc)
                x, lam = P.unscale(pts[-1])
                return finish("done", f"reached the end of the range at {name} = {lam:.10g} after {len(pts) - 1} steps")
            z, t, Jz = zc, t_new, Jc
            accept(z)
            if it <= 3:
                ds = min(ds * 1.6, opts.ds_max)
            elif it >= 6:
                ds = max(ds * 0.6, opts.ds_min)
        x, lam = P.unscale(z)
        return finish("max_steps", f"stopped at {name} = {lam:.10g}: the step cap max_steps = {opts.max_steps} "
                                   "was reached before the end of the range")
    except Stop:
        x, lam = P.unscale(pts[-1])
        return finish(STOPPED, f"stopped by the caller at {name} = {lam:.10g} after {len(pts)} points")


def branch_switch(residual: Callable, branch: Branch, index: int, h: float | None = None, jacobian=None,
                  side: int = +1):
    """A point and tangent on the branch bifurcating at the located branch point ``index``.

    The null space of ``[J_x J_lam]`` at a simple branch point is two-dimensional: the branch's
    own tangent and a second direction ``phi`` orthogonal to it.  The point is corrected on the
    hyperplane ``phi . (z - z*) = side * h`` from ``z* + side h phi`` (scaled variables of the
    branch's options); for a pitchfork ``phi`` is the new branch's tangent, for a transcritical
    branch point the corrector finds the crossing branch on that hyperplane.

    Parameters
    ----------
    residual, jacobian :
        As for :func:`continuation`.
    branch : Branch
        Continued with ``detect_branch_points=True``.
    index : int
        One of ``branch.branch_points()``.
    h : float, optional
        Distance from the branch point (scaled); default ``2 * options.ds``.
    side : {+1, -1}
        Which side of the branch point.

    Returns
    -------
    (x, lam, tangent0) or None
        ``tangent0`` (scaled) for :func:`continuation`; None when the corrector fell back onto
        the original branch or did not converge.
    """
    if index not in branch.bp_tangents:
        raise ParameterError("index", index, f"the index of a located branch point: {branch.branch_points()}")
    if side not in (1, -1):
        raise ParameterError("side", side, "+1 or -1")
    opts = branch.options
    n = branch.x.shape[1]
    P = _Counted(residual, jacobian, n, opts)
    z0 = np.append(branch.x[index] / P.xs, branch.lam[index] / P.ls)
    t0 = np.asarray(branch.bp_tangents[index])
    J = P.J(z0)
    V = np.linalg.svd(J)[2]
    cands = [v - (v @ t0) * t0 for v in V[-2:]]
    phi = max(cands, key=np.linalg.norm)
    phi = side * phi / np.linalg.norm(phi)
    h = 2.0 * opts.ds if h is None else float(h)
    z, it, ok, Jc = _correct(P, z0 + h * phi, phi, z0, h, opts)
    if not ok:
        return None
    # fell back onto the original branch: its points near z0 lie along t0, not phi
    near = np.column_stack([branch.x / P.xs[None, :], branch.lam / P.ls])
    if np.min(np.linalg.norm(near - z[None, :], axis=1)) < 0.25 * h:
        return None
    t = _tangent(Jc, phi)
    x, lam = P.unscale(z)
    return x, lam, t
