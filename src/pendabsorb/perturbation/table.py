"""The modulation equations' coefficients tabulated along a varied parameter (resonance curves).

The inputs of the generated evaluator are set along ``vary`` (hatted values fixed for eps,
physical values for the others; docs/physics.md §4), evaluated once for the whole grid, and
interpolated in between (:class:`_Table`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from .cases import Case
from .solution import SMALL_DIVISOR_TOL, Evaluated

VARY = ("Omega1", "Omega", "F", "a", "b", "eps", "sigma1", "sigma2", "sigma3")


def _inputs_along(case: Case, params: Parameters, vary: str, values: np.ndarray) -> np.ndarray:
    """Input columns of the generated evaluator along the varied parameter (hatted values fixed
    for ``eps``; physical values for the others)."""
    base = case.inputs(params)
    inp = np.repeat(base[:, None], len(values), axis=1)
    e = params.eps
    r = params.reduced
    w1, w2 = params.omega_linear(case.model)
    if vary == "Omega1":
        inp[14] = values
    elif vary == "Omega":
        inp[13] = values
    elif vary == "F":
        inp[10] = values / (params.ell**2 * (params.m + params.M)) / e ** case.exponent("f")
    elif vary == "a":
        inp[11] = values / e ** case.exponent("a")
    elif vary == "b":
        inp[12] = values / e ** case.exponent("b")
    elif vary == "eps":
        inp[15] = values
    elif vary == "sigma1":
        inp[14] = w1 + e**2 * values
    elif vary == "sigma2":
        from . import sets

        rel = [n for n in sets.parse(case.resonance) if sets.RELATIONS[n][2] == "sigma2"][0]
        inp[13] = (w1 if rel == "pivot-pendulum" else w2) + e**2 * values
    elif vary == "sigma3":
        # scipy.optimize costs ~0.35 s to import: only this branch needs it, not a server's start
        from scipy.optimize import brentq

        from . import sets

        rel = [n for n in sets.parse(case.resonance) if sets.RELATIONS[n][2] == "sigma3"][0]
        ratio, order = (1.0, 2) if rel == "internal-1to1" else (2.0, 1)
        for i, s in enumerate(values):

            def gap(k1, s=s):  # sigma3 = (omega2 - ratio omega1)/eps^order, both moving with k1
                o1, o2 = dataclasses.replace(params, k1=k1).omega_linear(case.model)
                return o2 - ratio * o1 - e**order * s

            k1 = brentq(gap, 0.05, 1e4, xtol=1e-13)
            p = dataclasses.replace(params, k1=k1)
            inp[5, i], inp[7, i] = k1, p.u_s(case.model)
    del r
    return inp


def _check_vary(case: Case, vary, start, stop, points):
    if vary not in VARY:
        raise ParameterError("vary", vary, "one of " + ", ".join(VARY))
    for name, v in (("start", start), ("stop", stop)):
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ParameterError(name, v, "a finite real number")
    if start == stop:
        raise ParameterError("stop", stop, f"stop != start = {start!r}")
    if not (isinstance(points, (int, np.integer)) and 10 <= points <= 100_000):
        raise ParameterError("points", points, "an integer in [10, 100000]")
    if vary in ("Omega1", "Omega", "F", "a", "b") and min(start, stop) < 0:
        raise ParameterError(vary, min(start, stop), f"{vary} >= 0")
    if vary == "eps" and not (0 < min(start, stop) and max(start, stop) <= 0.5):
        raise ParameterError("eps", (start, stop), "0 < eps <= 0.5")
    if vary.startswith("sigma"):
        if vary not in case.DETUNING_ORDER:
            raise ParameterError("vary", vary, "a detuning of the chosen resonance set: "
                                 + (", ".join(case.DETUNING_ORDER) or "none (resonance 'none')"))


class _Table:
    """Coefficients of the modulation equations tabulated along the varied parameter.

    Exact (piecewise linear in lam) for the usual case of coefficients affine in the varied
    parameter (detunings, forcing amplitudes); second-order accurate otherwise.
    """

    def __init__(self, case, params, vary, lo, hi, n):
        self.lo, self.hi = lo, hi
        self.grid = np.linspace(lo, hi, n)
        inp = _inputs_along(case, params, vary, self.grid)
        modc, serc, lam, small, divv = case.evaluate(inp, SMALL_DIVISOR_TOL)
        self.modc = np.ascontiguousarray(modc.T)
        self.serc = np.ascontiguousarray(serc.T)
        self.lam = np.ascontiguousarray(lam.T)
        self.small = small.T
        self.divv = divv.T
        self.omega = np.empty((n, 4))
        w = np.array(params.omega_linear(case.model))
        self.omega[:, 0], self.omega[:, 1] = w[0], w[1]
        self.omega[:, 2], self.omega[:, 3] = inp[13], inp[14]
        if vary == "sigma3":
            for i in range(n):
                p = dataclasses.replace(params, k1=float(inp[5, i]))
                self.omega[i, :2] = p.omega_linear(case.model)
        self.eps = inp[15]
        self.h = self.grid[1] - self.grid[0]

    def at(self, lam):
        u = (lam - self.lo) / self.h
        i = int(min(max(math.floor(u), 0), len(self.grid) - 2))
        w = u - i
        return i, w

    def coef(self, lam):
        i, w = self.at(lam)
        modc = (1 - w) * self.modc[i] + w * self.modc[i + 1]
        la = (1 - w) * self.lam[i] + w * self.lam[i + 1]
        dm = (self.modc[i + 1] - self.modc[i]) / self.h
        dl = (self.lam[i + 1] - self.lam[i]) / self.h
        return modc, la, dm, dl

    def evaluated(self, case, lam):
        i, w = self.at(lam)
        j = i if w < 0.5 else i + 1
        modc, la, _, _ = self.coef(lam)
        serc = (1 - w) * self.serc[i] + w * self.serc[i + 1]
        om = (1 - w) * self.omega[i] + w * self.omega[i + 1]
        return Evaluated(case, modc, serc, la, self.small[j], self.divv[j], om, float((1 - w) * self.eps[i]
                                                                                       + w * self.eps[i + 1]))


AFFINE = ("sigma1", "F", "a", "b")
"""Varied parameters that every coefficient depends on affinely: a coarse table is exact."""


def _rows(vary, points):
    return 101 if vary in AFFINE else max(points + 1, 201)
