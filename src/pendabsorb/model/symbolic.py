"""Symbolic (sympy) form of the mechanism: T and V of Eq. (2), Lagrange's equations, and the
printed / centred equation sets, for derivations and for tests of the numeric kernels.

All equations are returned as *residuals* ``R_phi, R_u`` that vanish on a motion, normalised
like Eqs. (6)-(7): the phi equation divided by ``ell^2 (m+M)`` and the u equation by ``m``,
so the coefficient of ``ddphi`` in ``R_phi`` is the pendulum's reduced inertia and the
coefficient of ``ddu`` in ``R_u`` is 1.

This module imports sympy only.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

t = sp.Symbol("t", real=True)
phi, dphi, ddphi, u, du, ddu = sp.symbols("phi dphi ddphi u du ddu", real=True)
M, m, ell, g, k1 = sp.symbols("M m ell g k1", positive=True)
ell0, k2, C1, C2, F, Omega, Omega1, a, b = sp.symbols("ell0 k2 C1 C2 F Omega Omega1 a b", real=True)

PARAMETER_SYMBOLS = {s.name: s for s in (M, m, ell, ell0, g, k1, k2, C1, C2, F, Omega, Omega1, a, b)}
STATE = (phi, dphi, u, du)


def reduced_symbols():
    """Eq. (5) in terms of the physical symbols."""
    mt = m + M
    beta = m / (ell**2 * mt)
    ellc = ell**2 * mt / (ell * mt + m * ell0)
    return dict(beta=beta, ellc=ellc, W1sq=g / ellc, c1=C1 / (ell**2 * mt), c2=C2 / m,
                f=F / (ell**2 * mt), omega2sq=k1 / m, alpha=k2 / m)


def energies():
    """Kinetic and potential energy (J) of Eq. (2), as functions of ``t`` through ``q(t)``."""
    ph, uu = sp.Function("phi")(t), sp.Function("u")(t)
    L = ell + ell0 + uu
    W = Omega
    T = (sp.Rational(1, 2) * M * ((b * W * sp.cos(W * t) + ell * ph.diff(t) * sp.cos(ph)) ** 2
                                  + (a * W * sp.sin(W * t) + ell * ph.diff(t) * sp.sin(ph)) ** 2)
         + sp.Rational(1, 2) * m * (
             (b * W * sp.cos(W * t) + uu.diff(t) * sp.sin(ph) + L * ph.diff(t) * sp.cos(ph)) ** 2
             + (a * W * sp.sin(W * t) - uu.diff(t) * sp.cos(ph) + L * ph.diff(t) * sp.sin(ph)) ** 2))
    V = (sp.Rational(1, 2) * k1 * uu**2 + sp.Rational(1, 4) * k2 * uu**4
         - M * g * (a * sp.cos(W * t) + ell * sp.cos(ph)) - m * g * (a * sp.cos(W * t) + L * sp.cos(ph)))
    return T, V, ph, uu


def _to_plain(expr, ph, uu):
    rep = {ph.diff(t, 2): ddphi, uu.diff(t, 2): ddu}
    expr = expr.subs(rep)
    expr = expr.subs({ph.diff(t): dphi, uu.diff(t): du})
    return expr.subs({ph: phi, uu: u})


@cache
def residuals(model: str):
    """(R_phi, R_u) of ``model`` in ``printed``, ``centered``, ``exact``, normalised as Eqs. (6)-(7)."""
    r = reduced_symbols()
    beta, ellc = r["beta"], r["ellc"]
    L = ell + ell0 + u
    ct, st = sp.cos(Omega * t), sp.sin(Omega * t)
    if model == "exact":
        T, V, ph, uu = energies()
        Lag = T - V
        Qphi = F * sp.cos(Omega1 * t) - C1 * ph.diff(t)
        Qu = -C2 * uu.diff(t)
        eq_phi = sp.diff(sp.diff(Lag, ph.diff(t)), t) - sp.diff(Lag, ph) - Qphi
        eq_u = sp.diff(sp.diff(Lag, uu.diff(t)), t) - sp.diff(Lag, uu) - Qu
        Rphi = _to_plain(eq_phi, ph, uu) / (ell**2 * (m + M))
        Ru = _to_plain(eq_u, ph, uu) / m
        return sp.expand(Rphi), sp.expand(Ru)
    if model not in ("printed", "centered"):
        raise ValueError(f"model = {model!r}: symbolic residuals exist for printed, centered, exact")
    s3 = phi - phi**3 / 6
    c2_ = 1 - phi**2 / 2
    Rphi = (ddphi + r["c1"] * dphi + r["W1sq"] * s3
            + beta * (L**2 * ddphi + 2 * L * du * dphi + g * u * s3)
            + Omega**2 * (1 / ellc + beta * u) * (a * s3 * ct - b * c2_ * st) - r["f"] * sp.cos(Omega1 * t))
    grav = -g * c2_ if model == "printed" else g * phi**2 / 2
    Ru = (ddu + r["c2"] * du + r["omega2sq"] * u + r["alpha"] * u**3 - L * dphi**2 + grav
          - Omega**2 * (a * c2_ * ct + b * s3 * st))
    return sp.expand(Rphi), sp.expand(Ru)


@cache
def accelerations(model: str):
    """(ddphi, ddu) of ``model`` solved from its residuals."""
    Rphi, Ru = residuals(model)
    sol = sp.solve([Rphi, Ru], [ddphi, ddu], dict=True)[0]
    return sol[ddphi], sol[ddu]
