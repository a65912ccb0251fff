"""Multiple-scales time solution at order 3, 4 or 5 (docs/physics.md §5): coefficients, initial
amplitudes matched to the initial state, the slow flow by RK4 and the reconstituted series."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from . import numeric as N
from . import validity as V
from .cases import Case, get_case
from .reconstruct import reconstruct_tables
from .validity import SMALL_DIVISOR_TOL


@dataclass(frozen=True)
class Evaluated:
    """Numeric coefficients of one case at one parameter set."""

    case: Case
    modc: np.ndarray
    serc: np.ndarray
    lam: np.ndarray
    small: np.ndarray
    divv: np.ndarray
    omega: np.ndarray  # (omega1, omega2, Omega, Omega1)
    eps: float
    inputs: np.ndarray | None = None  # derive.INPUT_NAMES values (u_s at [7], hatted at [8:13])


def evaluate(case: Case, params: Parameters, tol: float = SMALL_DIVISOR_TOL) -> Evaluated:
    r = params.reduced
    inp = case.inputs(params, r)
    modc, serc, lam, small, divv = case.evaluate(inp, tol)
    w1, w2 = r.omega1_lin[case.model], r.omega2_lin[case.model]
    return Evaluated(case, modc, serc, np.asarray(lam, float), np.asarray(small, bool), np.asarray(divv, float),
                     np.array([w1, w2, params.Omega, params.Omega1]), params.eps, inp)


@cache
def _half_series(case: Case):
    """Weights folding the series onto one row per conjugate pair (the series is real: 2 Re of half).

    Rows with the same (variable, grade, frequency, monomial) -- distinct (n, m) pairs can share
    n + m -- are summed first.  Returns (fold, var, mono, freq); see :func:`fold_series`.
    """
    groups = {}
    for k in range(len(case.SER_VAR)):
        key = (int(case.SER_VAR[k]), int(case.SER_GRADE[k]), tuple(int(v) for v in case.SER_FREQ[k]),
               tuple(int(v) for v in case.SER_MONO[k]))
        groups.setdefault(key, []).append(k)
    reps = []
    for key in groups:
        v, g, f, m = key
        ck = (v, g, tuple(-x for x in f), (m[1], m[0], m[3], m[2]))
        if ck == key or ck not in groups:
            reps.append((key, 1.0))
        elif key < ck:
            reps.append((key, 2.0))
    order, starts, fac = [], [], []
    for key, f_ in reps:
        starts.append(len(order))
        order.extend(groups[key])
        fac.append(f_)
    fold = (np.array(order, dtype=np.int64), np.array(starts, dtype=np.int64), np.array(fac))
    var = np.array([k[0] for k, _ in reps], dtype=np.int64)
    freq = np.array([k[2] for k, _ in reps], dtype=np.int64).reshape(-1, 4)
    mono = np.array([k[3] for k, _ in reps], dtype=np.int64).reshape(-1, 4)
    return fold, var, mono, freq


def fold_series(fold, serc: np.ndarray) -> np.ndarray:
    """Half-series coefficients from the full ones (last axis); sums without BLAS (shared machine)."""
    order, starts, fac = fold
    return np.add.reduceat(serc[..., order], starts, axis=-1) * fac


@cache
def _series_tables(case: Case):
    """The folded series as tables of distinct monomials and frequency vectors (for the kernel).

    Returns ``(fold, var, umono, mi, ufreq, fi)``: term ``k`` of the half series is
    ``umono[mi[k]]`` times ``exp(i ufreq[fi[k]] . w t)``; see :func:`reconstruct.reconstruct_tables`.
    """
    fold, var, mono, freq = _half_series(case)
    umono, mi = np.unique(mono, axis=0, return_inverse=True)
    ufreq, fi = np.unique(freq, axis=0, return_inverse=True)
    return (fold, var, np.ascontiguousarray(umono, dtype=np.int64), np.ascontiguousarray(mi.ravel(), dtype=np.int64),
            np.ascontiguousarray(ufreq, dtype=np.int64), np.ascontiguousarray(fi.ravel(), dtype=np.int64))


_NO_POLAR = np.empty((0, 0))
_ORDINAL = {3: "third", 4: "fourth", 5: "fifth"}


def _series(ev: Evaluated, half: np.ndarray, t: np.ndarray, xB: np.ndarray, polar=_NO_POLAR) -> np.ndarray:
    """:func:`series_at` with the half-series coefficients ``half`` already folded (``polar``: see the kernel)."""
    _, var, umono, mi, ufreq, fi = _series_tables(ev.case)
    out = np.empty((4, len(t)))
    reconstruct_tables(t, xB, ev.lam, half, var, umono, mi, ufreq, fi, ev.omega, out, polar)
    return out


def series_at(ev: Evaluated, t: np.ndarray, xB: np.ndarray) -> np.ndarray:
    """gamma, dgamma/dt, xi, dxi/dt (rows) at times t with rotating-frame amplitudes xB (rows of t)."""
    fold = _series_tables(ev.case)[0]
    return _series(ev, fold_series(fold, ev.serc), np.ascontiguousarray(t, dtype=float),
                   np.ascontiguousarray(xB, dtype=float))


def _initial_amplitudes(ev: Evaluated, target: np.ndarray, half: np.ndarray | None = None):
    """Newton on A(0) = B(0) so that (gamma, dgamma, xi, dxi)(0) of the series meet ``target``.

    Each iteration evaluates the series at x and at its four forward-difference neighbours in
    one kernel call (the kernel is pointwise: the same values as five separate calls).
    """
    if half is None:
        half = fold_series(_series_tables(ev.case)[0], ev.serc)
    w1, w2 = ev.omega[0], ev.omega[1]
    x = np.array([target[0] / 2, -target[1] / (2 * w1), target[2] / 2, -target[3] / (2 * w2)])
    t0 = np.zeros(5)
    X = np.empty((5, 4))
    hs = np.empty(4)
    scale = max(1.0, float(np.max(np.abs(target))))
    it = 0
    ok = False
    for it in range(1, 31):  # noqa: B007 (it is the count reported)
        X[:] = x
        for q in range(4):
            hs[q] = 1e-7 * max(1.0, abs(x[q]))
            X[q + 1, q] += hs[q]
        S = _series(ev, half, t0, X)
        f = S[:, 0] - target
        if np.max(np.abs(f)) < 1e-13 * scale:
            ok = True
            break
        J = ((S[:, 1:] - target[:, None]) - f[:, None]) / hs
        try:
            dx = np.linalg.solve(J, -f)
        except np.linalg.LinAlgError:
            break
        x = x + dx
        if not np.all(np.isfinite(x)):
            break
    return x, ok, it


@dataclass(frozen=True)
class MSTSolution:
    """Third-order multiple-scales solution on a time grid.

    Attributes
    ----------
    t : ndarray
        Times (s).
    phi, dphi, u, du : ndarray
        Physical solution in the model's own coordinates: ``phi = eps gamma`` (rad),
        ``u = u_s + eps xi`` (m), and their rates.
    gamma, xi : ndarray
        Scaled solution (O(1) when the expansion is valid).
    a1, a2, theta1, theta2 : ndarray
        Polar amplitudes and phases, ``A_j = a_j/2 exp(i theta_j)`` (a_j scaled; eps*a_j is physical).
    status, message : str
        ``"ok"``, ``"warning"`` (see ``validity``) or ``"failed"``.
    validity : list of str
        Plain-words warnings about the expansion's validity (the ``words`` of ``findings``).
    findings : tuple of validity.Finding
        The same, structured: rule, parameter, value, threshold (docs/physics.md §6).
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    u: np.ndarray
    du: np.ndarray
    gamma: np.ndarray
    xi: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    theta1: np.ndarray
    theta2: np.ndarray
    status: str
    message: str
    validity: list
    params: Parameters
    model: str
    resonance: str
    counts: dict = field(default_factory=dict)
    findings: tuple = ()

    def columns(self) -> dict:
        return {"phi_mst": self.phi, "dphi_mst": self.dphi, "u_mst": self.u, "du_mst": self.du,
                "a1": self.a1, "a2": self.a2, "theta1": self.theta1, "theta2": self.theta2}

    def summary(self) -> dict:
        return {"model": self.model, "resonance": self.resonance, "status": self.status, "message": self.message,
                "validity": list(self.validity), "eps": self.params.eps, "samples": int(len(self.t)),
                "a1_initial": float(self.a1[0]) if len(self.t) else None,
                "a2_initial": float(self.a2[0]) if len(self.t) else None, "counts": dict(self.counts)}


