"""Stroboscopic (Poincare) sections and amplitude spectra of the full equations' motion.

Public names are re-exported by :mod:`pendabsorb.dynamics.sweeps`.  This module imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..integrate import integrate_raw
from ..model import equations as models
from ..model.parameters import Parameters, _check_model
from .choices import WINDOWS
from .forcing import strobe_period

__all__ = ["PoincareSection", "poincare", "classify_section", "Spectrum", "spectrum", "trajectory_spectrum",
           "WINDOWS"]


# ---- Poincare sections ------------------------------------------------------------------------
@dataclass(frozen=True)
class PoincareSection:
    """Stroboscopic samples ``x(t_k)``, ``t_k = (skip + k + phase) T``."""

    k: np.ndarray
    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    u: np.ndarray
    du: np.ndarray
    period: float
    periodic_forcing: bool
    status: str
    message: str
    n_rhs: int
    params: Parameters
    model: str

    def columns(self) -> dict:
        return {"k": self.k, "t": self.t, "phi": self.phi, "dphi": self.dphi, "u": self.u, "du": self.du}


def poincare(params: Parameters, *, model: str = "centered", periods: int = 500, skip_periods: int = 0,
             phase: float = 0.0, y0=None, frequency: float | None = None, rtol: float = 1e-9,
             atol: float = 1e-11) -> PoincareSection:
    """Stroboscopic (Poincare) section of the trajectory from ``y0`` (default the initial state).

    Parameters
    ----------
    periods : int
        Number of section points (1 .. 10^6).
    skip_periods : int
        Periods skipped first (transient).
    phase : float
        Section phase as a fraction of the period, in [0, 1).
    frequency : float, optional
        Strobe at ``2 pi/frequency`` (rad/s) instead of the forcing period (which is the common
        period, or the torque's for quasi-periodic forcing).
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    for name, v, lo, hi in (("periods", periods, 1, 10**6), ("skip_periods", skip_periods, 0, 10**7)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
            raise ParameterError(name, v, f"an integer in [{lo}, {hi}]")
    if not (isinstance(phase, (int, float)) and 0.0 <= phase < 1.0):
        raise ParameterError("phase", phase, "0 <= phase < 1 (fraction of the period)")
    if frequency is not None:
        if not (isinstance(frequency, (int, float)) and math.isfinite(frequency) and frequency > 0):
            raise ParameterError("frequency", frequency, "a strobe frequency > 0 rad/s")
        T, periodic = 2 * math.pi / frequency, True
    else:
        T, periodic = strobe_period(params)
    x = models.initial_state(params, model) if y0 is None else np.asarray(y0, dtype=float).ravel()
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise ParameterError("y0", y0, "4 finite numbers [phi, dphi, u, du]")
    k = np.arange(periods)
    t = (skip_periods + k + phase) * T
    te = np.concatenate([[0.0], t]) if t[0] > 0 else t
    if len(te) < 2:
        te = np.array([0.0, T * 1e-12]) if t[0] == 0 else te
    Y, n_out, status, _s, _a, _r, n_rhs = integrate_raw(models.model_id(model), x, models.pack(params, model), te,
                                                        rtol, atol)
    Y = Y[len(te) - len(t):]
    n_ok = max(0, n_out - (len(te) - len(t)))
    msg = f"{n_ok} section points, period {T:.10g} s" + ("" if periodic else
                                                          " (torque period: the forcing is quasi-periodic)")
    if status != 0:
        msg = f"integration stopped after {n_ok} section points (status {status}): the motion diverged"
    return PoincareSection(k=k[:n_ok], t=t[:n_ok], phi=Y[:n_ok, 0], dphi=Y[:n_ok, 1], u=Y[:n_ok, 2],
                           du=Y[:n_ok, 3], period=T, periodic_forcing=periodic,
                           status="success" if status == 0 else "diverged", message=msg, n_rhs=n_rhs,
                           params=params, model=model)


# ---- spectra ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Spectrum:
    """One-sided amplitude spectrum: a sinusoid ``A cos(w t)`` on a bin shows ``amplitude = A``.

    Attributes
    ----------
    omega : ndarray
        Angular frequencies (rad/s); ``freq = omega/(2 pi)`` (Hz).
    amplitude : ndarray
        ``2 |sum w_j x_j e^{-i omega t_j}| / sum w_j`` (DC: without the 2), corrected for the
        window's coherent gain.
    window : str
    n : int
    dt : float
    """

    omega: np.ndarray
    amplitude: np.ndarray
    window: str
    n: int
    dt: float

    @property
    def freq(self) -> np.ndarray:
        return self.omega / (2 * math.pi)

    def peak(self) -> tuple[float, float]:
        """(omega, amplitude) of the largest non-DC line."""
        j = 1 + int(np.argmax(self.amplitude[1:])) if len(self.amplitude) > 1 else 0
        return float(self.omega[j]), float(self.amplitude[j])


def _window(name: str, n: int) -> np.ndarray:
    if name == "hann":
        return np.hanning(n + 1)[:-1] if n > 1 else np.ones(n)  # periodic form: exact coherent gain 1/2
    if name == "hamming":
        return np.hamming(n + 1)[:-1] if n > 1 else np.ones(n)
    if name == "blackman":
        return np.blackman(n + 1)[:-1] if n > 1 else np.ones(n)
    return np.ones(n)


def spectrum(x, dt: float, *, window: str = "hann", detrend: bool = True) -> Spectrum:
    """Windowed FFT amplitude spectrum of uniformly sampled ``x`` (sample step ``dt`` s).

    Parameters
    ----------
    x : array_like (n,), n >= 4
    dt : float
        Sample step (s), > 0.
    window : {"hann", "hamming", "blackman", "rect"}
    detrend : bool
        Remove the mean first (the DC line is then the removed mean).
    """
    y = np.asarray(x, dtype=float).ravel()
    if y.size < 4 or not np.all(np.isfinite(y)):
        raise ParameterError("x", f"{y.size} samples", "at least 4 finite samples")
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        raise ParameterError("dt", dt, "a sample step > 0 s")
    if window not in WINDOWS:
        raise ParameterError("window", window, "one of " + ", ".join(WINDOWS))
    mean = float(np.mean(y)) if detrend else 0.0
    w = _window(window, y.size)
    X = np.fft.rfft((y - mean) * w)
    amp = 2.0 * np.abs(X) / np.sum(w)
    amp[0] = abs(mean) if detrend else amp[0] / 2.0
    if y.size % 2 == 0:
        amp[-1] /= 2.0
    omega = 2 * math.pi * np.fft.rfftfreq(y.size, dt)
    return Spectrum(omega=omega, amplitude=amp, window=window, n=int(y.size), dt=float(dt))


def trajectory_spectrum(traj, *, t_from: float | None = None, window: str = "hann") -> dict:
    """Spectra of ``phi`` and ``u`` of a :class:`~pendabsorb.integrate.Trajectory` from ``t_from``.

    Returns
    -------
    dict
        ``{"omega": ..., "phi": amplitudes, "u": amplitudes, "window": window}``.
    """
    t = np.asarray(traj.t)
    if len(t) < 4:
        raise ParameterError("trajectory", len(t), "at least 4 samples")
    dts = np.diff(t)
    dt = float(dts.mean())
    if np.max(np.abs(dts - dt)) > 1e-9 * max(dt, 1.0):
        raise ParameterError("trajectory", "non-uniform", "uniformly sampled times")
    i0 = 0 if t_from is None else int(np.searchsorted(t, t_from))
    if len(t) - i0 < 4:
        raise ParameterError("t_from", t_from, f"a time leaving >= 4 samples (t_end = {t[-1]:g} s)")
    sp = spectrum(np.asarray(traj.phi)[i0:], dt, window=window)
    su = spectrum(np.asarray(traj.u)[i0:], dt, window=window)
    return {"omega": sp.omega, "phi": sp.amplitude, "u": su.amplitude, "window": window}


# ---- what a section shows -----------------------------------------------------------------------
def _geometric_decay(e: np.ndarray) -> float | None:
    """Rate ``s`` (per period, < 0) at which a sequence is still shrinking at its end, else None.

    Compares the root-mean-square size of ``e`` over the record's last quarter with the quarter
    before, and that one with the first half (rms, not the values: beats between two decaying
    modes make ``e`` itself swing by a factor of ten).  A decay towards a repeating state keeps
    shrinking; an approach to a closed curve (a torus) or a chaotic set levels off (ratio ~ 1).
    """
    e = np.asarray(e, float)
    if len(e) < 24 or not np.all(np.isfinite(e)):
        return None
    q = len(e) // 4
    rms = lambda v: float(np.sqrt(np.mean(v**2)))
    r_half, r_a, r_b = rms(e[:len(e) - 2 * q]), rms(e[-2 * q:-q]), rms(e[-q:])
    if r_b <= 0 or r_a <= 0 or not (r_b < 0.8 * r_a and r_a < r_half):
        return None
    return math.log(r_b / r_a) / q


def _spectral_concentration(Y: np.ndarray) -> float:
    """Share of the section sequence's power (about its mean) in its strongest tenth of frequencies.

    A quasi-periodic section is a smooth function of ``k ρ`` (ρ irrational): its power sits in
    a few lines (ρ and its harmonics), share near 1; a chaotic or random sequence spreads it (a
    white sequence puts about a third in its strongest tenth).
    """
    Z = Y - Y.mean(axis=0)
    w = np.hanning(len(Z))[:, None]
    P = np.abs(np.fft.rfft(Z * w, axis=0)) ** 2
    total = P.sum()
    if total <= 0:
        return 1.0
    nb = max(3, int(math.ceil(0.1 * len(P))))
    top = np.sort(P, axis=0)[::-1][:nb].sum()
    return float(top / total)


def classify_section(X: np.ndarray, scale: np.ndarray, periodic_forcing: bool = True, tol: float = 1e-4,
                     max_period: int = 8) -> str:
    """Plain-language kind of a stroboscopic section.

    In order: periodic with period qT (the last half of the points repeats every q points, q =
    1 … ``max_period``); still settling onto such a response (the return distance
    ``|x_{k+q} − x_k|`` shrinks geometrically to the record's end); quasi-periodic (the points
    lie on a smooth closed curve: their sequence is a sum of a few frequencies,
    :func:`_spectral_concentration` ≥ 0.9); otherwise irregular (chaotic, or a transient too
    slow to tell).

    Parameters
    ----------
    X : ndarray (n, 4)
        Section points ``x(kT)`` in order.
    scale : ndarray (4,)
        Size of each coordinate (amplitude over a period), > 0.
    periodic_forcing : bool
        False when the strobe period is not a period of the forcing (incommensurate Ω/Ω₁).
    tol : float
        Relative repetition tolerance of ``x_{k+q} = x_k``.
    max_period : int
        Largest period multiple q looked for.

    Returns
    -------
    str
        ``"periodic: … (period T)"``, ``"periodic with period qT: …"``, ``"transient still settling
        …"``, ``"quasi-periodic: …"`` or ``"irregular …"``.
    """
    X = np.asarray(X, float)
    n = len(X)
    if n < 8:
        return "too few section points to tell periodic from quasi-periodic motion (raise 'section periods')"
    Y = X / np.asarray(scale, float)
    tail = Y[n // 2:]
    for q in range(1, max_period + 1):
        if len(tail) < 2 * q:  # each of the q points seen at least twice
            break
        d = np.max(np.abs(tail[q:] - tail[:-q]))
        if d < tol:
            # a shorter period q' | q whose points differ by little more than the tolerance: a
            # response just settled, not a subharmonic (its q points would be far apart)
            q = min(m for m in range(1, q + 1) if q % m == 0 and np.max(np.abs(tail[m:] - tail[:-m])) < 20 * tol)
            if not periodic_forcing:
                return ("the section repeats although Ω/Ω₁ is irrational: the pivot forcing has no effect "
                        "at this resolution")
            return "periodic: the section is one point (period T)" if q == 1 else (
                f"periodic with period {q}T: the section repeats every {q} points (subharmonic response)")
    why = "" if periodic_forcing else " (Ω/Ω₁ is irrational: the forcing itself is quasi-periodic)"
    # settling onto a period-q response: the q-step return distance shrinks geometrically (light
    # damping: by ~exp(-c qT/2) per q periods, slow); the smallest such q
    for q in range(1, max_period + 1):
        if n - q < 12:
            break
        e = np.max(np.abs(Y[q:] - Y[:-q]), axis=1)
        s = _geometric_decay(e)
        if s is None:
            continue
        last = float(np.max(e[-max(q, 8):]))
        more = max(0.0, math.log(tol / last) / s) if last > tol else 0.0
        target = "one point (period T)" if q == 1 else f"a period-{q}T response ({q} points)"
        return (f"transient still settling: the section approaches {target}, the distance shrinking by "
                f"{100 * (1 - math.exp(s)):.2g} % per period; about {more:.0f} more periods to settle at this "
                "rate (raise 'skip periods' to see where it settles)" + why)
    if len(tail) < 64:
        return ("not periodic; too few section points to tell a closed curve (quasi-periodic) from scattered "
                "points (chaotic) (raise 'section periods')" + why)
    if _spectral_concentration(tail) >= 0.9:
        # a spiral tightening too slowly to show over the record has a few frequencies too: say so
        # when the return distances still shrink a little
        q4 = n // 4
        shrink = min(float(np.sqrt(np.mean(e[-q4:] ** 2)) / max(np.sqrt(np.mean(e[-2 * q4:-q4] ** 2)), 1e-300))
                     for e in (np.max(np.abs(Y[q:] - Y[:-q]), axis=1) for q in range(1, max_period + 1)))
        if shrink < 0.95:
            return ("quasi-periodic, or a transient settling too slowly to tell over these periods: the section "
                    f"points lie on a closed curve that still shrinks ({100 * (1 - shrink):.0f} % over the last "
                    f"{q4} periods; raise 'skip periods' to tell)" + why)
        return ("quasi-periodic: the section points fill a closed curve without repeating (two "
                "incommensurate frequencies)" + why)
    return ("irregular: the section points neither repeat nor lie on a closed curve (chaotic motion, "
            "or a transient too slow to tell; raise 'skip periods')" + why)
