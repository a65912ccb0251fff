"""Steady states of the modulation equations and their stability (docs/physics.md §7).

A fixed point ``B*`` of the rotating-frame modulation equations (``A_j = B_j exp(i lam_j t)``)
is a periodic (or, for incommensurate lam, quasi-periodic) response of the reconstructed
solution.  Stability: eigenvalues of the real 4x4 Jacobian in ``(Re B1, Im B1, Re B2, Im B2)``
-- Cartesian, so semi-trivial states ``a_j = 0`` are regular -- and, evaluated beside them from
the same Jacobian, the Routh-Hurwitz conditions on its characteristic polynomial
(Faddeev-LeVerrier coefficients, Hurwitz minors).  Resonance curves (every branch of these
states along a parameter) are :mod:`curves`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from . import numeric as N
from .cases import Case, get_case
from .reconstruct import steady_amplitudes
from .solution import Evaluated, evaluate

_AMP_TOL = 1e-7


@dataclass(frozen=True)
class SteadyState:
    """One fixed point of the modulation equations.

    Attributes
    ----------
    a1, a2 : float
        Scaled amplitudes (``eps*a_j`` is physical: rad for the pendulum, m for the absorber).
    psi1, psi2 : float
        Phases in the rotating frame (rad); ``theta_j = psi_j + lam_j t``.
    x : ndarray (4,)
        ``(Re B1, Im B1, Re B2, Im B2)``.
    eigenvalues : ndarray (4,) complex
        Of the Jacobian (1/s).
    stable : bool
        All eigenvalues in the open left half-plane.
    routh_hurwitz : dict
        ``coefficients`` c1..c4, ``minors`` (Hurwitz determinants) and ``stable``.
    kind : str
        ``trivial``, ``semi-trivial`` or ``coupled``.
    phi_amp, u_amp : float
        Half peak-to-peak of the reconstructed phi (rad) and u - u_s (m).
    """

    a1: float
    a2: float
    psi1: float
    psi2: float
    x: np.ndarray
    eigenvalues: np.ndarray
    stable: bool
    routh_hurwitz: dict
    kind: str
    phi_amp: float
    u_amp: float

    @property
    def amplitudes_physical(self) -> tuple:
        return self.phi_amp, self.u_amp


def stability(J: np.ndarray) -> tuple:
    """(eigenvalues, eig-stable, Routh-Hurwitz dict) of the real Jacobian ``J``."""
    ev = np.linalg.eigvals(J)
    # Routh-Hurwitz on J/s (same stability, O(1) entries) so one round-off tolerance fits all
    s = float(np.max(np.abs(J))) or 1.0
    c = N.charpoly(np.ascontiguousarray(J / s))
    d = N.hurwitz_determinants(c)
    rh_stable = bool(np.all(d > 1e-13) and c[-1] > 1e-13)
    return ev, bool(np.max(ev.real) < 0), {"coefficients": c[1:].tolist(), "minors": d.tolist(),
                                          "stable": rh_stable}


def response_amplitudes(ev: Evaluated, x: np.ndarray, samples: int = 96) -> tuple:
    """Half peak-to-peak of the reconstructed phi (rad) and u - u_s (m) at the fixed point x.

    Read over the common period of every frequency in the response (with two drive frequencies
    Omega and Omega1 the response repeats only after the common period; see
    :func:`reconstruct.common_period`), ``samples`` per period of the slowest one.
    """
    out = np.empty(4)
    c = ev.case
    steady_amplitudes(np.ascontiguousarray(x, dtype=float), ev.lam, ev.serc, c.SER_VAR, c.SER_MONO, c.SER_FREQ,
                        np.ascontiguousarray(ev.omega, dtype=float), samples, out)
    return ev.eps * float(out[0]), ev.eps * float(out[2])


def _kind(a1, a2):
    if a1 < _AMP_TOL and a2 < _AMP_TOL:
        return "trivial"
    if a1 < _AMP_TOL or a2 < _AMP_TOL:
        return "semi-trivial"
    return "coupled"


_KINDS = np.array(["trivial", "semi-trivial", "coupled"])


def _kinds(a1: np.ndarray, a2: np.ndarray) -> list:
    """:func:`_kind` of every point (vectorised)."""
    return _KINDS[(a1 >= _AMP_TOL).astype(int) + (a2 >= _AMP_TOL).astype(int)].tolist()


def _starts(r1s=(0.0, 0.1, 0.3, 0.7, 1.5, 3.0, 6.0), r2s=(0.0, 0.1, 0.4, 1.0, 2.5, 6.0), reps=3):
    rng = np.random.default_rng(12345)
    rows = [np.zeros(4)]
    for r1 in r1s:
        for r2 in r2s:
            if r1 == 0 and r2 == 0:
                continue
            for _ in range(reps if r1 and r2 else reps + 1):
                p1, p2 = rng.uniform(0, 2 * np.pi, 2)
                rows.append(np.array([r1 * math.cos(p1), r1 * math.sin(p1), r2 * math.cos(p2), r2 * math.sin(p2)]))
    return np.array(rows)


_STARTS = _starts()
_STARTS_FEW = _starts((0.0, 0.2, 0.8, 2.5), (0.0, 0.2, 1.0, 3.0), 2)


def _find_fixed_points(case: Case, ev: Evaluated, starts=_STARTS):
    out = np.empty_like(starts)
    ok = np.zeros(len(starts), dtype=np.bool_)
    scale = max(1e-30, float(np.max(np.abs(ev.modc))) if len(ev.modc) else 1.0)
    N.newton_starts(starts, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, 1e-12 * max(scale, 1e-6), 40, out, ok)
    X = out[ok].copy()
    # semi-trivial roots: snap tiny amplitudes to exactly zero
    r1, r2 = np.hypot(X[:, 0], X[:, 1]), np.hypot(X[:, 2], X[:, 3])
    X[r1 < 1e-9, :2] = 0.0
    X[r2 < 1e-9, 2:] = 0.0
    X = X[(r1 <= 50) & (r2 <= 50)]
    if len(X) == 0:
        return []
    # duplicates: within 1e-6 (relative) of an earlier root
    D = np.max(np.abs(X[:, None, :] - X[None, :, :]), axis=2) / np.maximum(1.0, np.max(np.abs(X), axis=1))[None, :]
    keep = []
    for i in range(len(X)):
        if not any(D[i, j] < 1e-6 for j in keep):
            keep.append(i)
    return [X[i] for i in keep]


def _state(case: Case, ev: Evaluated, x: np.ndarray) -> SteadyState:
    J = np.empty((4, 4))
    N.mod_jac(np.ascontiguousarray(x), ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
    eig, st, rh = stability(J)
    a1, a2 = 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])
    pa, ua = response_amplitudes(ev, x)
    return SteadyState(a1=a1, a2=a2, psi1=math.atan2(x[1], x[0]), psi2=math.atan2(x[3], x[2]), x=np.array(x),
                       eigenvalues=eig, stable=st, routh_hurwitz=rh, kind=_kind(a1, a2), phi_amp=pa, u_amp=ua)


def steady_states(params: Parameters, *, model: str = "centered", resonance: str = "primary",
                  ordering=None, order: int = 3) -> list:
    """All fixed points of the modulation equations found from a fixed grid of Newton starts.

    Returns
    -------
    list of SteadyState
        Trivial, semi-trivial and coupled states, sorted by (kind, a1, a2); states that differ
        only by a symmetry of the equations (same amplitudes) are listed once.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    case = get_case(model, resonance, ordering, order)
    ev = evaluate(case, params)
    states = [_state(case, ev, x) for x in _find_fixed_points(case, ev)]
    uniq = []
    for s in states:
        if not any(abs(s.a1 - u.a1) < 1e-7 * max(1, u.a1) and abs(s.a2 - u.a2) < 1e-7 * max(1, u.a2) for u in uniq):
            uniq.append(s)
    order = {"trivial": 0, "semi-trivial": 1, "coupled": 2}
    return sorted(uniq, key=lambda s: (order[s.kind], s.a1, s.a2))