def solve(params: Parameters, *, model: str = "centered", resonance: str = "primary", t=None, t_end: float = 100.0,
          points: int = 2001, entry: str = "scaled", ordering=None, order: int = 3) -> MSTSolution:
    """Multiple-scales solution of ``model`` under ``resonance`` (third order unless ``order`` says).

    Parameters
    ----------
    params : Parameters
        Physical parameters and initial state (``u(0) = u_s + u0``).
    model : {"centered", "printed", "exact"}
    resonance : str
        A resonance set (see :data:`pendabsorb.perturbation.RESONANCES`).
    t : array_like, optional
        Ascending output times >= 0 (s); default ``linspace(0, t_end, points)``.
    entry : {"scaled", "physical"}
        Only documents how ``params`` was built: the result is the same (the reconstituted
        solution in physical variables does not depend on eps), validity warnings differ in wording.
    ordering : dict, optional
        eps exponents of small parameters, e.g. ``{"c2": 1}`` (see :func:`resonance_curve`).
    order : {3, 4, 5}
        Order of the expansion (see :func:`resonance_curve`).

    Returns
    -------
    MSTSolution

    Raises
    ------
    ParameterError
        Bad model, resonance set, grid or entry.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if entry not in ("scaled", "physical"):
        raise ParameterError("entry", entry, "'scaled' or 'physical'")
    case = get_case(model, resonance, ordering, order)
    if t is None:
        if not (isinstance(points, (int, np.integer)) and 2 <= points <= 10_000_000):
            raise ParameterError("points", points, "an integer in [2, 10000000]")
        if not (math.isfinite(t_end) and t_end > 0):
            raise ParameterError("t_end", t_end, "t_end > 0 s")
        t = np.linspace(0.0, float(t_end), int(points))
    else:
        t = _check_grid(t)
    return _solve_impl(case, params, t)


def _check_grid(t) -> np.ndarray:
    t = np.ascontiguousarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)) or t[0] < 0 or np.any(np.diff(t) < 0):
        raise ParameterError("t", "<array>", "a 1-D ascending array of finite times >= 0 s")
    return t


def modulate(params: Parameters, *, model: str = "centered", resonance: str = "primary", t,
             ordering=None, order: int = 3) -> Modulation:
    """The solved modulation equations of ``model`` under ``resonance`` on the grid ``t``.

    The part of :func:`solve` that does not depend on which output samples are wanted:
    coefficients, initial amplitudes and the slow flow ``B(t)`` on the whole grid.  The series
    is then evaluated on any slice with :meth:`Modulation.columns` (pointwise in t: consecutive
    slices give exactly the values of the whole grid), and :meth:`Modulation.solution` is
    ``solve(params, model=model, resonance=resonance, t=t)``.  For a consumer that streams a
    run in chunks (the dashboard's service) and pays for the solution once.

    Raises
    ------
    ParameterError
        Bad params, model, resonance set or grid.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    return _modulate_impl(get_case(model, resonance, ordering, order), params, _check_grid(t))


@dataclass(frozen=True)
class Modulation:
    """Solved slow flow of one case and parameter set on a time grid (see :func:`modulate`).

    Attributes
    ----------
    case : Case
    params : Parameters
    ev : Evaluated
        The numeric coefficients.
    t : ndarray
        The grid (s).
    xB : ndarray, shape (len(t), 4)
        Rotating-frame amplitudes ``(Re B1, Im B1, Re B2, Im B2)`` at ``t``.
    half : ndarray
        Folded series coefficients (one per conjugate pair).
    converged : bool
        The initial amplitudes meet the initial state.
    newton_iterations, rk4_steps : int
    """

    case: Case
    params: Parameters
    ev: Evaluated
    t: np.ndarray
    xB: np.ndarray
    half: np.ndarray
    converged: bool
    newton_iterations: int
    rk4_steps: int

    def columns(self, start: int = 0, stop: int | None = None, phases: bool = False) -> dict:
        """``phi, dphi, u, du, gamma, xi, a1, a2`` on samples ``[start, stop)`` of the grid.

        ``phases`` adds ``arg1, arg2``: the phases of ``A_1, A_2`` wrapped to (-pi, pi] (unwrapped
        over the whole grid they are :meth:`solution`'s ``theta1, theta2``).
        """
        sl = slice(start, stop)
        t = self.t[sl]
        pol = np.empty((4 if phases else 2, t.shape[0]))
        ser = _series(self.ev, self.half, t, self.xB[sl], pol)
        e = self.params.eps
        us = float(self.ev.inputs[7])
        out = {"phi": e * ser[0], "dphi": e * ser[1], "u": us + e * ser[2], "du": e * ser[3], "gamma": ser[0],
               "xi": ser[2], "a1": pol[0], "a2": pol[1]}
        if phases:
            out["arg1"], out["arg2"] = pol[2], pol[3]
        return out

    def findings(self, cols: dict) -> list:
        """The :mod:`validity` findings of the whole grid's columns ``cols`` (:meth:`columns`)."""
        finite = all(bool(np.all(np.isfinite(cols[k]))) for k in ("phi", "dphi", "u", "du"))
        amps = (float(np.max(cols["a1"])), float(np.max(cols["a2"]))) if finite else None
        return V.unique(V.initial_state(self.converged) + V.of_case(self.params, self.ev, amps))

    def assess(self, cols: dict, found: list | None = None) -> tuple[str, str, list]:
        """``(status, message, validity)`` from the whole grid's columns ``cols`` (:meth:`columns`).

        Finite ``phi, dphi, u, du`` is finite series (``eps <= 0.5``, ``u_s`` finite);
        ``found``: :meth:`findings` of ``cols`` when already computed.
        """
        finite = all(bool(np.all(np.isfinite(cols[k]))) for k in ("phi", "dphi", "u", "du"))
        warn = V.words(self.findings(cols) if found is None else found)
        status = "failed" if not finite else ("warning" if warn else "ok")
        msg = {"ok": f"{_ORDINAL[self.case.order]}-order solution within its assumptions",
               "warning": f"{len(warn)} validity warning(s)",
               "failed": "the modulation equations blew up (amplitudes not finite)"}[status]
        return status, msg, warn

    def solution(self) -> MSTSolution:
        """The :class:`MSTSolution` on the whole grid."""
        c = self.columns(phases=True)
        found = self.findings(c)
        status, msg, warn = self.assess(c, found)
        th = np.stack([c["arg1"], c["arg2"]])
        N.unwrap_rows(th, 0, 2)
        case, ev = self.case, self.ev
        return MSTSolution(t=self.t, phi=c["phi"], dphi=c["dphi"], u=c["u"], du=c["du"], gamma=c["gamma"],
                           xi=c["xi"], a1=c["a1"], a2=c["a2"], theta1=th[0], theta2=th[1], status=status,
                           message=msg, validity=warn, params=self.params, model=case.model,
                           resonance=case.resonance,
                           counts={"newton_iterations": self.newton_iterations, "rk4_steps": self.rk4_steps,
                                   "terms_modulation": int(len(ev.modc)), "terms_series": int(len(ev.serc))},
                           findings=tuple(found))


def _modulate_impl(case: Case, params: Parameters, t: np.ndarray) -> Modulation:
    ev = evaluate(case, params)
    half = fold_series(_series_tables(case)[0], ev.serc)
    e = params.eps
    target = np.array([params.phi0 / e, params.dphi0 / e, params.u0 / e, params.du0 / e])
    x0, ok, it = _initial_amplitudes(ev, target, half)
    xB = np.empty((len(t), 4))
    J = np.empty((4, 4))
    N.mod_jac(x0, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
    rate = max(float(np.sqrt(np.sum(J * J))), float(np.max(np.abs(ev.lam))), 1e-12)
    # h * rate <= 0.002: RK4 and its Hermite output stay well below the O(eps^3) truncation error
    hmax = 0.002 / rate
    steps = N.integrate_rk4(t, x0, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, hmax, xB)
    return Modulation(case, params, ev, t, xB, half, bool(ok), int(it), int(steps))


def _solve_impl(case: Case, params: Parameters, t: np.ndarray) -> MSTSolution:
    return _modulate_impl(case, params, t).solution()
