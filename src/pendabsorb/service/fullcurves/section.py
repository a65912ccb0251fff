"""The Poincaré card's computation: the stroboscopic section, its verdict in words, the spectrum.

:func:`section` samples the full equations once per forcing period ``T`` from the run's initial
state (:func:`pendabsorb.dynamics.sweeps.poincare`, within the server's ``max_t_end``) and says
what the section shows (:func:`classify_section`: periodic with period qT, still settling,
quasi-periodic or irregular; docs/physics.md §7); :func:`spectrum_of` is the Hann-windowed
amplitude spectrum of the run's φ(t) and u(t) (:func:`pendabsorb.dynamics.sweeps.spectrum`).
"""

from __future__ import annotations

import math

import numpy as np

from ...dynamics.sweeps import poincare, spectrum, strobe_period
from ...errors import ParameterError
from .. import limits

_EMPTY = ("k", "phi", "dphi", "v", "dv")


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


def section(params, model: str, full: dict, periods: int, skip: int) -> dict:
    """The card's content for a run: section points, their verdict, the run's spectrum.

    Parameters
    ----------
    params : Parameters
        The run's parameters (its initial state starts the section).
    model : str
    full : dict
        The run's uniform samples ``t`` (s), ``phi`` (rad), ``u`` (m).
    periods, skip : int
        Section points wanted, and forcing periods left out first (the transient).

    Returns
    -------
    dict
        ``section`` (``k, phi, dphi, v, dv``; v = u - u_s), ``kind`` (the verdict in words),
        ``note`` (periods reduced to the server's cap), ``period`` (T in s, None when nothing is
        periodic), ``spectrum`` (``omega, phi, u`` or None), ``message``.
    """
    try:
        T, periodic = strobe_period(params)
    except ParameterError:  # nothing periodic drives the motion: no period to sample it at
        out = spectrum_of(full)
        out["kind"] = ("no section: nothing drives this motion periodically (Ω₁ = 0 and no pivot motion at "
                       "Ω > 0), so there is no forcing period to sample it at; the spectrum shows its "
                       "own frequencies")
        return out
    note = ""
    lim = limits.current()
    if (periods + skip) * T > lim.max_t_end:  # the operator's cap on simulated time: fewer periods, said so
        periods = max(1, int(lim.max_t_end / T) - skip)
        if periods < 1 or (periods + skip) * T > lim.max_t_end:
            skip, periods = 0, max(1, int(lim.max_t_end / T))
        note = (f" (reduced to {periods} periods after {skip} skipped: this server allows t_end <= "
                f"{lim.max_t_end:g} s)")
    # tighter than the default tolerances: the section of a periodic response must collapse to a
    # point well below the (small) absorber amplitude, not to the integration noise
    sec = poincare(params, model=model, periods=periods, skip_periods=skip, rtol=1e-10, atol=1e-13)
    X = np.column_stack([sec.phi, sec.dphi, sec.u, sec.du])
    kind = "the motion diverged" if sec.status != "success" else ""
    if not kind:
        # the coordinates' sizes over one period from the last section point (64 samples)
        per = poincare(params, model=model, periods=64, y0=X[-1], frequency=64 * 2 * math.pi / T)
        Yp = np.column_stack([per.phi, per.dphi, per.u, per.du])
        scale = np.maximum(0.5 * (Yp.max(axis=0) - Yp.min(axis=0)), [1e-12, 1e-12, 1e-12, 1e-12])
        kind = classify_section(X, scale, periodic)
    us = params.u_s(model)
    out = spectrum_of(full)
    out.update(section={"k": sec.k.astype(float), "phi": sec.phi, "dphi": sec.dphi, "v": sec.u - us, "dv": sec.du},
               kind=kind, note=note, period=T, message=sec.message)
    return out


def spectrum_of(full: dict) -> dict:
    """The card's result with the run's spectrum (amplitudes floored at 1e-14 of their peak for
    the log axis) and an empty section."""
    t = np.asarray(full["t"], float)
    spec = None
    if len(t) >= 8 and np.all(np.isfinite(full["phi"])) and np.all(np.isfinite(full["u"])):
        dt = float(t[1] - t[0])
        sp = spectrum(full["phi"], dt, window="hann")
        su = spectrum(full["u"], dt, window="hann")
        floor = 1e-14
        spec = {"omega": sp.omega, "phi": np.maximum(sp.amplitude, floor * max(sp.amplitude.max(), floor)),
                "u": np.maximum(su.amplitude, floor * max(su.amplitude.max(), floor))}
    return {"section": {k: np.zeros(0) for k in _EMPTY}, "kind": "", "note": "", "period": None, "spectrum": spec,
            "message": ""}
