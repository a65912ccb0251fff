"""Steady states of the modulation equations, their stability, and resonance curves.

A fixed point ``B*`` of the rotating-frame modulation equations (``A_j = B_j exp(i lam_j t)``)
is a periodic (or, for incommensurate lam, quasi-periodic) response of the reconstructed
third-order solution.  Stability: eigenvalues of the real 4x4 Jacobian in
``(Re B1, Im B1, Re B2, Im B2)`` -- Cartesian, so semi-trivial states ``a_j = 0`` are regular --
and, evaluated beside them from the same Jacobian, the Routh-Hurwitz conditions on its
characteristic polynomial (Faddeev-LeVerrier coefficients, Hurwitz minors).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..dynamics import continuation as C
from ..errors import ParameterError
from ..model.parameters import Parameters
from . import numeric as N
from . import validity as V
from .cases import Case, get_case
from .solution import SMALL_DIVISOR_TOL, Evaluated, evaluate

VARY = ("Omega1", "Omega", "F", "a", "b", "eps", "sigma1", "sigma2", "sigma3")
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
    :func:`numeric.common_period`), ``samples`` per period of the slowest one.
    """
    out = np.empty(4)
    c = ev.case
    N.steady_amplitudes(np.ascontiguousarray(x, dtype=float), ev.lam, ev.serc, c.SER_VAR, c.SER_MONO, c.SER_FREQ,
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


# ------------------------------------------------------------------------------------------
# resonance curves
@dataclass(frozen=True)
class ResonanceBranch:
    """One continued branch: arrays along it (``values`` = the varied parameter).

    Attributes
    ----------
    values, phi_amp, u_amp, a1, a2 : ndarray
        Varied parameter; half peak-to-peak of phi (rad) and u - u_s (m) over the common period;
        scaled amplitudes.
    stable, stable_rh : ndarray of bool
        Eigenvalue and Routh-Hurwitz verdicts (both False at a located branch point, where an
        eigenvalue is zero).
    labels : list of str
        Per point: ``""``, ``"fold"`` or ``"BP"`` (simple branch point, located).
    kind : list of str
        ``trivial``, ``semi-trivial`` or ``coupled`` per point.
    status, message : str
        How the continuation ended (``done`` when it reached the ends of the range, or a branch
        point for a switched branch).
    index : int
        The branch's number (the ``branch`` column).
    parent : int
        Number of the branch it bifurcates from (-1: seeded from a fixed point).
    origin : str
        ``seed`` (fixed points at the ends and a few interior values), ``switch`` (started at a
        branch point) or ``search`` (found by the global search at sampled values: not connected
        to the seeds, e.g. an isola).
    depth : int
        Switching level (0 for seeded branches).
    valid : ndarray of bool
        Per point: the scaled amplitudes are inside the expansion's range (:data:`AMPLITUDE_RANGE`).
    notes : list of dict
        Each stretch outside the range: ``from``, ``to`` (point indices, inclusive) and
        ``reason`` in words, e.g. "a1 = 4.4: amplitude beyond the expansion's range (a1 ≲ 2)".
    x : ndarray (n, 4)
        The fixed points ``(Re B1, Im B1, Re B2, Im B2)``.
    """

    values: np.ndarray
    phi_amp: np.ndarray
    u_amp: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    stable: np.ndarray
    stable_rh: np.ndarray
    labels: list  # one string per point: "", "fold" or "BP"
    kind: list
    status: str
    message: str
    index: int = 0
    parent: int = -1
    origin: str = "seed"
    depth: int = 0
    valid: np.ndarray | None = None
    notes: list | None = None
    x: np.ndarray | None = None


@dataclass(frozen=True)
class ResonanceCurve:
    """Every traced branch of the steady states along ``vary``.

    Attributes
    ----------
    branches : list of ResonanceBranch
        Numbered by ``ResonanceBranch.index`` (its position in the list).
    branch_points : list of dict
        One per located simple branch point: ``value`` (of ``vary``), ``x`` (Re B1, Im B1, Re B2,
        Im B2), ``a1``, ``a2``, ``phi_amp``, ``u_amp``, ``branch`` (where it was found), ``index``
        (its point on that branch), ``on`` (every (branch, index) that passes through it) and
        ``children`` (branches switched onto there).
    validity : list of str
        Plain-words warnings for the whole curve (parameters, and amplitude beyond the range):
        the ``words`` of ``findings``.
    findings : tuple of validity.Finding
        The same, structured (docs/physics.md §6).
    counts : dict
        ``branches``, ``points``, ``steps``, ``branch_points``.
    """

    vary: str
    start: float
    stop: float
    branches: list
    status: str
    message: str
    params: Parameters
    model: str
    resonance: str
    validity: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    branch_points: list = field(default_factory=list)
    depth: int = 0
    findings: tuple = ()

    def rows(self) -> list:
        out = []
        for bi, br in enumerate(self.branches):
            valid = br.valid if br.valid is not None else np.ones(len(br.values), bool)
            for i in range(len(br.values)):
                out.append({self.vary: float(br.values[i]), "branch": bi, "phi_amp": float(br.phi_amp[i]),
                            "u_amp": float(br.u_amp[i]), "a1": float(br.a1[i]), "a2": float(br.a2[i]),
                            "stable": bool(br.stable[i]), "label": br.labels[i], "valid": bool(valid[i])})
        return out

    def summary(self) -> dict:
        return {"vary": self.vary, "start": self.start, "stop": self.stop, "model": self.model,
                "resonance": self.resonance, "status": self.status, "message": self.message,
                "branches": len(self.branches), "validity": list(self.validity), "counts": dict(self.counts),
                "depth": self.depth,
                "branch_info": [{"branch": b.index, "parent": b.parent, "origin": b.origin, "depth": b.depth,
                                 "status": b.status, "message": b.message} for b in self.branches],
                "branch_points": [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in bp.items()}
                                  for bp in self.branch_points]}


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


