"""The Poincaré card's computation: the stroboscopic section, its verdict in words, the spectrum.

:func:`section` samples the full equations once per forcing period ``T`` from the run's initial
state (:func:`pendabsorb.dynamics.sweeps.poincare`, within the server's ``max_t_end``) and says
what the section shows (:func:`pendabsorb.dynamics.sections.classify_section`: periodic with
period qT, still settling, quasi-periodic or irregular; docs/physics.md §7); :func:`spectrum_of` is the Hann-windowed
amplitude spectrum of the run's φ(t) and u(t) (:func:`pendabsorb.dynamics.sweeps.spectrum`).
"""

from __future__ import annotations

import math

import numpy as np

from ...dynamics.sections import classify_section
from ...dynamics.sweeps import poincare, spectrum, strobe_period
from ...errors import ParameterError
from .. import limits

_EMPTY = ("k", "phi", "dphi", "v", "dv")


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
