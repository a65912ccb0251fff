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

from .. import continuation as C
from ..errors import ParameterError
from ..parameters import Parameters
from . import numeric as N
from .cases import Case, get_case
from .solution import SMALL_DIVISOR_TOL, Evaluated, evaluate, validity_warnings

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


def _period(ev: Evaluated, x) -> float:
    """One period of the slowest active fundamental (omega_j + lam_j of the non-zero amplitudes)."""
    f = []
    if math.hypot(x[0], x[1]) > _AMP_TOL:
        f.append(abs(ev.omega[0] + ev.lam[0]))
    if math.hypot(x[2], x[3]) > _AMP_TOL:
        f.append(abs(ev.omega[1] + ev.lam[1]))
    f = [v for v in f if v > 1e-9] or [ev.omega[0]]
    return 2 * math.pi / min(f)


def response_amplitudes(ev: Evaluated, x: np.ndarray, samples: int = 96) -> tuple:
    """Half peak-to-peak of the reconstructed phi (rad) and u - u_s (m) at the fixed point x."""
    out = np.empty(4)
    c = ev.case
    N.steady_half_ptp(np.ascontiguousarray(x, dtype=float), ev.lam, ev.serc, c.SER_VAR, c.SER_MONO, c.SER_FREQ,
                      ev.omega, _period(ev, x), samples, out)
    return ev.eps * float(out[0]), ev.eps * float(out[2])


def _kind(a1, a2):
    if a1 < _AMP_TOL and a2 < _AMP_TOL:
        return "trivial"
    if a1 < _AMP_TOL or a2 < _AMP_TOL:
        return "semi-trivial"
    return "coupled"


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
    roots = []
    for x in out[ok]:
        # semi-trivial roots: snap tiny amplitudes to exactly zero
        x = x.copy()
        if math.hypot(x[0], x[1]) < 1e-9:
            x[0] = x[1] = 0.0
        if math.hypot(x[2], x[3]) < 1e-9:
            x[2] = x[3] = 0.0
        if math.hypot(x[0], x[1]) > 50 or math.hypot(x[2], x[3]) > 50:
            continue
        if not any(np.max(np.abs(x - y)) < 1e-6 * max(1.0, np.max(np.abs(y))) for y in roots):
            roots.append(x)
    return roots


def _state(case: Case, ev: Evaluated, x: np.ndarray) -> SteadyState:
    J = np.empty((4, 4))
    N.mod_jac(np.ascontiguousarray(x), ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
    eig, st, rh = stability(J)
    a1, a2 = 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])
    pa, ua = response_amplitudes(ev, x)
    return SteadyState(a1=a1, a2=a2, psi1=math.atan2(x[1], x[0]), psi2=math.atan2(x[3], x[2]), x=np.array(x),
                       eigenvalues=eig, stable=st, routh_hurwitz=rh, kind=_kind(a1, a2), phi_amp=pa, u_amp=ua)


