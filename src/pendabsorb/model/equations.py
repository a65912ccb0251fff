"""Right-hand sides of the three equation sets (plus the linearisation), as numba kernels.

State vector ``y = [phi, dphi, u, du]`` with ``phi`` in rad and ``u`` the absorber's spring
stretch in m (for ``centered`` the offset from equilibrium, whose static sag is 0).

Every kernel reads a packed parameter vector built by :func:`pack`; the index constants
below name its slots.  :func:`rhs` dispatches on an integer model id so a single compiled
integrator (with numba's on-disk cache) serves every model: a jitted function passed in as
an argument would defeat the cache (numba issue 9237), a module-level global does not.

Models (docs/physics.md section 2):

``printed`` (0)
    Eqs. (6)-(7) as printed: inertia ``1 + beta L^2``, ``sin``/``cos`` truncated, constant
    ``-g`` kept in Eq. (7).
``centered`` (1)
    As printed but with ``-g(1 - phi^2/2)`` replaced by ``+g phi^2/2``.
``exact`` (2)
    Lagrange's equations of T and V of Eq. (2): inertia ``M/(m+M) + beta L^2`` and full
    trigonometry.
``linear`` (3)
    ``exact`` linearised about ``(phi, u) = (0, u_s)`` jointly in the state and the small
    inputs ``f, a, b``: products of an input with the state (parametric terms) are second
    order and dropped, so this is linear time-invariant theory with additive forcing.

This module imports numpy and numba only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .parameters import MODELS, Parameters

MODEL_ID = {name: i for i, name in enumerate(MODELS)}

# slots of the packed parameter vector
(P_M, P_m, P_ELL, P_ELL0, P_G, P_K1, P_K2, P_C1, P_C2, P_F, P_OMEGA, P_OMEGA1, P_A, P_B,
 P_BETA, P_ELLC_INV, P_W2SQ, P_ALPHA, P_US, P_INERTIA_BOB, P_OM2EFF_SQ, P_I0) = range(22)
N_PACK = 22


def model_id(model: str) -> int:
    from .parameters import _check_model

    _check_model(model)
    return MODEL_ID[model]


def pack(params: Parameters, model: str) -> np.ndarray:
    """Pack ``params`` into the float64 vector the kernels read (reduced values precomputed)."""
    r = params.reduced
    p = np.zeros(N_PACK)
    p[P_M], p[P_m], p[P_ELL], p[P_ELL0], p[P_G] = params.M, params.m, params.ell, params.ell0, params.g
    p[P_K1], p[P_K2] = params.k1, params.k2
    p[P_C1], p[P_C2], p[P_F] = r.c1, r.c2, r.f
    p[P_OMEGA], p[P_OMEGA1], p[P_A], p[P_B] = params.Omega, params.Omega1, params.a, params.b
    p[P_BETA], p[P_ELLC_INV] = r.beta, 1.0 / r.ellc
    p[P_W2SQ], p[P_ALPHA] = r.omega2**2, r.alpha
    p[P_US] = r.u_s[model]
    p[P_INERTIA_BOB] = params.M / (params.M + params.m) if model in ("exact", "linear") else 1.0
    p[P_OM2EFF_SQ] = r.omega2_lin[model] ** 2
    p[P_I0] = r.inertia0[model]
    return p


def initial_state(params: Parameters, model: str) -> np.ndarray:
    """``[phi0, dphi0, u_s + u0, du0]`` in the model's own coordinates."""
    return np.array([params.phi0, params.dphi0, params.u_s(model) + params.u0, params.du0])


@njit(cache=True, inline="always")
def rhs_printed_like(t, y, p, centered, dy):
    phi, dphi, u, du = y[0], y[1], y[2], y[3]
    beta, g = p[P_BETA], p[P_G]
    L = p[P_ELL] + p[P_ELL0] + u
    G = p[P_ELLC_INV] + beta * u
    sphi = phi - phi * phi * phi / 6.0
    cphi = 1.0 - 0.5 * phi * phi
    W = p[P_OMEGA]
    # a fixed pivot (every preset but pivot/saturation) need not pay the pivot's cos/sin, most of
    # a call's cost; every pivot term carries W2 = 0 then, so the values are the same
    ct, st = (math.cos(W * t), math.sin(W * t)) if W != 0.0 else (1.0, 0.0)
    W2 = W * W
    inertia = 1.0 + beta * L * L
    num = (p[P_F] * math.cos(p[P_OMEGA1] * t) - p[P_C1] * dphi - 2.0 * beta * L * du * dphi
           - G * (g * sphi + W2 * (p[P_A] * sphi * ct - p[P_B] * cphi * st)))
    dy[0] = dphi
    dy[1] = num / inertia
    dy[2] = du
    grav = -0.5 * g * phi * phi if centered else g * cphi
    dy[3] = (-p[P_C2] * du - p[P_W2SQ] * u - p[P_ALPHA] * u * u * u + L * dphi * dphi + grav
             + W2 * (p[P_A] * cphi * ct + p[P_B] * sphi * st))


