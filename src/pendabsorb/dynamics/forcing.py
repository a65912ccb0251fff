"""Forcing helpers shared by the periodic orbits and the sweeps of the full equations.

The parameter patch along a branch or a sweep (:func:`params_with`, with the epsilon convention
of docs/physics.md section 4), the period of the forcing (:func:`strobe_period`, one function for
the orbits' strict period and the sweeps' stroboscopic one), the ``linear`` model's exact
frequency response (:func:`linear_response`), and the Fourier statistics of one period
(:func:`orbit_stats`).  This module imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..errors import ParameterError
from ..model.parameters import SCALED_TWIN, Parameters
from .choices import VARY

__all__ = ["VARY", "params_with", "strobe_period", "linear_response", "orbit_stats", "check_vary", "STAT_KEYS",
           "StatColumns"]

_HATS = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat")


def params_with(params: Parameters, vary: str, value: float, other: dict | None = None) -> Parameters:
    """``params`` with ``vary = value`` (and the ``other`` name: value pairs).

    ``eps`` is varied as the scaled entry does (docs/physics.md section 4): the hatted damping,
    forcing and pivot values are held, so every small effect moves with ``eps`` (the
    perturbation engine's convention too); every other name is a physical value.
    """
    vals = dict(other or {})
    vals[vary] = value
    if "eps" in vals:
        sc = params.scaled
        for h in _HATS:
            if SCALED_TWIN[h][0] not in vals:  # a physical value named explicitly wins
                vals[h] = getattr(sc, h)
    return params.with_values(**vals)



# ---- periods --------------------------------------------------------------------------------
def _active(params: Parameters, vary: str | None = None) -> tuple[bool, bool]:
    """(torque on, pivot on); a varied amplitude counts as on (it leaves zero along the branch)."""
    torque = params.Omega1 > 0 and (params.F > 0 or vary == "F")
    pivot = params.Omega > 0 and (params.a > 0 or params.b > 0 or vary in ("a", "b"))
    return torque, pivot


def strobe_period(params: Parameters, max_denominator: int = 12, rational_tol: float = 1e-9, *,
                  vary: str | None = None, strict: bool = False) -> tuple[float, bool]:
    """The period T (s) of the forcing, and whether it is a true period of the forcing.

    ``2 pi/Omega1`` (torque), ``2 pi/Omega`` (pivot), or with both forcings active and
    ``Omega/Omega1 = p/q`` (lowest terms, ``q <= max_denominator``, relative tolerance
    ``rational_tol``) their common period ``T = 2 pi q/Omega1 = 2 pi p/Omega``.

    With ``strict=False`` (the sweeps' stroboscopic period) incommensurate frequencies give the
    torque's period, flagged False, and without forcing amplitudes the period of whichever
    frequency is set.  With ``strict=True`` (the orbits' shooting period) those cases raise,
    as does varying a frequency while both forcings are active.

    Raises
    ------
    ParameterError
        No forcing frequency at all; with ``strict``: no forcing (no periodic orbit to shoot for:
        the free motion has no fixed period), incommensurate frequencies (the response is
        quasi-periodic: only sweeps apply), or ``vary`` a frequency with both forcings active
        (their ratio would change along the branch).
    """
    torque, pivot = _active(params, vary if strict else None)
    if strict and not torque and not pivot:
        raise ParameterError("F", params.F, "a forcing: F > 0 with Omega1 > 0, or a, b > 0 with Omega > 0",
                             "a periodic orbit is a response to periodic forcing; the unforced motion has no "
                             "fixed period")
    if torque and pivot:
        if strict and vary in ("Omega", "Omega1"):
            raise ParameterError("vary", vary, "F, a, b or eps while both the torque and the pivot drive the system",
                                 "varying one frequency makes Omega/Omega1 irrational almost everywhere: the "
                                 "response is quasi-periodic and only sweeps apply")
        r = params.Omega / params.Omega1
        fr = Fraction(r).limit_denominator(max_denominator)
        if fr.numerator > 0 and abs(fr.numerator / fr.denominator - r) <= rational_tol * r:
            return 2 * math.pi * fr.denominator / params.Omega1, True
        if strict:
            raise ParameterError("Omega", params.Omega,
                                 f"Omega/Omega1 = p/q with q <= {max_denominator} (relative tolerance "
                                 f"{rational_tol:g}); here Omega/Omega1 = {r:.12g}",
                                 "the forcing frequencies are incommensurate, so the response is quasi-periodic: "
                                 "there is no periodic orbit to shoot for, only sweeps (method 'sweep') apply")
        return 2 * math.pi / params.Omega1, False
    if torque or (not pivot and params.Omega1 > 0):
        return 2 * math.pi / params.Omega1, True
    if pivot or params.Omega > 0:
        return 2 * math.pi / params.Omega, True
    raise ParameterError("Omega1", params.Omega1, "Omega1 > 0 or Omega > 0 rad/s",
                         "a sweep settles onto the response to periodic forcing; without a forcing frequency "
                         "there is no stroboscopic map")


# ---- the linear model's exact frequency response ------------------------------------------------
def linear_response(params: Parameters) -> dict:
    """Exact steady response of the ``linear`` model (closed form, superposed per forcing).

    The ``linear`` model is ``I0 phi'' + c1 phi' + k phi = f cos(Omega1 t) + Omega^2 G0 b sin(Omega t)``
    and ``v'' + c2 v' + w2^2 v = Omega^2 a cos(Omega t)`` (``v = u - u_s``, ``G0 = 1/ellc + beta u_s``,
    ``k = g G0``, ``I0 = M/(m+M) + beta (ell+ell0+u_s)^2``, ``w2^2 = omega2_lin^2``): for each forcing
    ``Re(Fc e^{i w t})`` the complex amplitudes solve the 2x2 system
    ``(K - w^2 Mm + i w C) Q = Fc`` with ``Mm = diag(I0, 1)``, ``C = diag(c1, c2)``, ``K = diag(k, w2^2)``.

    Returns
    -------
    dict
        ``{"terms": [(w, Q_phi, Q_v), ...], "x0": state at t = 0 (u includes u_s),
        "phi_amp", "u_amp"}`` (amplitudes are exact half peak-to-peak values when one
        frequency is present, else the sum of the moduli, an upper bound).
    """
    r = params.reduced
    us = r.u_s["linear"]
    G0 = 1.0 / r.ellc + r.beta * us
    Mm = np.diag([r.inertia0["linear"], 1.0])
    C = np.diag([r.c1, r.c2])
    K = np.diag([params.g * G0, r.omega2_lin["linear"] ** 2])
    forcings = []
    if params.F > 0 and params.Omega1 > 0:
        forcings.append((params.Omega1, np.array([r.f, 0.0], dtype=complex)))
    if params.Omega > 0 and (params.a > 0 or params.b > 0):
        W2 = params.Omega**2
        # sin(W t) = Re(-i e^{iWt})
        forcings.append((params.Omega, np.array([-1j * W2 * G0 * params.b, W2 * params.a], dtype=complex)))
    terms, x0 = [], np.array([0.0, 0.0, us, 0.0])
    for w, Fc in forcings:
        Q = np.linalg.solve(K - w * w * Mm + 1j * w * C, Fc)
        terms.append((w, complex(Q[0]), complex(Q[1])))
        x0 += np.array([Q[0].real, (1j * w * Q[0]).real, Q[1].real, (1j * w * Q[1]).real])
    return {"terms": terms, "x0": x0, "phi_amp": sum(abs(q[1]) for q in terms),
            "u_amp": sum(abs(q[2]) for q in terms)}


# ---- Fourier statistics of one period ---------------------------------------------------------
def _extrema(c: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Max and min of the trigonometric interpolant with rfft coefficients ``c`` of samples ``y``.

    Sampled extrema are off by O((pi/N)^2) relative; Newton on the interpolant's derivative
    from the best samples makes half peak-to-peak spectrally accurate (quadratic convergence
    from within half a sample: three or four iterations).
    """
    N = len(y)
    ik = 2j * np.pi * np.arange(len(c))
    ck = 2.0 * c
    ck[0] = c[0]
    if N % 2 == 0:
        ck[-1] = c[-1]
    out = []
    for j0 in (int(np.argmax(y)), int(np.argmin(y))):
        tau = j0 / N  # fraction of the period
        for _ in range(6):
            v1 = ck * ik * np.exp(ik * tau)
            d1 = v1.sum().real
            d2 = (v1 * ik).sum().real
            if d2 == 0:
                break
            step = -d1 / d2
            if abs(step) > 1.0 / N:  # stay in the sample's neighbourhood
                break
            tau += step
            if abs(step) < 1e-13:
                break
        out.append(float((ck * np.exp(ik * tau)).sum().real))
    return out[0], out[1]


def orbit_stats(Y: np.ndarray, period: float, params: Parameters, model: str) -> dict:
    """Amplitude (half peak-to-peak), RMS of the fluctuation, mean and harmonics of one period.

    Parameters
    ----------
    Y : ndarray (N, >= 4)
        ``N`` uniform samples of ``[phi, dphi, u, du]`` over one period, end point excluded.
    period : float
        The orbit's period (s).

    Returns
    -------
    dict
        ``phi_amp, u_amp`` (rad, m), ``phi_rms, u_rms`` (RMS of ``x - mean``), ``phi_mean,
        u_mean``, and ``a1, a2``: the amplitudes of the phi harmonic nearest omega1 and of the u
        harmonic nearest omega2 (linear frequencies of ``model``), divided by eps (the scaled
        amplitudes of the multiple-scales solution, docs/physics.md section 4).
    """
    N = Y.shape[0]
    wb = 2 * math.pi / period
    w1, w2 = params.omega_linear(model)
    out = {}
    for name, col, wj, key in (("phi", 0, w1, "a1"), ("u", 2, w2, "a2")):
        y = Y[:, col]
        c = np.fft.rfft(y) / N
        ymax, ymin = _extrema(c, y)
        mean = float(c[0].real)
        out[f"{name}_amp"] = 0.5 * (ymax - ymin)
        out[f"{name}_rms"] = float(np.sqrt(np.mean((y - mean) ** 2)))
        out[f"{name}_mean"] = mean
        kh = min(max(1, int(round(wj / wb))), len(c) - 1)
        out[key] = float(2 * abs(c[kh])) / params.eps
    return out


STAT_KEYS = ("phi_amp", "u_amp", "phi_rms", "u_rms", "phi_mean", "u_mean", "a1", "a2")
"""The statistics of :func:`orbit_stats`, one column each in a branch of orbits or a sweep."""


@dataclass(frozen=True)
class StatColumns:
    """Per point of a branch or a sweep, the statistics of :func:`orbit_stats` (ndarray (k,) each):
    ``phi_amp, u_amp`` (half peak-to-peak, rad, m), ``phi_rms, u_rms``, ``phi_mean, u_mean`` and the
    scaled harmonics ``a1, a2``."""

    phi_amp: np.ndarray
    u_amp: np.ndarray
    phi_rms: np.ndarray
    u_rms: np.ndarray
    phi_mean: np.ndarray
    u_mean: np.ndarray
    a1: np.ndarray
    a2: np.ndarray


def check_vary(vary: str, start: float, stop: float) -> None:
    """Refuse a parameter name outside :data:`VARY` or a range it cannot take (``start != stop``)."""
    if vary not in VARY:
        raise ParameterError("vary", vary, "one of " + ", ".join(VARY))
    for name, v in (("start", start), ("stop", stop)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
            raise ParameterError(name, v, "a finite real number")
    if start == stop:
        raise ParameterError("stop", stop, f"stop != start = {start!r}")
    lo = min(start, stop)
    if vary == "eps" and not (0 < lo and max(start, stop) <= 0.5):
        raise ParameterError("start" if not 0 < start <= 0.5 else "stop", lo, "0 < eps <= 0.5")
    if vary != "eps" and lo < 0:
        raise ParameterError("start" if start < 0 else "stop", lo, f"{vary} >= 0")
    if vary in ("Omega", "Omega1") and lo <= 0:
        raise ParameterError("start" if start <= 0 else "stop", lo, f"{vary} > 0 rad/s")