def steady_states(params: Parameters, *, model: str = "centered", resonance: str = "primary") -> list:
    """All fixed points of the modulation equations found from a fixed grid of Newton starts.

    Returns
    -------
    list of SteadyState
        Trivial, semi-trivial and coupled states, sorted by (kind, a1, a2); states that differ
        only by a symmetry of the equations (same amplitudes) are listed once.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    case = get_case(model, resonance)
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
    """One continued branch: arrays along it (``values`` = the varied parameter)."""

    values: np.ndarray
    phi_amp: np.ndarray
    u_amp: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    stable: np.ndarray
    stable_rh: np.ndarray
    labels: list  # one string per point: "" or "fold"
    kind: list
    status: str
    message: str


@dataclass(frozen=True)
class ResonanceCurve:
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

    def rows(self) -> list:
        out = []
        for bi, br in enumerate(self.branches):
            for i in range(len(br.values)):
                out.append({self.vary: float(br.values[i]), "branch": bi, "phi_amp": float(br.phi_amp[i]),
                            "u_amp": float(br.u_amp[i]), "a1": float(br.a1[i]), "a2": float(br.a2[i]),
                            "stable": bool(br.stable[i]), "label": br.labels[i]})
        return out

    def summary(self) -> dict:
        return {"vary": self.vary, "start": self.start, "stop": self.stop, "model": self.model,
                "resonance": self.resonance, "status": self.status, "message": self.message,
                "branches": len(self.branches), "validity": list(self.validity), "counts": dict(self.counts)}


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
        inp[10] = values / (params.ell**2 * (params.m + params.M)) / e**3
    elif vary == "a":
        inp[11] = values / e**3
    elif vary == "b":
        inp[12] = values / e**3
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
                    start: float, stop: float, points: int = 400, engine: str = "compiled") -> ResonanceCurve:
    """Steady-state branches of the modulation equations along ``vary`` in [start, stop].

    Branches are seeded with every fixed point at a few parameter values and followed by
    pseudo-arclength continuation, folds flagged.  Each point carries eigenvalue stability and
    the Routh-Hurwitz verdict.

    Parameters
    ----------
    engine : {"compiled", "shared"}
        ``compiled`` (default): the same Keller predictor-corrector as
        :mod:`pendabsorb.continuation`, compiled with numba over the tabulated coefficients
        (a 400-point curve in milliseconds); ``shared``: the shared Python continuation itself
        (folds located by its secant iteration) -- slower, used to cross-check.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if engine not in ("compiled", "shared"):
        raise ParameterError("engine", engine, "'compiled' or 'shared'")
    case = get_case(model, resonance)
    _check_vary(case, vary, start, stop, points)
    if engine == "compiled":
        return _curve_compiled(case, params, vary, float(start), float(stop), int(points))
    return _curve_impl(case, params, vary, float(start), float(stop), int(points))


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


