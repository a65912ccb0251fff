"""The reduced and scaled views of a parameter set, and the static sag of the absorber.

Computed in exactly one place for :class:`pendabsorb.model.parameters.Parameters` (which
re-exports these names): the reduced parameters of Eq. (5), the static equilibrium and linear
frequencies of each equation set (docs/physics.md sections 2 and 3), and the multiple-scales view
(docs/physics.md section 4).  This module imports nothing beyond the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..errors import ParameterError

MODELS = ("printed", "centered", "exact", "linear")
"""Equation sets: Eqs. (6)-(7) as printed; the paper's centred reading; Lagrange exact;
the exact model linearised about its static equilibrium."""

SAG_MAX = 1e3  # m: a static sag beyond this means a spring too soft to hold the absorber


def static_sag(k1: float, k2: float, m: float, g: float) -> float:
    """Static absorber stretch u_s (m) solving ``k1 u + k2 u**3 = m g`` on the stable branch.

    Raises
    ------
    ParameterError
        When the softening cubic (``k2 < 0``) is too strong for any stable equilibrium.
    """
    w2, al = k1 / m, k2 / m
    if m * g / k1 > SAG_MAX and (k2 <= 0 or (m * g / k2) ** (1 / 3) > SAG_MAX):
        raise ParameterError("k1", k1, f"k1 >= {m * g / SAG_MAX:.6g} N/m for these m, g, k2",
                             f"the spring is too soft: the static sag would exceed {SAG_MAX:g} m")
    if al == 0.0:
        return g / w2
    if al < 0:
        # k1 u + k2 u^3 peaks at u* = sqrt(k1/(3|k2|)); the stable root lies below it.
        ustar = math.sqrt(w2 / (3 * -al))
        peak = 2.0 / 3.0 * w2 * ustar  # = w2 u* + al u*^3, without overflowing u*^3
        if peak <= g * (1 + 1e-9):
            kmin = -(4 * k1**3) / (27 * (m * g) ** 2)
            raise ParameterError(
                "k2", k2, f"k2 > {kmin:.6g} N/m^3 for these k1, m, g",
                "no static equilibrium of the absorber exists: the softening spring cannot carry m g")
        # on [0, u*] the force is >= 2/3 of the linear one, so the root is below 1.5 g/w2
        lo, hi = g / w2, min(ustar, 1.5 * g / w2)
    else:  # the root lies below both the linear and the pure-cubic sag
        lo, hi = 0.0, min(g / w2, (g / al) ** (1.0 / 3.0))
    # Newton from the linear guess, safeguarded by bisection on [lo, hi].
    u = min(g / w2, hi)
    for _ in range(200):
        r = w2 * u + al * u**3 - g
        if r > 0:
            hi = u
        else:
            lo = u
        d = w2 + 3 * al * u * u
        un = u - r / d if d > 0 else 0.5 * (lo + hi)
        if not (lo < un < hi):
            un = 0.5 * (lo + hi)
        if abs(un - u) <= 1e-15 * max(1.0, abs(u)):
            u = un
            break
        u = un
    return u


class _View:
    """A read-only view of a parameter set, as a plain dict too."""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Reduced(_View):
    """Reduced parameters of Eq. (5) and linear data of every model (read-only).

    Attributes
    ----------
    beta : float
        ``m/(ell^2 (m+M))`` (1/m^2).
    ellc : float
        Equivalent length ``ell^2 (m+M)/(ell (m+M) + m ell0)`` (m).
    W1 : float
        ``sqrt(g/ellc)`` (rad/s).
    c1, c2 : float
        ``C1/(ell^2 (m+M))`` and ``C2/m`` (1/s).
    f : float
        ``F*/(ell^2 (m+M))`` (1/s^2).
    omega1_eq5, omega2 : float
        Eq. (5)'s ``W1/sqrt(1+beta (ell+ell0)^2)`` and ``sqrt(k1/m)`` (rad/s).
    alpha : float
        ``k2/m`` (1/(m^2 s^2)).
    u_s : dict
        Static sag (m) per model.
    omega1_lin, omega2_lin : dict
        Linear frequencies (rad/s) about the static equilibrium, per model (docs/physics.md section 3).
    """

    beta: float
    ellc: float
    W1: float
    c1: float
    c2: float
    f: float
    omega1_eq5: float
    omega2: float
    alpha: float
    u_s: dict
    omega1_lin: dict
    omega2_lin: dict
    inertia0: dict


@dataclass(frozen=True)
class Scaled(_View):
    """The multiple-scales view (docs/physics.md section 4): O(1) quantities at given ``eps``."""

    eps: float
    c1_hat: float
    c2_hat: float
    f_hat: float
    a_hat: float
    b_hat: float
    gamma0: float
    dgamma0: float
    xi0: float
    dxi0: float


def reduced_of(p) -> Reduced:
    """The :class:`Reduced` view of the parameter set ``p`` (a :class:`Parameters`)."""
    mt = p.m + p.M
    beta = p.m / (p.ell**2 * mt)
    ellc = p.ell**2 * mt / (p.ell * mt + p.m * p.ell0)
    W1sq = p.g / ellc
    L0 = p.ell + p.ell0
    us_sag = static_sag(p.k1, p.k2, p.m, p.g)
    w2sq, al = p.k1 / p.m, p.k2 / p.m
    u_s, om1, om2, inert = {}, {}, {}, {}
    for model in MODELS:
        us = 0.0 if model == "centered" else us_sag
        L = L0 + us
        # inertia of the phi equation divided by ell^2 (m+M): exact counts the bob as M/(m+M)
        I0 = (p.M / mt if model in ("exact", "linear") else 1.0) + beta * L * L
        # restoring torque coefficient g (1/ellc + beta u_s) (docs/physics.md section 3)
        om1[model] = math.sqrt((W1sq + beta * p.g * us) / I0)
        om2[model] = math.sqrt(w2sq + 3 * al * us * us) if model != "centered" else math.sqrt(w2sq)
        u_s[model] = us
        inert[model] = I0
    return Reduced(
        beta=beta, ellc=ellc, W1=math.sqrt(W1sq), c1=p.C1 / (p.ell**2 * mt), c2=p.C2 / p.m,
        f=p.F / (p.ell**2 * mt), omega1_eq5=math.sqrt(W1sq / (1 + beta * L0 * L0)),
        omega2=math.sqrt(w2sq), alpha=al, u_s=u_s, omega1_lin=om1, omega2_lin=om2, inertia0=inert)