def resonance_curve(params: Parameters, *, model: str = "centered", resonance: str = "primary", vary: str = "Omega1",
                    start: float, stop: float, points: int = 400, engine: str = "compiled",
                    depth: int = 2, ordering=None, order: int = 3) -> ResonanceCurve:
    """Every steady-state branch of the modulation equations along ``vary`` in [start, stop].

    Branches are seeded with every fixed point at the ends and a few interior values and
    followed by pseudo-arclength continuation, folds flagged.  Simple branch points (e.g. the
    pitchfork a2 = 0 -> a2 != 0 of the 1:1 absorber) are located and labelled ``BP``, and the
    bifurcating branches followed from them (``depth`` levels); a global multistart search at
    sampled parameter values adds branches not connected to the others (isolas).  Each point
    carries eigenvalue stability, the Routh-Hurwitz verdict and whether its amplitudes are
    inside the expansion's range (``valid``).  See :mod:`pendabsorb.perturbation.branches`.

    Parameters
    ----------
    engine : {"compiled", "shared"}
        ``compiled`` (default): the same Keller predictor-corrector as
        :mod:`pendabsorb.dynamics.continuation`, compiled with numba over the tabulated coefficients
        (a 400-point curve in milliseconds); ``shared``: the shared Python continuation itself
        (folds and branch points located by its secant iterations, no switching) -- slower,
        used to cross-check.
    depth : int
        Levels of branch switching at branch points (0: locate and label them only).
    ordering : dict, optional
        eps exponents of small parameters, e.g. ``{"c2": 1}`` for ``c2 = eps c2_hat`` (1, 2 or 3
        for c1, c2; 2 or 3 for f, a, b; default physics.md section 4's: c at eps^2, f, a, b at
        eps^3).  A hatted value is then the physical one over its own power of eps.  An ordering
        whose solvability conditions leave a drive unbalanced is refused
        (``ParameterError("ordering")``).  Not committed orderings are derived once (seconds) and
        cached in the user cache dir.
    order : {3, 4, 5}
        Order of the multiple-scales expansion (corrections to O(eps^(order-1)); 3: physics.md
        section 5).  Orders above 3 are derived on demand (tens of seconds once, then cached).

    Returns
    -------
    ResonanceCurve
        ``branches`` (numbered, with ``parent``/``origin``), ``branch_points``, ``validity``.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if engine not in ("compiled", "shared"):
        raise ParameterError("engine", engine, "'compiled' or 'shared'")
    case = get_case(model, resonance, ordering, order)
    _check_vary(case, vary, start, stop, points)
    if not (isinstance(depth, (int, np.integer)) and 0 <= depth <= 5):
        raise ParameterError("depth", depth, "an integer in [0, 5] (levels of branch switching)")
    if engine == "compiled":
        return _curve_compiled(case, params, vary, float(start), float(stop), int(points), int(depth))
    return _curve_impl(case, params, vary, float(start), float(stop), int(points))


def bifurcation_diagram(params: Parameters, *, model: str = "centered", resonance: str = "primary",
                        vary: str = "Omega1", start: float, stop: float, points: int = 400,
                        depth: int = 3, ordering=None, order: int = 3) -> ResonanceCurve:
    """The automatic bifurcation diagram: every branch over the range, in one call.

    :func:`resonance_curve` with deeper switching (``depth`` levels) and a denser global search
    (twice as many sampled parameter values): branches, their stability, folds and branch points.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if not (isinstance(depth, (int, np.integer)) and 0 <= depth <= 5):
        raise ParameterError("depth", depth, "an integer in [0, 5] (levels of branch switching)")
    case = get_case(model, resonance, ordering, order)
    _check_vary(case, vary, start, stop, points)
    return _curve_compiled(case, params, vary, float(start), float(stop), int(points), int(depth),
                           2 * SEARCH_SAMPLES - 1)


