"""Branches of periodic orbits: following one in a parameter, and the period-doubled branch.

:func:`follow_orbits` continues the orbit at ``vary = start`` to ``stop`` (:class:`._Tracker`);
when a frequency is the parameter, ``T`` changes along the branch: the residual integrates over
``T(lam)`` from the fixed forcing phase ``t = 0``, so it is smooth in ``lam`` and no rescaling of
time is needed.  Unit-circle crossings of the Floquet multipliers label the branch
(docs/physics.md section 7).  Public names are re-exported by :mod:`pendabsorb.dynamics.orbits`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..integrate import integrate_raw
from ..model import equations as models
from ..model.parameters import Parameters
from .continuation import ContinuationOptions, newton
from .forcing import check_vary, params_with
from .shooting import (
    OrbitOptions,
    _check_common,
    _check_multiple,
    _newton_orbit,
    _periodic_orbit_impl,
    _Shooting,
    floquet_multipliers,
    forcing_period,
)
from .sweeps import settle
from .tracker import _TRACK_MIN, _TRACK_PER_ROW, OrbitBranch, _branch_result, _Scales, _Tracker

__all__ = ["follow_orbits", "locate_period_doubling", "follow_period_doubled"]


def _linear_estimate(params: Parameters, model: str, vary: str | None = None, values=None):
    """(phi, u) amplitudes of ``model``'s own linearisation (its frequencies and inertia), each
    forcing on its own coordinate: a size estimate for scaling the arclength.

    With ``vary`` one of ``Omega1, Omega, F, a, b`` and ``values`` an array, the estimates at
    those values (arrays; nothing else in the linearisation depends on them).
    """
    r = params.reduced
    w1, w2 = params.omega_linear(model)
    I0 = r.inertia0[model]
    G0 = 1.0 / r.ellc + r.beta * r.u_s[model]
    v = {"Omega1": params.Omega1, "Omega": params.Omega, "F": params.F, "a": params.a, "b": params.b}
    if vary is not None:
        v[vary] = np.asarray(values, dtype=float)
    f = r.f * (v["F"] / params.F) if params.F > 0 else v["F"] / (params.ell**2 * (params.m + params.M))
    phi = u = 0.0
    W1, W = v["Omega1"], v["Omega"]
    phi = phi + np.where((v["F"] > 0) & (W1 > 0), f / np.abs(I0 * (w1 * w1 - W1 * W1) + 1j * r.c1 * W1 + 1e-300),
                         0.0)
    piv = (W > 0) & ((v["a"] > 0) | (v["b"] > 0))
    den1 = np.abs(I0 * (w1 * w1 - W * W) + 1j * r.c1 * W) + 1e-300
    den2 = np.abs(w2 * w2 - W * W + 1j * r.c2 * W) + 1e-300
    phi = phi + np.where(piv, W * W * G0 * v["b"] / den1, 0.0)
    u = u + np.where(piv, W * W * v["a"] / den2, 0.0)
    if vary is None:
        return float(phi), float(u)
    return np.broadcast_to(phi, np.shape(values)), np.broadcast_to(u, np.shape(values))


def _scales(S: _Shooting, x0, start, stop, points: int | None, copts: ContinuationOptions | None):
    """Scales of the arclength and the step bounds of a branch from ``start`` to ``stop``.

    Sizes come from the larger of the first orbit and ``model``'s linear response over the
    range, evaluated on a fine grid plus the linear resonance frequencies inside it (closed
    form, cheap; a coarse grid misses a lightly damped peak and then the arclength through it
    is underestimated by its height over the grid's largest value).  ``ds_max`` is that
    arclength over ``max(_TRACK_MIN, 0.35 (points - 1))``: the output density never makes the
    tracking coarser (curvature control refines it where the branch turns).
    Returns ``(_Scales, ds, ds_min, ds_max, max_steps, arc)``.
    """
    d = S.describe(x0, start)
    lo, hi = min(start, stop), max(start, stop)
    grid = list(np.linspace(lo, hi, 401))
    if S.vary in ("Omega", "Omega1"):
        # clusters at the linear resonances: a lightly damped peak is ~c/omega wide
        for w in S.params.omega_linear(S.model):
            if lo < w < hi:
                off = w * np.geomspace(1e-7, 0.3, 80)
                grid += [w] + [v for v in np.concatenate([w - off, w + off]) if lo < v < hi]
    grid = sorted(set(grid))
    lin = []
    if S.vary in ("Omega1", "Omega", "F", "a", "b"):
        lin = np.column_stack(_linear_estimate(S.params, S.model, S.vary, np.asarray(grid)))
    else:  # eps moves every scaled quantity: one parameter set per value
        for lam in grid:
            try:
                P = S.params if lam == S.lam_base else params_with(S.params, S.vary, float(lam))
                lin.append(_linear_estimate(P, S.model))
            except ParameterError:
                continue
    lin = np.array(lin) if len(lin) else np.zeros((1, 2))
    ws = [2 * math.pi / S.setup(lam)[1] * S.multiple for lam in (start, stop)]
    w = max(ws)
    amp_phi = max(d.get("phi_amp", 0.0), float(np.max(lin[:, 0])), 1e-6)
    # the u-equation holds only even powers of phi: a u response the torque drives through phi
    # grows like phi^2, so scale the first orbit's u by (amp_phi/phi_amp0)^2
    phi0, u0 = d.get("phi_amp", 0.0), d.get("u_amp", 0.0)
    # (only when nothing drives u directly, and never beyond the absorber's own length scale)
    direct = S.params.a > 0 or S.vary == "a"
    u_quad = u0 * (amp_phi / phi0) ** 2 if phi0 > 0 and not direct else 0.0
    u_quad = min(u_quad, 0.5 * (S.params.ell + S.params.ell0))
    amp_u = max(u0, u_quad, float(np.max(lin[:, 1])), 0.1 * amp_phi, 1e-7)
    xs = np.array([amp_phi, amp_phi * w, amp_u, amp_u * w])
    span = abs(stop - start)
    if len(lin) == len(grid):
        g = np.asarray(grid)
        Z = np.column_stack([lin[:, :1] / amp_phi, lin[:, :1] / amp_phi, lin[:, 1:] / amp_u,
                             lin[:, 1:] / amp_u, (g - lo) / span])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Z, axis=0), axis=1))])
        arc = float(cum[-1])
        guide = (g, cum)
    else:
        arc, guide = 1.0, None
    n = max(_TRACK_MIN, int(_TRACK_PER_ROW * ((points or 200) - 1)))
    ds_max = max(arc, 1.0) / n
    if copts is not None:
        if copts.x_scale is not None:
            xs = np.asarray(copts.x_scale, float)
        sc = _Scales(xs=xs.copy(), ls=float(copts.lam_scale), w=w, guide=guide)
        return sc, copts.ds, copts.ds_min, copts.ds_max, copts.max_steps, arc
    sc = _Scales(xs=xs, ls=span, w=w, guide=guide)
    return sc, 0.25 * ds_max, 1e-9 * ds_max, ds_max, 40 * n + 2000, arc


def follow_orbits(params: Parameters, *, model: str = "centered", vary: str = "Omega1", start: float,
                  stop: float, x0=None, options: OrbitOptions | None = None,
                  continuation_options: ContinuationOptions | None = None, period_multiple: int = 1,
                  points: int | None = None, on_point=None) -> OrbitBranch:
    """Continue the periodic orbit at ``vary = start`` to ``vary = stop`` (pseudo-arclength).

    Step control (``_Tracker``): the step is sized on the turning of the branch's tangent in
    scaled variables (amplitudes over their size along the range, ``lam`` over the range), so
    narrow peaks and folds are resolved whatever ``points`` is; ``points`` only caps the longest
    step (at least 80 steps per estimated arclength, ``0.35 (points - 1)`` for more points).
    Every tracked orbit is returned; :func:`resonance_orbits` thins curves to about ``points``
    rows.

    Parameters
    ----------
    params : Parameters
        The parameter set; ``vary`` is replaced by ``start`` first.
    model : str
    vary : str
        ``Omega1``, ``Omega`` (rad/s), ``F`` (N m), ``a``, ``b`` (m) or ``eps`` (scaled values
        held, so every small effect moves with it).
    start, stop : float
    x0 : array_like (4,), optional
        Newton start of the first orbit (default as in :func:`periodic_orbit`).
    options : OrbitOptions
    continuation_options : ContinuationOptions, optional
        Overrides ``ds, ds_min, ds_max, max_steps, newton_tol, newton_max_iter, lam_scale,
        x_scale`` of the default step control.
    period_multiple : int
        Follow orbits of ``period_multiple`` forcing periods.
    points : int, optional
        Output density (default 200): the longest step is the estimated arclength over
        ``max(80, 0.35 (points - 1))``.
    on_point : callable, optional
        ``on_point(lam, record) -> bool | None`` after each kept orbit (:mod:`.callback`; points
        stream to a UI as they are computed); ``record`` holds the orbit's statistics
        (:func:`orbit_stats`), ``stable``, ``multipliers``, ``period``, ``monodromy``, ``x`` (the
        state at ``t = 0``), ``index`` (in the branch) and ``label`` (``"fold"``, ``"BP"`` or
        ``""``).  Returning ``False`` stops: the branch so far, this orbit included, comes back
        with status ``"stopped"``.

    Returns
    -------
    OrbitBranch
        Labels ``fold``, ``BP`` (branch point: a multiplier through +1 that is not a fold),
        ``period-doubling``, ``neimark-sacker``; ``status`` is ``"done"`` when the branch reached
        an end of the range (``message`` says which), else ``"max_steps"``, ``"step_too_small"``
        or ``"stopped"`` with the parameter value where it stopped.

    Raises
    ------
    ParameterError
        For bad inputs, quasi-periodic forcing, or when no first orbit is found.
    """
    opts = _check_common(params, model, options)
    check_vary(vary, start, stop)
    _check_multiple(period_multiple)
    if points is not None and (isinstance(points, bool) or not isinstance(points, (int, np.integer))
                               or not 2 <= points <= 1_000_000):
        raise ParameterError("points", points, "an integer in [2, 1000000]")
    if continuation_options is not None and not isinstance(continuation_options, ContinuationOptions):
        raise ParameterError("continuation_options", type(continuation_options).__name__, "a ContinuationOptions")
    p0 = params_with(params, vary, float(start))
    forcing_period(p0, vary=vary, options=opts)
    return _follow_impl(p0, model, vary, float(start), float(stop), x0, opts, continuation_options,
                        period_multiple, points, on_point)


def _first_orbit(p0, model, vary, start, x0, opts, multiple):
    if x0 is None:
        orb = _periodic_orbit_impl(p0, model, None, opts, multiple)
        if not orb.success:
            raise ParameterError("start", start, f"a {vary} where a periodic orbit is found by shooting",
                                 orb.message)
        x0 = orb.x0
    return np.asarray(x0, dtype=float)


def _make_tracker(S, sc, start, stop, ds, ds_min, ds_max, max_steps, opts, copts, on_point=None) -> _Tracker:
    tol = copts.newton_tol if copts is not None else opts.newton_tol
    it = copts.newton_max_iter if copts is not None else 12
    return _Tracker(S, sc, min(start, stop), max(start, stop), ds, ds_min, ds_max, max_steps, tol, it, on_point)


def _follow_impl(p0, model, vary, start, stop, x0, opts, copts, multiple, points, on_point=None,
                 want_tracker=False):
    S = _Shooting(p0, model, vary, multiple, opts)
    x0 = _first_orbit(p0, model, vary, start, x0, opts, multiple)
    sc, ds, ds_min, ds_max, max_steps, _arc = _scales(S, x0, start, stop, points, copts)
    T = _make_tracker(S, sc, start, stop, ds, ds_min, ds_max, max_steps, opts, copts, on_point)
    z0 = T.z_of(x0, start)
    r, J = T.RJ(z0)
    if r is None:
        raise ParameterError("start", start, f"a {vary} where the first orbit can be integrated")
    e = np.zeros(5)
    e[4] = 1.0 if stop > start else -1.0
    t0 = T.tangent(J, e)
    if t0[4] * e[4] < 0:
        t0 = -t0
    res = T.run(z0, t0, J)
    br = _branch_result(res, T, vary, p0, model, multiple, start, stop)
    return (br, T, res) if want_tracker else br


def locate_period_doubling(branch: OrbitBranch, index: int, options: OrbitOptions | None = None) -> dict:
    """Refine a ``period-doubling`` label: the lam where ``det(M + I) = 0`` (a multiplier at -1).

    Secant (Illinois) iteration in ``lam`` between the labelled point and the neighbour across
    which ``det(M + I)`` changes sign; each trial point is a Newton shooting solve at fixed lam.

    Returns
    -------
    dict
        ``lam, x0, multipliers, monodromy, residual`` (the final ``det(M + I)``).
    """
    opts = options or OrbitOptions()
    S = _Shooting(branch.params, branch.model, branch.vary, branch.period_multiple, opts)
    g = np.real(np.prod(branch.multipliers + 1.0, axis=1))
    pair = None
    for a, b in ((index - 1, index), (index, index + 1), (index - 2, index - 1), (index + 1, index + 2)):
        if 0 <= a and b < len(branch) and g[a] * g[b] <= 0:
            pair = (a, b)
            break
    if pair is None:
        raise ParameterError("index", index, "a period-doubling label with det(M + I) changing sign beside it")
    a, b = pair
    la, lb, xa, xb, fa, fb = branch.lam[a], branch.lam[b], branch.x0[a], branch.x0[b], g[a], g[b]
    best = (la, xa, fa) if abs(fa) < abs(fb) else (lb, xb, fb)
    co = ContinuationOptions(newton_tol=opts.newton_tol, newton_max_iter=opts.newton_max_iter)
    for _ in range(40):
        lc = lb - fb * (lb - la) / (fb - fa) if fb != fa else 0.5 * (la + lb)
        if not min(la, lb) < lc < max(la, lb):
            lc = 0.5 * (la + lb)
        w = (lc - la) / (lb - la)
        xc, ok, _ = newton(S.residual, xa + w * (xb - xa), lc, co, jacobian=S.jacobian)
        if not ok:
            break
        fc = float(np.real(np.linalg.det(S.monodromy(xc, lc) + np.eye(4))))
        best = (lc, xc, fc)
        if abs(fc) < 1e-12 or abs(lb - la) < 1e-13 * max(1.0, abs(lc)):
            break
        if fc * fb < 0:
            la, xa, fa = lb, xb, fb
        else:
            fa *= 0.5
        lb, xb, fb = lc, xc, fc
    lam, x, f = best
    Mo = S.monodromy(x, lam)
    return {"lam": float(lam), "x0": np.asarray(x), "multipliers": floquet_multipliers(Mo), "monodromy": Mo,
            "residual": f}


def follow_period_doubled(branch: OrbitBranch, index: int | None = None, *, stop: float | None = None,
                          offset: float = 0.02, options: OrbitOptions | None = None,
                          continuation_options: ContinuationOptions | None = None,
                          points: int | None = None) -> OrbitBranch:
    """Follow the period-2T branch born at a period-doubling point of ``branch``.

    The PD point is refined (:func:`locate_period_doubling`); the period-doubled orbit is then
    sought at ``lam_pd +- offset * span`` by shooting on ``2T`` from the PD orbit perturbed
    along the eigenvector of the multiplier -1 (phi perturbations 0.01, 0.05, 0.2 rad, both
    signs), and failing that from the state where the perturbed orbit, or the motion from
    rest with ``phi = 0.05``, settles (:func:`pendabsorb.dynamics.sweeps.settle`; after a subcritical
    PD the motion jumps to a distant period-2T orbit).  It is continued towards ``stop``
    (default: the end of ``branch`` on the side where it was found).

    Raises
    ------
    ParameterError
        When ``branch`` has no period-doubling label (or ``index`` is not one), or no
        period-2 orbit is found near it.
    """
    opts = options or OrbitOptions()
    pds = branch.indices("period-doubling")
    if index is None:
        if not pds:
            raise ParameterError("branch", "no period-doubling", "a branch with a period-doubling label")
        index = pds[0]
    if index not in pds:
        raise ParameterError("index", index, "an index labelled period-doubling: " + repr(pds))
    vary = branch.vary
    pd = locate_period_doubling(branch, index, opts)
    lam_pd, x_pd = pd["lam"], pd["x0"]
    w, V = np.linalg.eig(pd["monodromy"])
    v = np.real(V[:, np.argmin(np.abs(w + 1))])
    # normalise on the largest of phi and u/L, whichever the eigenvector moves
    L = branch.params.ell + branch.params.ell0
    v = v / max(abs(v[0]), abs(v[2]) / L, 1e-300)
    scale = np.array([max(branch.phi_amp[index], 1e-2)] * 2 + [max(branch.u_amp[index], 1e-3)] * 2)
    lo, hi = float(branch.lam.min()), float(branch.lam.max())
    span = hi - lo
    mult = 2 * branch.period_multiple
    found = None
    trials = [(side, f) for side in (+1, -1) for f in (1.0, 5.0, 15.0)]
    for side, f in trials:
        lam_try = lam_pd + side * f * offset * span
        if not lo <= lam_try <= hi and stop is None:
            continue
        P_try = params_with(branch.params, vary, lam_try)
        S2 = _Shooting(P_try, branch.model, None, mult, opts)
        guesses = [x_pd + sgn * amp * v for amp in (0.01, 0.05, 0.2) for sgn in (1, -1)]
        rest = models.initial_state(P_try, branch.model)
        rest[0] = 0.05
        for g0 in guesses + [x_pd + 0.05 * v, rest]:
            if not any(g0 is g for g in guesses):
                # settle (a subcritical PD jumps to a distant period-2T orbit), then shoot
                st = settle(P_try, model=branch.model, y0=g0)
                if st["diverged"] or st["response_periods"] != 2:
                    continue
                g0 = st["x_end"]
            x, ok, _ = _newton_orbit(S2, g0, None, opts)
            if ok and _is_period_two(S2, x, scale):
                found = (lam_try, x, side)
                break
        if found:
            break
    if found is None:
        raise ParameterError("index", index, "a period-doubling point with a period-2T orbit nearby",
                             "shooting on 2T from the perturbed orbit converged only to the period-T orbit")
    lam_try, x, side = found
    if stop is None:
        stop = hi if side > 0 else lo
        if stop == lam_try:
            stop = lam_try + side * offset * span
    return follow_orbits(branch.params, model=branch.model, vary=vary, start=lam_try, stop=stop, x0=x,
                         options=opts, continuation_options=continuation_options, period_multiple=mult,
                         points=points)


def _is_period_two(S2: _Shooting, x, scale) -> bool:
    """True when the orbit through ``x`` is not already periodic with half its period."""
    pk, T2 = S2.setup(None)
    te = np.array([0.0, 0.5 * T2])
    Y, n_out, status, *_ = integrate_raw(S2.mid, np.asarray(x, float), pk, te, S2.opts.rtol, S2.opts.atol)
    return status == 0 and np.max(np.abs(Y[-1] - x) / scale) > 1e-4


