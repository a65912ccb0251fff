"""Derived quantities the page shows beside a run: envelopes, detunings, validity in words.

Pure functions of a run's columns or a parameter set (tested without a server).  The validity
rules themselves, one threshold each, are :mod:`pendabsorb.perturbation.validity`'s
(docs/physics.md §6); this module only gathers the ones the page shows for a run.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters


def _rules():
    # imported when first used: the perturbation package (its compiled engine) loads on the first MST
    # solution, not with the service
    from ..perturbation import validity

    return validity


def envelope(x: np.ndarray, dx: np.ndarray, omega: float, centre: float = 0.0) -> np.ndarray:
    """Instantaneous amplitude ``sqrt((x - centre)^2 + (dx/omega)^2)`` of a near-harmonic signal.

    For ``x = c + A cos(omega t + th)`` with slowly varying ``A`` this returns ``A`` exactly;
    it is the numerical counterpart of the MST amplitudes (phi ~ eps a1 cos(...)).
    """
    if not omega > 0:
        raise ParameterError("omega", omega, "omega > 0 rad/s")
    return np.sqrt((np.asarray(x) - centre) ** 2 + (np.asarray(dx) / omega) ** 2)


def detunings(params: Parameters, model: str) -> dict:
    """Detunings of every resonance relation of docs/physics.md §5 (scaled as there).

    Returns a dict ``name -> (sigma, relation)``: sigma1 = (Omega1 - omega1)/eps^2,
    sigma2 (pendulum) = (Omega - omega1)/eps^2, sigma2 (absorber) = (Omega - omega2)/eps^2,
    sigma3 (1:1) = (omega2 - omega1)/eps^2, sigma3 (2:1) = (omega2 - 2 omega1)/eps.
    """
    w1, w2 = params.omega_linear(model)
    e = params.eps
    return {
        "primary": ((params.Omega1 - w1) / e**2, r"\Omega_1 = \omega_1 + \varepsilon^2\sigma_1"),
        "pivot-pendulum": ((params.Omega - w1) / e**2, r"\Omega = \omega_1 + \varepsilon^2\sigma_2"),
        "pivot-absorber": ((params.Omega - w2) / e**2, r"\Omega = \omega_2 + \varepsilon^2\sigma_2"),
        "internal-1to1": ((w2 - w1) / e**2, r"\omega_2 = \omega_1 + \varepsilon^2\sigma_3"),
        "internal-2to1": ((w2 - 2 * w1) / e, r"\omega_2 = 2\omega_1 + \varepsilon\sigma_3"),
    }


def hat_warnings(params: Parameters, ordering=None, order: int = 3) -> list[str]:
    """Plain-word warnings for hatted values far from O(1) (the ``"hatted"`` rule of docs/physics.md §6)."""
    V = _rules()
    return V.words(V.hatted(params, ordering, order))


def page_findings(result, window: slice | None = None) -> list:
    """Every validity finding the page shows for a completed run, once per (rule, parameter).

    The MST solution's own (``result.findings``), the hatted values, the detunings of the run's
    resonance set, the numerical swing ``max|phi| / eps`` as a scaled amplitude, and the gap
    between the numerical and MST ``phi`` (``window``: the samples shown, default all).

    Returns
    -------
    list of pendabsorb.perturbation.validity.Finding
        ``str(f)`` is the words.
    """
    V = _rules()
    req = result.request
    p, model = req.params, req.model
    out = list(result.findings) + V.hatted(p, dict(req.ordering) or None, req.order)  # the run's case
    if model != "linear" and req.resonance != "none":
        out += V.detunings(p, model, req.resonance)
    sl = window if window is not None else slice(None)
    phi = np.asarray(result.full["phi"])[sl]
    if np.any(np.isfinite(phi)):
        amp = float(np.nanmax(np.abs(phi)))
        out += V.amplitudes(p.eps, amp / p.eps)
        if result.mst is not None:
            gap = np.abs(phi - np.asarray(result.mst["phi"])[sl])
            if np.any(np.isfinite(gap)):
                out += V.mismatch(float(np.nanmax(gap)), amp)
    return V.unique(out)