AFFINE = ("sigma1", "F", "a", "b")
"""Varied parameters that every coefficient depends on affinely: a coarse table is exact."""


def _rows(vary, points):
    return 101 if vary in AFFINE else max(points + 1, 201)


_STATUS = {0: "done", 1: "max_steps", 2: "step_too_small", 3: "start_failed"}


def _on_traced(traced, x, lam, window) -> bool:
    """Is the fixed point ``x`` at ``lam`` already on a traced branch ``(values, a1, a2)``?

    Seeds that land on a branch already followed are skipped; ``window`` is the parameter
    distance within which branch points are compared.
    """
    a1, a2 = 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])
    for vals, A1, A2 in traced:
        k = np.abs(vals - lam) <= window
        if np.any(k) and np.min(np.abs(A1[k] - a1) + np.abs(A2[k] - a2)) < 0.02 * max(1.0, a1 + a2):
            return True
    return False


def _search_values(start, stop, n):
    """Parameter values of the global search, ends first (the seeds of the first branches)."""
    inner = list(np.linspace(start, stop, 5)[1:-1])
    extra = [v for v in np.linspace(start, stop, n) if min(abs(v - w) for w in [start, stop] + inner) > 1e-12 * (
        abs(stop - start))]
    return [(start, "seed"), (stop, "seed")] + [(v, "seed") for v in inner] + [(v, "search") for v in extra]


SEARCH_SAMPLES = 9
"""Parameter values at which the global search looks for fixed points off the traced branches."""


