"""Up/down sweeps of the full equations, stroboscopic (Poincare) sections and spectra.

A sweep steps a parameter (``Omega1``, ``Omega``, ``F``, ``a``, ``b`` or ``eps``) through a list
of values, continuing the state from one value to the next as an experiment does, and at each
value integrates until the transient has died out: the stroboscopic map ``x_k = x(kT)`` (``T``
the forcing period) has converged.  Convergence is judged on the estimated *distance* to the
fixed point, not on the last step alone: with light damping the map contracts by
``rho ~ 1 - c T/2`` per period, so ``|x_{k+1} - x_k|`` understates the distance by ``1/(1-rho)``;
``rho`` is estimated from the decay of the differences over each chunk of periods (the
geometric tail, as in Aitken's method).  A period-2 response (``x_{k+2} = x_k``) is recognised
too.  Each point then records amplitude (half peak-to-peak), RMS of the fluctuation and mean of
``phi`` and ``u`` over one response period, and the harmonics ``a1, a2``.  Up and down sweeps
through a fold region settle on different branches: the jumps and the hysteresis loop.

Two engines run the same algorithm with the same settle criterion: ``"compiled"`` (the numba
DOP853 of :mod:`pendabsorb.integrate`) and ``"scipy"`` (``solve_ivp(method="DOP853")`` on
:func:`pendabsorb.model.equations.rhs_python`), the baseline of ``bench/sweep.py``.

Poincare sections and spectra are in :mod:`.sections` (re-exported here).  This module imports
numpy and scipy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..integrate import integrate_raw
from ..model import equations as models
from ..model.parameters import Parameters, _check_model
from .callback import STOPPED, OnPoint, Outcome, Stop, report
from .forcing import (
    STAT_KEYS,
    VARY,
    StatColumns,
    check_vary,
    linear_response,
    orbit_stats,
    params_with,
    strobe_period,
)
from .sections import WINDOWS, PoincareSection, Spectrum, poincare, spectrum, trajectory_spectrum

__all__ = ["SweepOptions", "SweepBranch", "SweepResult", "sweep", "settle", "strobe_period", "poincare",
           "PoincareSection", "spectrum", "Spectrum", "trajectory_spectrum", "WINDOWS", "OnPoint"]


@dataclass(frozen=True)
class SweepOptions:
    """Options of the settling integration at each sweep point.

    Parameters
    ----------
    rtol, atol : float
        Integration tolerances.
    settle_tol : float
        Settled when the estimated distance of the stroboscopic map to its fixed point is below
        ``settle_tol`` times the response size (per component: amplitude, or ``amp_floor``).
    min_periods, max_periods : int
        Forcing periods integrated at least / at most per point (the cap: then ``settled`` is
        False and the statistics are those of the last ``record_unsettled`` periods).
    chunk_periods : int
        Periods per integration call (the convergence test runs once per chunk).
    samples_per_period : int
        Samples of the recorded period (amplitudes from the trigonometric interpolant).
    record_unsettled : int
        Periods recorded for a point that did not settle (quasi-periodic or chaotic motion).
    amp_floor : tuple of float
        Smallest (phi, u) sizes (rad, m) used to scale the differences: the absolute floor of
        the criterion when a coordinate is at rest.
    noise_factor : float
        Differences below ``noise_factor * (atol + rtol |x|)`` are the integration's own noise
        over one period and count as zero.
    engine : {"compiled", "scipy"}
    """

    rtol: float = 1e-9
    atol: float = 1e-11
    settle_tol: float = 1e-5
    min_periods: int = 20
    max_periods: int = 20_000
    chunk_periods: int = 50
    samples_per_period: int = 64
    record_unsettled: int = 20
    amp_floor: tuple = (1e-5, 1e-6)
    noise_factor: float = 300.0
    engine: str = "compiled"

    def __post_init__(self):
        for name in ("rtol", "atol", "settle_tol", "noise_factor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, f"a finite {name} > 0")
        for name, lo, hi in (("min_periods", 1, 10**8), ("max_periods", 1, 10**8), ("chunk_periods", 3, 100_000),
                             ("samples_per_period", 8, 4096), ("record_unsettled", 1, 100_000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise ParameterError(name, v, f"an integer in [{lo}, {hi}]")
        if self.max_periods < self.min_periods:
            raise ParameterError("max_periods", self.max_periods, f"max_periods >= min_periods = {self.min_periods}")
        if self.engine not in ("compiled", "scipy"):
            raise ParameterError("engine", self.engine, "compiled or scipy")
        fl = tuple(float(v) for v in self.amp_floor)
        if len(fl) != 2 or not all(math.isfinite(v) and v > 0 for v in fl):
            raise ParameterError("amp_floor", self.amp_floor, "two finite positive sizes (phi rad, u m)")
        object.__setattr__(self, "amp_floor", fl)


# ---- one point -------------------------------------------------------------------------------
class _Integrator:
    """The two engines behind one call: strobe/dense samples from ``x`` over ``t_eval``."""

    def __init__(self, params: Parameters, model: str, opts: SweepOptions):
        self.params, self.model, self.opts = params, model, opts
        self.mid = models.model_id(model)
        self.pk = models.pack(params, model)
        self.n_rhs = 0
        self.n_calls = 0
        self._f = None

    def run(self, x, t_eval):
        self.n_calls += 1
        if self.opts.engine == "compiled":
            Y, n_out, status, _s, _a, _r, n_rhs = integrate_raw(self.mid, x, self.pk, t_eval, self.opts.rtol,
                                                                 self.opts.atol)
            self.n_rhs += n_rhs
            return (Y if status == 0 and n_out == len(t_eval) else None)
        from scipy.integrate import solve_ivp

        if self._f is None:
            self._f = models.rhs_python(self.params, self.model)
        sol = solve_ivp(self._f, (t_eval[0], t_eval[-1]), x, method="DOP853", t_eval=t_eval, rtol=self.opts.rtol,
                        atol=self.opts.atol)
        self.n_rhs += sol.nfev
        if sol.status != 0 or sol.y.shape[1] != len(t_eval) or not np.all(np.isfinite(sol.y)):
            return None
        return sol.y.T


@dataclass(frozen=True)
class _Point:
    x_end: np.ndarray
    stats: dict
    settled: bool
    response_periods: int  # 1, 2, or 0 when not settled
    periods: int  # forcing periods integrated
    distance: float  # estimated relative distance to the fixed point at the end
    diverged: bool


def _settle_impl(I: _Integrator, x, T: float, scale: np.ndarray, opts: SweepOptions) -> _Point:
    m = opts.chunk_periods
    te = np.arange(m + 1) * T
    periods = 0
    est = math.inf
    resp = 0
    while periods < opts.max_periods:
        Y = I.run(x, te)
        if Y is None:
            return _Point(x_end=np.full(4, np.nan), stats={}, settled=False, response_periods=0, periods=periods,
                          distance=math.inf, diverged=True)
        periods += m
        x = Y[-1].copy()
        # per-period and per-two-period differences of the stroboscopic map, less the
        # integration's own noise over a period (~steps x local tolerance), scaled
        noise = opts.noise_factor * (opts.atol + opts.rtol * np.abs(Y[-1]))
        est1 = _distance(_scaled_diffs(Y, 1, noise, scale))
        # the period-2 test only when period 1 has not settled (saves a pass per chunk)
        est2 = _distance(_scaled_diffs(Y, 2, noise, scale)) if est1 > opts.settle_tol else math.inf
        est = min(est1, est2)
        if periods >= opts.min_periods and est <= opts.settle_tol:
            resp = 1 if est1 <= opts.settle_tol else 2
            break
    settled = resp > 0
    n_rec = resp if settled else opts.record_unsettled
    N = opts.samples_per_period * n_rec
    te = np.linspace(0.0, n_rec * T, N + 1)
    Y = I.run(x, te)
    if Y is None:
        return _Point(x_end=np.full(4, np.nan), stats={}, settled=False, response_periods=0, periods=periods,
                      distance=est, diverged=True)
    if settled:
        stats = orbit_stats(Y[:N], n_rec * T, I.params, I.model)
    else:
        stats = _window_stats(Y[:N], n_rec * T, I.params, I.model)
    return _Point(x_end=Y[-1].copy(), stats=stats, settled=settled, response_periods=resp, periods=periods,
                  distance=est, diverged=False)


def _scaled_diffs(Y: np.ndarray, lag: int, noise: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """max_i (|Y[k+lag, i] - Y[k, i]| - noise_i)^+ / scale_i for each k (in place, few temporaries)."""
    A = np.subtract(Y[lag:], Y[:-lag])
    np.abs(A, out=A)
    A -= noise
    np.maximum(A, 0.0, out=A)
    A /= scale
    return A.max(axis=1)


def _distance(d: np.ndarray) -> float:
    """Estimated distance to the fixed point from the last difference and the decay rate."""
    if len(d) < 3 or not np.all(np.isfinite(d)):
        return math.inf
    half = len(d) // 2
    a, b = float(d[:half].max()), float(d[half:].max())  # maxima over halves: robust to oscillating decay
    if b == 0.0:
        return 0.0
    if a <= 0:
        return float(d[-1])
    rho = min((b / a) ** (1.0 / max(len(d) - half, 1)), 0.9999)
    return b / (1.0 - rho)


def _window_stats(Y, window, params, model) -> dict:
    """Statistics over a window that is not a period: sampled extrema, RMS, mean, and the
    harmonics of a Hann-windowed FFT at the linear frequencies."""
    out = {}
    w1, w2 = params.omega_linear(model)
    dt = window / len(Y)
    for name, col, wj, key in (("phi", 0, w1, "a1"), ("u", 2, w2, "a2")):
        y = Y[:, col]
        mean = float(np.mean(y))
        out[f"{name}_amp"] = 0.5 * float(np.max(y) - np.min(y))
        out[f"{name}_rms"] = float(np.sqrt(np.mean((y - mean) ** 2)))
        out[f"{name}_mean"] = mean
        sp = spectrum(y, dt, window="hann")
        out[key] = float(sp.amplitude[np.argmin(np.abs(sp.omega - wj))]) / params.eps
    return out


def _scale(stats: dict | None, lin: dict, T: float, opts: SweepOptions) -> np.ndarray:
    w = 2 * math.pi / T
    ap = max(stats.get("phi_amp", 0.0) if stats else 0.0, lin.get("phi_amp", 0.0), opts.amp_floor[0])
    au = max(stats.get("u_amp", 0.0) if stats else 0.0, lin.get("u_amp", 0.0), opts.amp_floor[1])
    return np.array([ap, ap * w, au, au * w])


def settle(params: Parameters, *, model: str = "centered", y0=None, options: SweepOptions | None = None) -> dict:
    """Integrate from ``y0`` (default the parameters' initial state) until settled; statistics.

    Returns
    -------
    dict
        ``phi_amp, u_amp, phi_rms, u_rms, phi_mean, u_mean, a1, a2, settled, response_periods,
        periods, distance, diverged, x_end, n_rhs``.
    """
    opts = options or SweepOptions()
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    x = models.initial_state(params, model) if y0 is None else np.asarray(y0, dtype=float).ravel()
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise ParameterError("y0", y0, "4 finite numbers [phi, dphi, u, du]")
    T, _ = strobe_period(params)
    I = _Integrator(params, model, opts)
    pt = _settle_impl(I, x, T, _scale(None, _lin(params), T, opts), opts)
    out = dict(pt.stats)
    out.update(settled=pt.settled, response_periods=pt.response_periods, periods=pt.periods, distance=pt.distance,
               diverged=pt.diverged, x_end=pt.x_end, n_rhs=I.n_rhs)
    return out


def _lin(params: Parameters) -> dict:
    try:
        return linear_response(params)
    except (ParameterError, np.linalg.LinAlgError):
        return {}


# ---- sweeps -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepBranch(StatColumns):
    """One sweep direction: per value, the settled statistics.

    Attributes
    ----------
    values : ndarray (k,)
        Parameter values in the order swept.
    phi_amp, u_amp : ndarray
        Half peak-to-peak (rad, m) over the recorded response period(s).
    phi_rms, u_rms, phi_mean, u_mean, a1, a2 : ndarray
        The other statistics (the fields of :class:`~pendabsorb.dynamics.forcing.StatColumns`).
    settled : ndarray of bool
        The stroboscopic map converged within ``max_periods``.
    response_periods : ndarray of int
        1 (period T), 2 (period 2T) or 0 (not settled).
    periods : ndarray of int
        Forcing periods integrated to settle.
    states : ndarray (k, 4)
        State at the end of each point (the start of the next).
    """

    direction: str
    values: np.ndarray
    settled: np.ndarray
    response_periods: np.ndarray
    periods: np.ndarray
    states: np.ndarray

    def __len__(self) -> int:
        return len(self.values)

    def columns(self, vary: str) -> dict:
        return {vary: self.values, "phi_amp": self.phi_amp, "u_amp": self.u_amp, "phi_rms": self.phi_rms,
                "u_rms": self.u_rms, "phi_mean": self.phi_mean, "u_mean": self.u_mean, "a1": self.a1,
                "a2": self.a2, "settled": self.settled.astype(float),
                "response_periods": self.response_periods.astype(float), "periods": self.periods.astype(float)}


@dataclass(frozen=True)
class SweepResult(Outcome):
    """Up and/or down sweep of ``vary`` with the options, counts and parameters that made it."""

    vary: str
    up: SweepBranch | None
    down: SweepBranch | None
    n_points: int
    n_rhs: int
    n_calls: int
    params: Parameters
    model: str
    options: SweepOptions = field(repr=False)


def sweep(params: Parameters, *, model: str = "centered", vary: str = "Omega1", values, direction: str = "both",
          y0=None, options: SweepOptions | None = None, on_point: OnPoint | None = None) -> SweepResult:
    """Sweep ``vary`` up and/or down through ``values``, continuing the state point to point.

    Parameters
    ----------
    params : Parameters
    model : str
    vary : str
        One of :data:`pendabsorb.dynamics.orbits.VARY`.
    values : array_like
        The values (any order; the up sweep takes them ascending, the down sweep descending).
    direction : {"both", "up", "down"}
        ``both``: up from ``y0``, then down from where the up sweep ended.
    y0 : array_like (4,), optional
        Start state (default: the parameters' initial state at the first value).
    options : SweepOptions
    on_point : callable, optional
        ``on_point(value, record) -> bool | None`` after each settled (or capped) value
        (:mod:`.callback`), so a caller can stream every point as it comes.  ``record`` holds
        ``<vary>`` (= ``value``), ``direction`` (``"up"`` or ``"down"``), the statistics
        ``phi_amp, u_amp, phi_rms, u_rms, phi_mean, u_mean, a1, a2`` (NaN where the point
        diverged), ``settled`` (bool), ``response_periods`` (1, 2, or 0 when not settled),
        ``periods`` (forcing periods integrated), ``diverged`` (bool), ``x`` (the state at the
        end, where the next value starts), ``done`` and ``total`` (points swept so far and in
        all).  Returning ``False`` stops: the points so far, this one included, are kept and the
        status is ``"stopped"``.

    Returns
    -------
    SweepResult
        Points that diverge are recorded as NaN (status ``"diverged"``, the sweep restarts from
        the initial state).
    """
    opts = options or SweepOptions()
    if not isinstance(opts, SweepOptions):
        raise ParameterError("options", type(opts).__name__, "a SweepOptions")
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    if vary not in VARY:
        raise ParameterError("vary", vary, "one of " + ", ".join(VARY))
    vals = np.asarray(values, dtype=float).ravel()
    if vals.size < 1 or not np.all(np.isfinite(vals)):
        raise ParameterError("values", values, "one or more finite values")
    if vals.size > 1:
        check_vary(vary, float(vals.min()), float(vals.max()))
    if direction not in ("both", "up", "down"):
        raise ParameterError("direction", direction, "both, up or down")
    if y0 is not None:
        y0 = np.asarray(y0, dtype=float).ravel()
        if y0.shape != (4,) or not np.all(np.isfinite(y0)):
            raise ParameterError("y0", y0, "4 finite numbers [phi, dphi, u, du]")
    return _sweep_impl(params, model, vary, np.sort(vals), direction, y0, opts, on_point)


def _sweep_impl(params, model, vary, vals, direction, y0, opts, on_point: OnPoint | None = None) -> SweepResult:
    dirs = ["up", "down"] if direction == "both" else [direction]
    total = len(vals) * len(dirs)
    done = 0
    n_rhs = n_calls = 0
    x = None if y0 is None else y0.copy()
    stats_prev = None
    out = {}
    any_div = False
    stopped = None
    for d in dirs:
        order = vals if d == "up" else vals[::-1]
        cols = {k: [] for k in STAT_KEYS}
        settled, resp, periods, states = [], [], [], []
        for lam in order:
            P = params_with(params, vary, float(lam))
            if x is None:
                x = models.initial_state(P, model)
            T, _ = strobe_period(P)
            I = _Integrator(P, model, opts)
            pt = _settle_impl(I, x, T, _scale(stats_prev, _lin(P), T, opts), opts)
            n_rhs += I.n_rhs
            n_calls += I.n_calls
            for k in cols:
                cols[k].append(pt.stats.get(k, np.nan))
            settled.append(pt.settled)
            resp.append(pt.response_periods)
            periods.append(pt.periods)
            states.append(pt.x_end)
            if pt.diverged:
                any_div = True
                x, stats_prev = None, None  # restart the next point from rest
            else:
                x, stats_prev = pt.x_end, pt.stats
            done += 1
            if on_point is not None:
                record = {vary: float(lam), "direction": d, **{k: float(v[-1]) for k, v in cols.items()},
                          "settled": bool(pt.settled), "response_periods": int(pt.response_periods),
                          "periods": int(pt.periods), "diverged": bool(pt.diverged), "x": pt.x_end.copy(),
                          "done": done, "total": total}
                try:
                    report(on_point, lam, record)
                except Stop:
                    stopped = float(lam)
                    break
        out[d] = SweepBranch(direction=d, values=np.array(order[:len(settled)]), settled=np.array(settled, dtype=bool),
                             response_periods=np.array(resp, dtype=int), periods=np.array(periods, dtype=int),
                             states=np.array(states).reshape(-1, 4),
                             **{k: np.array(v, dtype=float) for k, v in cols.items()})
        if stopped is not None:
            break
    n_unsettled = sum(int(np.sum(~b.settled)) for b in out.values())
    status = STOPPED if stopped is not None else ("diverged" if any_div else "done")
    msg = (f"{done} of {total} points swept ({', '.join(out)}); {done - n_unsettled} settled, {n_unsettled} hit "
           f"max_periods = {opts.max_periods}" + ("; some points diverged (NaN)" if any_div else "")
           + (f"; stopped by the caller at {vary} = {stopped:.10g}" if stopped is not None else ""))
    return SweepResult(vary=vary, up=out.get("up"), down=out.get("down"), status=status, message=msg,
                       n_points=done, n_rhs=n_rhs, n_calls=n_calls, params=params, model=model, options=opts)