@njit(cache=True, inline="always")
def rhs_exact(t, y, p, dy):
    phi, dphi, u, du = y[0], y[1], y[2], y[3]
    beta, g = p[P_BETA], p[P_G]
    L = p[P_ELL] + p[P_ELL0] + u
    G = p[P_ELLC_INV] + beta * u
    s, c = math.sin(phi), math.cos(phi)
    W = p[P_OMEGA]
    ct, st = (math.cos(W * t), math.sin(W * t)) if W != 0.0 else (1.0, 0.0)  # as in rhs_printed_like
    W2 = W * W
    inertia = p[P_INERTIA_BOB] + beta * L * L
    num = (p[P_F] * math.cos(p[P_OMEGA1] * t) - p[P_C1] * dphi - 2.0 * beta * L * du * dphi
           - G * (g * s + W2 * (p[P_A] * ct * s - p[P_B] * st * c)))
    dy[0] = dphi
    dy[1] = num / inertia
    dy[2] = du
    dy[3] = (-p[P_C2] * du - p[P_W2SQ] * u - p[P_ALPHA] * u * u * u + L * dphi * dphi + g * c
             + W2 * (p[P_A] * ct * c + p[P_B] * st * s))


@njit(cache=True, inline="always")
def rhs_linear(t, y, p, dy):
    phi, dphi, v, du = y[0], y[1], y[2] - p[P_US], y[3]
    beta, g = p[P_BETA], p[P_G]
    G0 = p[P_ELLC_INV] + beta * p[P_US]
    W = p[P_OMEGA]
    ct, st = math.cos(W * t), math.sin(W * t)
    W2 = W * W
    # first order in state and inputs together: input x state products are dropped
    num = p[P_F] * math.cos(p[P_OMEGA1] * t) - p[P_C1] * dphi - G0 * g * phi + W2 * G0 * p[P_B] * st
    dy[0] = dphi
    dy[1] = num / p[P_I0]
    dy[2] = du
    dy[3] = -p[P_C2] * du - p[P_OM2EFF_SQ] * v + W2 * p[P_A] * ct


@njit(cache=True, inline="always")
def rhs(model, t, y, p, dy):
    """Write dy/dt of ``model`` (id from :data:`MODEL_ID`) at ``(t, y)`` into ``dy``.

    Ids ``>= VARIATIONAL`` mean model ``id - VARIATIONAL`` plus its variational equations
    (20-dim state, see :func:`rhs_variational`).
    """
    if model >= 10:
        rhs_variational(model - 10, t, y, p, dy)
    else:
        _rhs_state(model, t, y, p, dy)


def rhs_python(params: Parameters, model: str):
    """A plain-Python ``f(t, y)`` of ``model`` for scipy's ``solve_ivp`` (reference/baseline)."""
    p = pack(params, model)
    mid = model_id(model)
    cos, sin = math.cos, math.sin
    M_, m_, ell, ell0, g = p[P_M], p[P_m], p[P_ELL], p[P_ELL0], p[P_G]
    c1, c2, f, W, W1f, a, b = p[P_C1], p[P_C2], p[P_F], p[P_OMEGA], p[P_OMEGA1], p[P_A], p[P_B]
    beta, lci, w2sq, al, us, ib = p[P_BETA], p[P_ELLC_INV], p[P_W2SQ], p[P_ALPHA], p[P_US], p[P_INERTIA_BOB]
    om2e, I0 = p[P_OM2EFF_SQ], p[P_I0]
    del M_, m_

    def f_(t, y):
        phi, dphi, u, du = y
        ct, st = cos(W * t), sin(W * t)
        W2 = W * W
        if mid == 3:
            v = u - us
            G0 = lci + beta * us
            num = f * cos(W1f * t) - c1 * dphi - G0 * g * phi + W2 * G0 * b * st
            return [dphi, num / I0, du, -c2 * du - om2e * v + W2 * a * ct]
        L = ell + ell0 + u
        G = lci + beta * u
        if mid == 2:
            s, c = sin(phi), cos(phi)
            inertia = ib + beta * L * L
            grav = g * c
        else:
            s, c = phi - phi**3 / 6.0, 1.0 - 0.5 * phi * phi
            inertia = 1.0 + beta * L * L
            grav = -0.5 * g * phi * phi if mid == 1 else g * c
        num = f * cos(W1f * t) - c1 * dphi - 2 * beta * L * du * dphi - G * (g * s + W2 * (a * ct * s - b * st * c))
        return [dphi, num / inertia, du,
                -c2 * du - w2sq * u - al * u**3 + L * dphi * dphi + grav + W2 * (a * ct * c + b * st * s)]

    return f_


@njit(cache=True)
def energy_exact(y, p):
    """T + V (J) of the exact model with a fixed pivot (a = b = 0): conserved without forcing."""
    phi, dphi, u, du = y[0], y[1], y[2], y[3]
    M, m, ell, g = p[P_M], p[P_m], p[P_ELL], p[P_G]
    L = ell + p[P_ELL0] + u
    T = 0.5 * M * ell * ell * dphi * dphi + 0.5 * m * (du * du + L * L * dphi * dphi)
    V = 0.5 * p[P_K1] * u * u + 0.25 * p[P_K2] * u ** 4 - M * g * ell * math.cos(phi) - m * g * L * math.cos(phi)
    return T + V


