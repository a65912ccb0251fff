"""Periodic orbits of the full equations: shooting, Floquet multipliers, branch following.

A periodic response to periodic forcing is a fixed point of the period map ``P(x0) = x(T; x0)``
where ``T`` is the forcing period (the common period of the torque, frequency ``Omega1``, and
the pivot, frequency ``Omega``, when ``Omega/Omega1`` is rational; see :func:`forcing_period`).
Shooting solves ``R(x0, lam) = P(x0; lam) - x0 = 0`` by Newton's method with the exact
Jacobian ``dP/dx0 - I`` from the variational equations (``models.rhs`` with ids
``>= models.VARIATIONAL``), integrated together with the state by the compiled DOP853.  The
monodromy matrix ``dP/dx0`` also gives the Floquet multipliers ``mu``: the orbit is
asymptotically stable when all ``|mu| < 1``.

Branches in ``Omega1``, ``Omega``, ``F``, ``a``, ``b`` or ``eps`` are followed by
pseudo-arclength continuation (``_Tracker``: Keller's bordered corrector on the shooting
residual, with its own step control: the step follows the turning of the tangent in scaled
variables, and never jumps a resonance that the model's linear response predicts, so the
output density ``points`` does not set how coarsely a branch is followed).  When a frequency
is the parameter, ``T`` changes along the branch: the residual integrates over ``T(lam)`` from
the fixed forcing phase ``t = 0``, so it is smooth in ``lam`` and no rescaling of time is
needed.  :func:`resonance_orbits` switches branches at branch points and returns every branch
it reaches (an :class:`OrbitCurve`).

Bifurcations along a branch (labels of :class:`OrbitBranch`):

``fold``
    the tangent's lam-component changes sign (located by a secant on it); a multiplier
    passes +1 there;
``BP``
    branch point: a multiplier passes +1 where the tangent does not turn; the determinant of
    the bordered Jacobian ``[dR/dx, dR/dlam; t^T]`` changes sign, and so does ``det(M - I)``
    (located by a secant on the latter: the monodromy is exact, the lam-column a difference).
    With torque forcing only the equations are invariant under (phi, u)(t) -> (-phi, u)(t + T/2);
    the absorber-at-rest orbit keeps that symmetry and the absorber-active one, born at a BP,
    breaks it;
``period-doubling``
    a real multiplier crosses -1 (the period-2T branch is followed by
    :func:`follow_period_doubled`);
``neimark-sacker``
    a complex pair crosses ``|mu| = 1`` (a torus: amplitude-modulated response).

The stability criteria are those of docs/physics.md section 7.  This module is the public face:
the work is done in :mod:`.forcing` (parameter patches, periods, linear response, statistics),
:mod:`.shooting` (shooting, Floquet), :mod:`.tracker` (one branch, step control, test functions),
:mod:`.follow` (following a branch, period doubling), :mod:`.switching` (whole curves by branch
switching) and :mod:`.compare` (resonance rows, comparison with the multiple-scales engine).
It imports numpy (and, lazily, the perturbation engine for comparisons) only.
"""

from __future__ import annotations

from .callback import OnPoint
from .compare import ROW_KEYS, compare_resonance, compare_with_mst, resonance_rows
from .follow import follow_orbits, follow_period_doubled, locate_period_doubling
from .forcing import VARY, linear_response, orbit_stats, params_with
from .shooting import (
    OrbitOptions,
    PeriodicOrbit,
    floquet_multipliers,
    forcing_period,
    format_multipliers,
    periodic_orbit,
)
from .switching import OrbitCurve, resonance_orbits, thin_indices
from .tracker import OrbitBranch

__all__ = [
    "VARY", "params_with", "OrbitOptions", "PeriodicOrbit", "OrbitBranch", "forcing_period", "linear_response",
    "periodic_orbit", "follow_orbits", "follow_period_doubled", "floquet_multipliers", "orbit_stats",
    "resonance_rows", "compare_with_mst", "compare_resonance", "format_multipliers", "locate_period_doubling",
    "OrbitCurve", "resonance_orbits", "thin_indices", "ROW_KEYS", "OnPoint",
]