def _curve_compiled(case, params, vary, start, stop, points, depth=2, samples=SEARCH_SAMPLES):
    from .branches import Tracer
    from .solution import _half_series, fold_series

    lo, hi = min(start, stop), max(start, stop)
    span = hi - lo
    tab = _Table(case, params, vary, lo - 0.02 * span, hi + 0.02 * span, _rows(vary, points))
    fold, svar, smono, sfreq = _half_series(case)
    ts = np.ascontiguousarray(fold_series(fold, tab.serc))
    amp, mono = case.MOD_AMP, case.MOD_MONO
    tr = Tracer(case, tab, start, stop, points, depth)
    found = [(lam_s, origin, _find_fixed_points(case, ev, _STARTS_FEW))
             for lam_s, origin in _search_values(start, stop, samples) for ev in [tab.evaluated(case, lam_s)]]
    # one amplitude scale for every branch: the largest fixed point anywhere in the range (a branch
    # seeded at a small amplitude that grows large is then not followed in steps of the small one)
    tr.x_scale = max([1.0] + [float(np.max(np.abs(x))) for _, _, xs in found for x in xs])
    for lam_s, origin, xs in found:
        for x in xs:
            a = 2 * math.hypot(x[0], x[1]) + 2 * math.hypot(x[2], x[3])
            if tr.on_traced(x, lam_s, 2e-3 * max(1.0, a)):
                continue
            tr.seed(x, lam_s, origin)
    # branch points into the point lists, then the properties of every point
    branches, bp_rows = [], []
    for bi, rb in enumerate(tr.raw):
        lamv, xsb, folds = list(rb["lam"]), list(rb["x"]), list(rb["fold"])
        is_bp = [False] * len(lamv)
        is_bp[0] = rb["ends"][0]
        is_bp[-1] = rb["ends"][1] or is_bp[-1]
        bp_at = {}
        for k, j, x, lam in sorted(rb["bps"], key=lambda r: -r[0]):
            lamv.insert(k + 1, lam)
            xsb.insert(k + 1, x)
            folds.insert(k + 1, False)
            is_bp.insert(k + 1, True)
            bp_at = {kk + (1 if kk > k else 0): jj for kk, jj in bp_at.items()}
            bp_at[k + 1] = j
        lamv = np.asarray(lamv, dtype=float)
        xsb = np.ascontiguousarray(np.vstack(xsb))
        nb = len(lamv)
        jac, st_rh = np.empty((nb, 4, 4)), np.empty(nb, np.bool_)
        pa, ua = np.empty(nb), np.empty(nb)
        N.branch_properties(xsb, lamv, nb, tab.modc, tab.lam, ts, np.ascontiguousarray(tab.omega), tab.lo, tab.h,
                            amp, mono, svar, smono, sfreq, np.ascontiguousarray(tab.eps, dtype=float), 64, jac,
                            st_rh, pa, ua)
        st = np.max(np.linalg.eigvals(jac).real, axis=1) < 0.0
        bpm = np.array(is_bp)
        st[bpm] = False  # an eigenvalue is zero there: not asymptotically stable (and both verdicts agree)
        st_rh[bpm] = False
        a1 = 2 * np.hypot(xsb[:, 0], xsb[:, 1])
        a2 = 2 * np.hypot(xsb[:, 2], xsb[:, 3])
        valid, notes = V.curve_points(a1, a2)
        labels = ["BP" if q else ("fold" if f else "") for q, f in zip(is_bp, folds)]
        branches.append(ResonanceBranch(values=lamv, phi_amp=pa, u_amp=ua, a1=a1, a2=a2, stable=st, stable_rh=st_rh,
                                        labels=labels, kind=_kinds(a1, a2),
                                        status=rb["status"], message=rb["message"], index=bi, parent=rb["parent"],
                                        origin=rb["origin"], depth=rb["depth"], valid=valid, notes=notes, x=xsb))
        for k, j in bp_at.items():
            bp_rows.append((j, bi, k))
    bps = []
    for j, p in enumerate(tr.bps):
        on = [(bi, k) for jj, bi, k in bp_rows if jj == j]
        for bi, br in enumerate(branches):  # switched branches start (and may end) at the branch point
            for k in (0, len(br.values) - 1):
                if br.labels[k] == "BP" and abs(br.values[k] - p["lam"]) <= 1e-9 * span and np.allclose(
                        tr.raw[bi]["x"][0 if k == 0 else -1], p["x"], atol=1e-9):
                    on.append((bi, k))
        bi0, k0 = min(on) if on else (p["branch"], 0)
        br0 = branches[bi0]
        bps.append({"value": float(p["lam"]), "x": np.asarray(p["x"], float), "a1": float(br0.a1[k0]),
                    "a2": float(br0.a2[k0]), "phi_amp": float(br0.phi_amp[k0]), "u_amp": float(br0.u_amp[k0]),
                    "branch": int(p["branch"]), "index": int(k0), "on": sorted(set(on)),
                    "children": list(p["children"])})
    ev0 = evaluate(case, params)
    found = V.unique(V.of_case(params, ev0) + V.curve_range(vary, branches))
    ok = all(b.status == "done" for b in branches)
    counts = {"branches": len(branches), "points": int(sum(len(b.values) for b in branches)),
              "steps": int(tr.n_steps), "branch_points": len(bps)}
    msg = f"{len(branches)} branch(es)" + (f", {len(bps)} branch point(s)" if bps else "")
    return ResonanceCurve(vary=vary, start=start, stop=stop, branches=branches,
                          status="ok" if ok and branches else ("warning" if branches else "failed"),
                          message=msg + ("" if ok else "; some branches stopped early"),
                          params=params, model=case.model, resonance=case.resonance, validity=V.words(found),
                          findings=tuple(found), counts=counts,
                          branch_points=bps, depth=depth)