def positions(t: np.ndarray, phi: np.ndarray, u: np.ndarray, params: Parameters, model: str) -> dict:
    """Cartesian positions (m) of pivot Q, bob and absorber; x vertical downward, y horizontal.

    For ``centered`` the absorber is drawn at its physical place ``L = ell+ell0+u_s+u``.
    """
    W = params.Omega
    xq, yq = params.a * np.cos(W * t), params.b * np.sin(W * t)
    c, s = np.cos(phi), np.sin(phi)
    sag = params.u_s("exact") if model == "centered" else 0.0
    L = params.ell + params.ell0 + u + sag
    return {"pivot_x": xq, "pivot_y": yq, "bob_x": xq + params.ell * c, "bob_y": yq + params.ell * s,
            "absorber_x": xq + L * c, "absorber_y": yq + L * s}


# ---- variational equations (appended for orbits.py: shooting and Floquet multipliers) ------------
VARIATIONAL = 10
"""Model-id offset: ``rhs(VARIATIONAL + id, ...)`` integrates ``y = [x (4), Phi (4x4 row-major)]``
with ``dPhi/dt = J(t, x) Phi``; from ``Phi(0) = I`` it gives the monodromy matrix."""


@njit(cache=True)
def jacobian(model, t, y, p, J):
    """Write the analytic 4x4 Jacobian ``d(dy/dt)/dy`` of ``model`` (id 0-3) at ``(t, y)`` into ``J``."""
    for i in range(4):
        for j in range(4):
            J[i, j] = 0.0
    J[0, 1] = 1.0
    J[2, 3] = 1.0
    if model == 3:
        G0 = p[P_ELLC_INV] + p[P_BETA] * p[P_US]
        J[1, 0] = -G0 * p[P_G] / p[P_I0]
        J[1, 1] = -p[P_C1] / p[P_I0]
        J[3, 2] = -p[P_OM2EFF_SQ]
        J[3, 3] = -p[P_C2]
        return
    phi, dphi, u, du = y[0], y[1], y[2], y[3]
    beta, g = p[P_BETA], p[P_G]
    L = p[P_ELL] + p[P_ELL0] + u
    G = p[P_ELLC_INV] + beta * u
    if model == 2:
        s, c = math.sin(phi), math.cos(phi)
        ds_, dc_ = c, -s
        inertia = p[P_INERTIA_BOB] + beta * L * L
        dgrav = -g * s
    else:
        s, c = phi - phi * phi * phi / 6.0, 1.0 - 0.5 * phi * phi
        ds_, dc_ = c, -phi
        inertia = 1.0 + beta * L * L
        dgrav = -g * phi if model == 1 else g * dc_
    W = p[P_OMEGA]
    ct, st = (math.cos(W * t), math.sin(W * t)) if W != 0.0 else (1.0, 0.0)  # pivot terms carry W^2
    W2 = W * W
    H = g * s + W2 * (p[P_A] * s * ct - p[P_B] * c * st)
    dH = g * ds_ + W2 * (p[P_A] * ds_ * ct - p[P_B] * dc_ * st)
    num = p[P_F] * math.cos(p[P_OMEGA1] * t) - p[P_C1] * dphi - 2.0 * beta * L * du * dphi - G * H
    acc = num / inertia
    J[1, 0] = -G * dH / inertia
    J[1, 1] = (-p[P_C1] - 2.0 * beta * L * du) / inertia
    # d(num/I)/du: the damping-like Coriolis term, G's and the inertia's dependence on u
    J[1, 2] = (-2.0 * beta * du * dphi - beta * H - acc * 2.0 * beta * L) / inertia
    J[1, 3] = -2.0 * beta * L * dphi / inertia
    J[3, 0] = dgrav + W2 * (p[P_A] * dc_ * ct + p[P_B] * ds_ * st)
    J[3, 1] = 2.0 * L * dphi
    J[3, 2] = -p[P_W2SQ] - 3.0 * p[P_ALPHA] * u * u + dphi * dphi
    J[3, 3] = -p[P_C2]


@njit(cache=True, inline="always")
def _rhs_state(model, t, y, p, dy):
    # the base models' dispatch; rhs_variational calls this, not rhs(), since recursion through
    # rhs would trouble numba's type inference (and its cache)
    if model == 2:
        rhs_exact(t, y, p, dy)
    elif model == 0:
        rhs_printed_like(t, y, p, False, dy)
    elif model == 1:
        rhs_printed_like(t, y, p, True, dy)
    else:
        rhs_linear(t, y, p, dy)


@njit(cache=True)
def rhs_variational(model, t, y, p, dy):
    """dy/dt of ``y = [x, Phi]`` (20): the model (id 0-3) and ``dPhi/dt = J(t, x) Phi``."""
    x = y[:4]
    _rhs_state(model, t, x, p, dy[:4])
    J = np.empty((4, 4))
    jacobian(model, t, x, p, J)
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += J[i, k] * y[4 + 4 * k + j]
            dy[4 + 4 * i + j] = acc