def _curve_compiled(case, params, vary, start, stop, points):
    from .solution import _half_series, fold_series

    lo, hi = min(start, stop), max(start, stop)
    span = hi - lo
    tab = _Table(case, params, vary, lo - 0.02 * span, hi + 0.02 * span, _rows(vary, points))
    fold, svar, smono, sfreq = _half_series(case)
    ts = np.ascontiguousarray(fold_series(fold, tab.serc))
    amp, mono = case.MOD_AMP, case.MOD_MONO
    ds = 1.0 / points
    max_steps = 8 * points
    seeds_lam = [start, stop] + list(np.linspace(start, stop, 5)[1:-1])
    traced, branches = [], []
    n_steps = 0

    def on_traced(x, lam):
        return _on_traced(traced, x, lam, 6 * span * ds)

    for lam_s in seeds_lam:
        ev = tab.evaluated(case, lam_s)
        for x in _find_fixed_points(case, ev, _STARTS_FEW):
            if on_traced(x, lam_s):
                continue
            xs_ = max(1.0, float(np.max(np.abs(x))))
            parts = []
            for end in (stop, start):
                if end == lam_s:
                    parts.append(None)
                    continue
                ox = np.empty((max_steps + 3, 4))
                ol = np.empty(max_steps + 3)
                of = np.zeros(max_steps + 3, dtype=np.bool_)
                n, st = N.arclength(np.ascontiguousarray(x), lam_s, end, tab.modc, tab.lam, tab.lo, tab.h, amp, mono,
                                    xs_, span, ds, 1.5 * ds, 1e-6 * ds, max_steps, ox, ol, of)
                n_steps += n
                parts.append((ol[:n], ox[:n], of[:n], _STATUS[st]))
            fw, bw = parts
            pieces = []
            if bw is not None and len(bw[0]):
                pieces.append((bw[0][::-1], bw[1][::-1], bw[2][::-1]))
            if fw is not None and len(fw[0]):
                sl = slice(1, None) if pieces else slice(None)
                pieces.append((fw[0][sl], fw[1][sl], fw[2][sl]))
            if not pieces:
                continue
            lamv = np.concatenate([p_[0] for p_ in pieces])
            xsb = np.ascontiguousarray(np.vstack([p_[1] for p_ in pieces]))
            folds = np.concatenate([p_[2] for p_ in pieces])
            sts = [p_[3] for p_ in (fw, bw) if p_ is not None]
            status = "done" if all(v == "done" for v in sts) else "/".join(sts)
            nb = len(lamv)
            st, st_rh = np.empty(nb, np.bool_), np.empty(nb, np.bool_)
            pa, ua = np.empty(nb), np.empty(nb)
            N.branch_properties(xsb, lamv, nb, tab.modc, tab.lam, ts, np.ascontiguousarray(tab.omega), tab.lo, tab.h,
                                amp, mono, svar, smono, sfreq, np.ascontiguousarray(tab.eps, dtype=float), 64, st,
                                st_rh, pa, ua)
            a1 = 2 * np.hypot(xsb[:, 0], xsb[:, 1])
            a2 = 2 * np.hypot(xsb[:, 2], xsb[:, 3])
            br = ResonanceBranch(values=lamv, phi_amp=pa, u_amp=ua, a1=a1, a2=a2, stable=st, stable_rh=st_rh,
                                 labels=["fold" if f else "" for f in folds],
                                 kind=[_kind(u, v) for u, v in zip(a1, a2)], status=status,
                                 message="reached both ends" if status == "done" else f"stopped: {status}")
            branches.append(br)
            traced.append((br.values, br.a1, br.a2))
    ev0 = evaluate(case, params)
    warn = validity_warnings(params, ev0)
    ok = all(b.status == "done" for b in branches)
    counts = {"branches": len(branches), "points": int(sum(len(b.values) for b in branches)), "steps": int(n_steps)}
    return ResonanceCurve(vary=vary, start=start, stop=stop, branches=branches,
                          status="ok" if ok and branches else ("warning" if branches else "failed"),
                          message=f"{len(branches)} branch(es)" + ("" if ok else "; some branches stopped early"),
                          params=params, model=case.model, resonance=case.resonance, validity=warn, counts=counts)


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
                                 newton_tol=1e-11, max_turn=0.3)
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
                b = C.continuation(residual, x, lam_s, end, o, jacobian=jacobian)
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
                status = "done" if (f.success and bk.success) else f"{f.status}/{bk.status}"
                msg = f.message if not f.success else bk.message
            else:
                b = parts[0]
                lamv, xs, folds, status, msg = b.lam, b.x, b.folds(), b.status, b.message
                if lam_s == stop:
                    lamv, xs = lamv[::-1], xs[::-1]
                    folds = [len(lamv) - 1 - i for i in folds]
            branches.append(_branch_arrays(case, tab, lamv, xs, folds, status, msg))
            br = branches[-1]
            traced.append((br.values, br.a1, br.a2))
    ev0 = evaluate(case, params)
    warn = validity_warnings(params, ev0)
    ok = all(b.status == "done" for b in branches)
    counts.update({"branches": len(branches), "points": int(sum(len(b.values) for b in branches))})
    return ResonanceCurve(vary=vary, start=start, stop=stop, branches=branches,
                          status="ok" if ok and branches else ("warning" if branches else "failed"),
                          message=f"{len(branches)} branch(es)" + ("" if ok else "; some branches stopped early"),
                          params=params, model=case.model, resonance=case.resonance, validity=warn, counts=counts)


def _branch_arrays(case, tab, lamv, xs, folds, status, msg):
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
    return ResonanceBranch(values=np.asarray(lamv, float), phi_amp=phi_amp, u_amp=u_amp, a1=a1, a2=a2, stable=st,
                           stable_rh=st_rh, labels=labels, kind=kinds, status=status, message=msg)