def _curve_impl(case, params, vary, start, stop, points):
    lo, hi = min(start, stop), max(start, stop)
    span = hi - lo
    tab = _Table(case, params, vary, lo - 0.02 * span, hi + 0.02 * span, _rows(vary, points))
    amp, mono = case.MOD_AMP, case.MOD_MONO
    r = np.empty(4)
    Jx = np.empty((4, 4))
    counts = {"residual": 0, "jacobian": 0}

    def residual(x, lam):
        modc, la, _, _ = tab.coef(lam)
        N.mod_rhs(x, modc, amp, mono, la, r)
        counts["residual"] += 1
        return r.copy()

    def jacobian(x, lam):
        modc, la, dm, dl = tab.coef(lam)
        N.mod_jac(x, modc, amp, mono, la, Jx)
        N.mod_rhs(x, dm, amp, mono, dl, r)  # the equations are linear in the coefficients
        counts["jacobian"] += 1
        return Jx.copy(), r.copy()

    ds = 1.0 / points
    opts = C.ContinuationOptions(ds=ds, ds_min=1e-6 * ds, ds_max=1.5 * ds, max_steps=8 * points, lam_scale=span,
                                 newton_tol=1e-11, max_turn=0.3, detect_branch_points=True)
    branches = []
    seeds_lam = [start, stop] + list(np.linspace(start, stop, 5)[1:-1])
    traced = []  # (values, a1, a2) of traced branches, to skip seeds already on one

    def on_traced(x, lam):
        return _on_traced(traced, x, lam, 1.5 * span * 4 * ds)

    for lam_s in seeds_lam:
        ev = tab.evaluated(case, lam_s)
        for x in _find_fixed_points(case, ev, _STARTS_FEW):
            if on_traced(x, lam_s):
                continue
            parts = []
            xs_ = max(1.0, float(np.max(np.abs(x))))  # large responses: arclength in units of the seed
            o = dataclasses.replace(opts, x_scale=(xs_,) * 4)
            for end in (stop, start):
                if end == lam_s:
                    continue
                b = C.continuation(residual, x, lam_s, end, o, jacobian=jacobian, name=vary)
                parts.append(b)
            if not parts:
                continue
            # join: reversed backward part + forward part
            if len(parts) == 2:
                f, bk = parts
                lamv = np.concatenate([bk.lam[::-1], f.lam[1:]])
                xs = np.vstack([bk.x[::-1], f.x[1:]])
                nb = len(bk.lam)
                folds = [nb - 1 - i for i in bk.folds()] + [nb - 1 + i for i in f.folds() if i > 0]
                bps = [nb - 1 - i for i in bk.branch_points()] + [nb - 1 + i for i in f.branch_points() if i > 0]
                status = "done" if (f.success and bk.success) else f"{f.status}/{bk.status}"
                msg = f.message if not f.success else bk.message
            else:
                b = parts[0]
                lamv, xs, folds, bps, status, msg = b.lam, b.x, b.folds(), b.branch_points(), b.status, b.message
                if lam_s == stop:
                    lamv, xs = lamv[::-1], xs[::-1]
                    folds = [len(lamv) - 1 - i for i in folds]
                    bps = [len(lamv) - 1 - i for i in bps]
            branches.append(_branch_arrays(case, tab, lamv, xs, folds, status, msg, bps, len(branches)))
            br = branches[-1]
            traced.append((br.values, br.a1, br.a2))
    ev0 = evaluate(case, params)
    found = V.unique(V.of_case(params, ev0) + V.curve_range(vary, branches))
    ok = all(b.status == "done" for b in branches)
    counts.update({"branches": len(branches), "points": int(sum(len(b.values) for b in branches)),
                   "branch_points": sum(lab == "BP" for b in branches for lab in b.labels)})
    return ResonanceCurve(vary=vary, start=start, stop=stop, branches=branches,
                          status="ok" if ok and branches else ("warning" if branches else "failed"),
                          message=f"{len(branches)} branch(es)" + ("" if ok else "; some branches stopped early"),
                          params=params, model=case.model, resonance=case.resonance, validity=V.words(found),
                          findings=tuple(found), counts=counts)


def _branch_arrays(case, tab, lamv, xs, folds, status, msg, bps=(), index=0):
    n = len(lamv)
    phi_amp, u_amp, a1, a2 = (np.empty(n) for _ in range(4))
    st, st_rh = np.empty(n, bool), np.empty(n, bool)
    kinds = []
    J = np.empty((4, 4))
    for i in range(n):
        ev = tab.evaluated(case, lamv[i])
        x = np.ascontiguousarray(xs[i])
        N.mod_jac(x, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
        _eig, s1, rh = stability(J)
        st[i], st_rh[i] = s1, rh["stable"]
        a1[i], a2[i] = 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])
        phi_amp[i], u_amp[i] = response_amplitudes(ev, x)
        kinds.append(_kind(a1[i], a2[i]))
    labels = [""] * n
    for i in folds:
        if 0 <= i < n:
            labels[i] = "fold"
    for i in bps:
        if 0 <= i < n:
            labels[i] = "BP"
            st[i] = st_rh[i] = False  # a zero eigenvalue: not asymptotically stable
    valid, notes = V.curve_points(a1, a2)
    return ResonanceBranch(values=np.asarray(lamv, float), phi_amp=phi_amp, u_amp=u_amp, a1=a1, a2=a2, stable=st,
                           stable_rh=st_rh, labels=labels, kind=kinds, status=status, message=msg, index=index,
                           valid=valid, notes=notes, x=np.asarray(xs, float))
