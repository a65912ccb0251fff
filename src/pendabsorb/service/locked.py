"""The response with the absorber locked at its static equilibrium (``u == u_s``, ``du == 0``).

What the absorber "buys": the page overlays it on the free-absorber response.  The model's own
right-hand side is integrated with the absorber's equation frozen, by fixed-step RK4 on the
run's sample grid (docs/engine.md).  This module imports numpy and numba only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..integrate import guard_numba_cache
from ..model import equations as models
from ..model.parameters import Parameters, _check_model


@njit(cache=True, inline="always")
def _frozen_rhs(mid, t, y, p, out):
    """The model's right-hand side with the absorber's rates ``du/dt``, ``d(du)/dt`` set to 0."""
    models.rhs(mid, t, y, p, out)
    out[2] = 0.0
    out[3] = 0.0


@njit(cache=True, inline="always")
def _shifted(y, c, k, tmp):
    """``tmp = y + c k`` (an RK4 stage's argument)."""
    for j in range(y.shape[0]):
        tmp[j] = y[j] + c * k[j]
    return tmp


@njit(cache=True)
def _rk4_grid(mid, p, y0, t, substeps, out):
    """Classical RK4 on the sample grid ``t`` with ``substeps`` equal steps between samples.

    The absorber is frozen: after every right-hand-side call ``du/dt`` and ``d(du)/dt`` are set
    to 0, so ``u`` stays at its initial value (the static equilibrium ``u_s`` when started
    there) and ``du`` at 0 -- the pendulum then moves with the absorber
    clamped at ``L = ell + ell0 + u_s``.  Writes ``out[i, :]`` = state at ``t[i]``; returns the
    number of samples written before the state left ``|phi| <= 20`` (divergence) or went NaN.
    """
    n = t.shape[0]
    y = y0.copy()
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    out[0, :] = y
    for i in range(1, n):
        h = (t[i] - t[i - 1]) / substeps
        tt = t[i - 1]
        for _ in range(substeps):
            _frozen_rhs(mid, tt, y, p, k1)
            _frozen_rhs(mid, tt + 0.5 * h, _shifted(y, 0.5 * h, k1, tmp), p, k2)
            _frozen_rhs(mid, tt + 0.5 * h, _shifted(y, 0.5 * h, k2, tmp), p, k3)
            _frozen_rhs(mid, tt + h, _shifted(y, h, k3, tmp), p, k4)
            for j in range(4):
                y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            tt += h
        out[i, :] = y
        if not (abs(y[0]) <= 20.0) or not (abs(y[2]) <= 1e6):
            return i + 1
    return n


# the kernel inlines models.rhs: recompile it when models.py changes (see guard_numba_cache)
guard_numba_cache([_rk4_grid], [models.__file__], "service-locked.models-stamp")


def _substeps(params: Parameters, model: str, dt: float, per_period: int = 200) -> int:
    """RK4 substeps per sample so the fastest relevant period gets >= ``per_period`` steps."""
    w1, w2 = params.omega_linear(model)
    wmax = max(w1, w2, params.Omega, params.Omega1, 1e-9)
    h_max = 2 * math.pi / wmax / per_period
    return max(1, int(math.ceil(dt / h_max)))


def locked_response(params: Parameters, model: str, t: np.ndarray, y0: np.ndarray | None = None) -> np.ndarray:
    """Response with the absorber locked at its static equilibrium (u == u_s, du == 0).

    The model's own right-hand side is integrated with the absorber's equation frozen
    (``du/dt = d(du)/dt = 0``) from ``[phi0, dphi0, u_s, 0]``, by fixed-step RK4 with at least
    200 steps per period of the fastest linear or forcing frequency (global error about
    ``(omega h)^4``, about 1e-7 relative, far below plotting resolution).  This is what the
    absorber "buys": compare it with the free-absorber response.

    Parameters
    ----------
    params : Parameters
    model : str
        One of :data:`pendabsorb.model.parameters.MODELS`.
    t : ndarray
        Increasing sample times (s), ``t[0]`` the start.
    y0 : ndarray, optional
        Start state ``[phi, dphi, u, du]`` (model coordinates); default the locked start.

    Returns
    -------
    ndarray, shape (len(t), 4)
        ``[phi, dphi, u, du]`` at ``t``; rows after a divergence are NaN.
    """
    _check_model(model)
    t = np.ascontiguousarray(t, dtype=float)
    if y0 is None:
        y0 = np.array([params.phi0, params.dphi0, params.u_s(model), 0.0])
    return _grid_impl(params, model, t, np.asarray(y0, dtype=float))


def _grid_impl(params, model, t, y0):
    out = np.full((t.shape[0], 4), np.nan)
    if t.shape[0] == 0:
        return out
    dt = float(np.max(np.diff(t))) if t.shape[0] > 1 else 0.0
    sub = _substeps(params, model, dt) if dt > 0 else 1
    _rk4_grid(models.model_id(model), models.pack(params, model), y0, t, sub, out)
    return out
