"""Pseudo-arclength tracking of one branch of periodic orbits, with its own step control.

Keller's bordered corrector on the shooting residual (:mod:`.shooting`); the step follows the
turning of the tangent in scaled variables and never jumps a resonance that the model's linear
response predicts.  Test functions between accepted points locate folds and branch points
(docs/physics.md section 7).  Public names are re-exported by :mod:`pendabsorb.dynamics.orbits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.parameters import Parameters
from .arclength import halving_step, step_too_small
from .callback import STOPPED, Outcome, Stop, report
from .continuation import Branch, ContinuationOptions, newton
from .forcing import STAT_KEYS, StatColumns
from .shooting import _Shooting

__all__ = ["OrbitBranch"]

@dataclass(frozen=True)
class OrbitBranch(Outcome, StatColumns):
    """A branch of periodic orbits continued in ``vary``.

    Attributes
    ----------
    vary : str
        The parameter (one of :data:`VARY`).
    lam : ndarray (k,)
        Its values along the branch.
    x0 : ndarray (k, 4)
        Orbit states at ``t = 0``.
    period : ndarray (k,)
    multipliers : ndarray (k, 4) complex
    stable : ndarray (k,) bool
    phi_amp, u_amp, phi_rms, u_rms, phi_mean, u_mean, a1, a2 : ndarray (k,)
        Orbit statistics (:func:`orbit_stats`, the fields of :class:`StatColumns`).
    labels : list of (int, str)
        ``fold``, ``period-doubling``, ``neimark-sacker`` at branch indices.
    status, message : str
        Of the continuation (``"done"`` when the whole range was covered).
    n_steps, n_newton, n_integrations, n_rhs : int
    params : Parameters
        The parameter set at the start (``vary`` replaced along the branch).
    model : str
    period_multiple : int
    continuation : Branch
        The raw continuation result.
    """

    vary: str
    lam: np.ndarray
    x0: np.ndarray
    period: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    labels: list
    n_steps: int
    n_newton: int
    n_integrations: int
    n_rhs: int
    params: Parameters
    model: str
    period_multiple: int
    continuation: Branch = field(repr=False)

    def label_at(self, i: int) -> str:
        return ",".join(lab for j, lab in self.labels if j == i)

    def indices(self, label: str) -> list[int]:
        return [j for j, lab in self.labels if lab == label]

    def __len__(self) -> int:
        return len(self.lam)


# ---- branch tracking with its own step control ------------------------------------------------
_TURN_TARGET = 0.15  # rad between consecutive unit tangents on a well-resolved stretch
_TURN_MAX = 0.4  # a step that turns the tangent more is retried shorter
_TRACK_MIN = 80  # tracked steps over the estimated arclength, whatever the output density
_TRACK_PER_ROW = 0.35  # and at most this many per requested output row (the rest is thinned)


@dataclass
class _Scales:
    """Scales of ``z = (x/xs, lam/ls)``; ``xs`` grows with the amplitudes met along the way."""

    xs: np.ndarray
    ls: float
    w: float  # the largest forcing frequency of the range (rad/s): dphi ~ w phi
    guide: tuple | None = None  # (lam grid, cumulative arclength) of the linear estimate

    def lam_room(self, lam: float, sign: float, budget: float) -> float:
        """Largest |d lam| (scaled) from ``lam`` towards ``sign`` over which the linear estimate's
        arclength stays within ``budget``: a step must not jump a narrow peak it cannot see."""
        if self.guide is None:
            return math.inf
        g, cum = self.guide
        a0 = float(np.interp(lam, g, cum))
        a1 = a0 + budget if sign > 0 else a0 - budget
        if a1 >= cum[-1] or a1 <= 0.0:
            return math.inf
        return abs(float(np.interp(a1, cum, g)) - lam) / self.ls

    def adapt(self, d: dict) -> np.ndarray | None:
        """Grow ``xs`` when an orbit's amplitude passes twice its scale; the ratios, or None."""
        ap, au = d.get("phi_amp", 0.0), d.get("u_amp", 0.0)
        new = self.xs.copy()
        if math.isfinite(ap) and ap > 2 * self.xs[0]:
            new[:2] = [ap, ap * self.w]
        if math.isfinite(au) and au > 2 * self.xs[2]:
            new[2:] = [au, au * self.w]
        if np.array_equal(new, self.xs):
            return None
        ratio = self.xs / new
        self.xs = new
        return ratio


class _Tracker:
    """Pseudo-arclength tracking of one branch of orbits of ``S`` (see :func:`follow_orbits`).

    Step control: the step is sized so the unit tangent turns by about ``_TURN_TARGET`` per step
    (curvature control: peaks and folds get short steps, flat flanks long ones), never longer
    than ``ds_max``; a step that fails Newton or turns by more than ``_TURN_MAX`` is halved.
    Test functions between accepted points: the tangent's lam-component (fold) and
    ``det([J; t^T])`` of the bordered shooting Jacobian (branch point, BP: it changes sign
    where the Jacobian loses rank with the parameter direction transversal, not at a fold);
    a BP is confirmed by ``det(M - I)`` changing sign in the same step and located on it.
    """

    def __init__(self, S: _Shooting, sc: _Scales, lo: float, hi: float, ds: float, ds_min: float, ds_max: float,
                 max_steps: int, newton_tol: float, newton_max_iter: int, on_point=None):
        self.S, self.sc, self.lo, self.hi = S, sc, lo, hi
        self.ds, self.ds_min, self.ds_max = ds, ds_min, ds_max
        self.max_steps, self.tol, self.max_iter = max_steps, newton_tol, newton_max_iter
        self.on_point = on_point
        self.n_newton = self.n_rejected = 0
        self.last_eval = None
        S.sampled = True

    # scaled <-> physical
    def z_of(self, x, lam) -> np.ndarray:
        return np.append(np.asarray(x, float) / self.sc.xs, lam / self.sc.ls)

    def xl(self, z) -> tuple[np.ndarray, float]:
        return z[:4] * self.sc.xs, float(z[4] * self.sc.ls)

    def RJ(self, z, jl=None):
        """Residual (physical) and Jacobian ``[dR/dX, dR/dL]`` in the scaled variables.

        ``jl`` (scaled lam-column) is reused when given instead of its forward difference.
        """
        x, lam = self.xl(z)
        self.last_eval = z.copy()
        r = self.S.residual(x, lam)
        if not np.all(np.isfinite(r)):
            return None, None
        if jl is None:
            jx, jl_p = self.S.jacobian(x, lam)
            jl = jl_p * self.sc.ls
        else:
            jx = self.S.monodromy(x, lam) - np.eye(4)
        if not (np.all(np.isfinite(jx)) and np.all(np.isfinite(jl))):
            return None, None
        return r, np.column_stack([jx * self.sc.xs[None, :], jl])

    def correct(self, zp, t, zref, s, normal=None, fresh=False):
        """Newton on ``[R(z); n.(z - zref) - s]`` (``n = t`` unless given); (z, iterations, J) or None."""
        n = t if normal is None else normal
        z = zp.copy()
        jl = None
        for it in range(1, self.max_iter + 1):
            r, J = self.RJ(z, jl)
            self.n_newton += 1
            if r is None:
                return None
            try:
                dz = np.linalg.solve(np.vstack([J, n[None, :]]), -np.append(r, n @ (z - zref) - s))
            except np.linalg.LinAlgError:
                return None
            z = z + dz
            if not np.all(np.isfinite(z)):
                return None
            if self._small(dz, z):
                return z, it, J
        return None

    def _small(self, dz, z) -> bool:
        """Newton's stop: the update is below tol relative to the largest scaled component."""
        return bool(np.max(np.abs(dz)) <= self.tol * max(1.0, float(np.max(np.abs(z)))))

    @staticmethod
    def tangent(J, t_prev) -> np.ndarray:
        try:
            t = np.linalg.solve(np.vstack([J, t_prev[None, :]]), np.eye(5)[4])
        except np.linalg.LinAlgError:
            t = np.linalg.svd(J)[2][-1]
        t = t / np.linalg.norm(t)
        return t if t @ t_prev >= 0 else -t

    @staticmethod
    def bp_test(J, t) -> float:
        return float(np.linalg.det(np.vstack([J, t[None, :]])))

    def locate(self, z, t, ds, g0, gfun, gtol=0.0):
        """Zero of ``gfun(z_s, J_s, t_s)`` on the arc ``s`` in ``(0, ds]`` from ``z`` (Illinois secant).

        Returns (z, J, tangent) at the zero, or None when the bracket is lost.
        """
        def ev(s):
            res = self.correct(z + s * t, t, z, s, fresh=True)
            if res is None:
                return None
            zc, _, Jc = res
            tc = self.tangent(Jc, t)
            return gfun(zc, Jc, tc), zc, Jc, tc

        e = ev(ds)
        if e is None or g0 * e[0] > 0:
            return None
        a, fa = 0.0, g0
        b, (fb, zb, Jb, tb) = ds, e
        best = (zb, Jb, tb)
        for _ in range(40):
            c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            if not min(a, b) < c < max(a, b):
                c = 0.5 * (a + b)
            e = ev(c)
            for frac in (0.5, 0.25, 0.75):  # Newton can fail next to the singular point: try inside
                if e is not None:
                    break
                c = a + frac * (b - a)
                e = ev(c)
            if e is None:
                return best
            fc, zc, Jc, tc = e
            best = (zc, Jc, tc)
            if abs(b - a) <= 1e-10 * ds or abs(fc) <= gtol:
                break
            if fc * fb < 0:
                a, fa = b, fb
            else:
                fa *= 0.5
            b, fb = c, fc
        return best

    def _attempt(self, ds, z, t, kappa):
        """One predictor-corrector step: (cos of the tangent's turn, z, iterations, J, tangent) or None."""
        # second-order predictor: the tangent's change over the last step estimates the
        # curvature, so Newton starts O(ds^3) off instead of O(ds^2) (one iteration less)
        zp = z + ds * t
        if kappa is not None:
            zp = zp + 0.5 * ds * ds * kappa
        res = self.correct(zp, t, z, ds)
        if res is None:
            return None
        zc, it, Jc = res
        tc = self.tangent(Jc, t)
        return float(np.clip(tc @ t, -1.0, 1.0)), zc, it, Jc, tc

    def solve_at(self, x, lam):
        co = ContinuationOptions(newton_tol=self.tol, newton_max_iter=self.max_iter)
        return newton(self.S.residual, x, lam, co, jacobian=self.S.jacobian)

    def run(self, z0, t0, J0, *, stop_bps=(), bp_match=None):
        """Follow the branch from the solved point ``z0`` along the unit tangent ``t0``.

        Returns a dict: ``x, lam, info, labels, bps`` (located branch points: x, lam, tangent,
        index), ``status``, ``message``.
        """
        S, sc = self.S, self.sc
        xs_list, lam_list, infos, labels, bps = [], [], [], [], []

        def accept(z, label=None):
            x, lam = self.xl(z)
            d = None
            # (the corrector's last iterate when its update was below 1e-10 of the scales: so the
            # amplitudes of an orbit 1/100 of the largest are still right to ~1e-8)
            dz = None if self.last_eval is None else z - self.last_eval
            if S.sampled and dz is not None and np.max(np.abs(dz[:4])) <= 1e-10 and abs(dz[4]) <= 1e-13 * max(
                    1.0, abs(z[4])):
                # the corrector's last iterate, within Newton's tolerance of z: its description
                xd, ld = self.xl(self.last_eval)
                if S._same(S._desc, xd, ld) or S._same(S._pending, xd, ld):
                    d = S.describe(xd, ld)
            if d is None:
                d = S.describe(x, lam)
            xs_list.append(x.copy())
            lam_list.append(lam)
            infos.append(d)
            if label:
                labels.append((len(lam_list) - 1, label))
            if self.on_point is not None:  # a fresh record: the description is cached by the shooting
                report(self.on_point, lam, {**d, "x": x.copy(), "index": len(lam_list) - 1, "label": label or ""})
            return d

        def finish(status, message):
            return {"x": np.array(xs_list).reshape(-1, 4), "lam": np.array(lam_list), "info": infos,
                    "labels": labels, "bps": bps, "status": status, "message": message}

        def walk():
            z, t, J = z0.copy(), t0 / np.linalg.norm(t0), J0
            d = accept(z)
            D = self.bp_test(J, t)
            ds = min(self.ds, self.ds_max)
            lo, hi = self.lo / sc.ls, self.hi / sc.ls
            cos_max = math.cos(_TURN_MAX)
            start = z.copy()
            kappa, n_labels = None, 0
            for step in range(self.max_steps):
                room = sc.lam_room(z[4] * sc.ls, t[4], self.ds_max)
                if abs(t[4]) * ds > room:
                    ds = max(room / abs(t[4]), self.ds_min)
                ds, got, rejected = halving_step(self._attempt, ds, self.ds_min, cos_max, z, t, kappa)
                self.n_rejected += rejected
                if got is None:
                    return finish("step_too_small", step_too_small(S.vary, self.xl(z)[1], self.ds_min))
                cosang, zc, it, Jc, tc = got
                Dc = self.bp_test(Jc, tc)
                fold = t[4] * tc[4] < 0
                # a sign change of D is a BP even where the tangent's lam-component turns too: a
                # branch that meets another at a symmetry-breaking pitchfork turns there in lam
                if fold and D * Dc >= 0:
                    loc = self.locate(z, t, ds, t[4], lambda zz, JJ, tt: tt[4], 1e-9)
                    if loc is not None and lo <= loc[0][4] <= hi:
                        accept(loc[0], "fold")
                elif D * Dc < 0:
                    gx0 = float(np.linalg.det(J[:, :4]))
                    if gx0 * float(np.linalg.det(Jc[:, :4])) < 0:
                        # a multiplier through +1 as well: locate on det(M - I) (the monodromy is
                        # exact, while D's lam-column is a difference whose error moves D's zero
                        # where two multipliers are near +1)
                        loc = self.locate(z, t, ds, gx0, lambda zz, JJ, tt: float(np.linalg.det(JJ[:, :4])),
                                          1e-8 * abs(gx0))
                    elif fold:
                        # a pitchfork met along its bifurcating branch: det(M - I) keeps its sign
                        # there (the critical multiplier is even in the arclength), the lam-tangent
                        # turns exactly at the branch point
                        loc = self.locate(z, t, ds, t[4], lambda zz, JJ, tt: tt[4], 1e-9)
                    else:
                        loc = self.locate(z, t, ds, D, lambda zz, JJ, tt: self.bp_test(JJ, tt))
                    if loc is not None and lo <= loc[0][4] <= hi:
                        zb, Jb, tb = loc
                        xb, lb = self.xl(zb)
                        accept(zb, "BP")
                        # the tangent at the BP itself is ill-conditioned (the bordered matrix is
                        # singular there): the branch's direction is the mean of its neighbours'
                        tm = t + tc
                        bp = {"x": xb, "lam": lb, "t": tm / np.linalg.norm(tm) * np.append(sc.xs, sc.ls),
                              "index": len(lam_list) - 1}
                        bps.append(bp)
                        if bp_match is not None and any(bp_match(bp, k) for k in stop_bps):
                            return finish("done", f"reached a known branch point at {S.vary} = {lb:.10g}")
                # the end of the range: solve exactly on the boundary
                if not lo <= zc[4] <= hi:
                    Lb = hi if zc[4] > hi else lo
                    w = (Lb - z[4]) / (zc[4] - z[4])
                    xg, _ = self.xl(z + w * (zc - z))
                    xe, ok, _ = self.solve_at(xg, Lb * sc.ls)
                    accept(self.z_of(xe, Lb * sc.ls) if ok else zc)
                    side = "upper" if Lb == hi else "lower"
                    return finish("done", f"reached the {side} end {S.vary} = {Lb * sc.ls:.10g} after "
                                          f"{len(lam_list) - 1} steps")
                kappa = (tc - t) / ds
                if len(labels) != n_labels:  # a located event in between: its arc is not this step's
                    kappa, n_labels = None, len(labels)
                z, t, J, D = zc, tc, Jc, Dc
                d = accept(z)
                ratio = sc.adapt(d)
                if ratio is not None:  # new scales: same point and direction, new coordinates
                    kappa = None
                    z = z * np.append(ratio, 1.0)
                    t = t * np.append(ratio, 1.0)
                    t /= np.linalg.norm(t)
                    J = J / np.append(ratio, 1.0)[None, :]
                    start = start * np.append(ratio, 1.0)
                if step > 8 and np.linalg.norm(z - start) < 0.5 * ds:
                    return finish("done", f"the branch closed on itself after {len(lam_list) - 1} steps (an isola)")
                ang = math.acos(cosang)
                f = _TURN_TARGET / ang if ang > 0 else 2.0
                f = min(max(f, 0.5), 1.6)
                if it >= 5:
                    f = min(f, 0.6)
                ds = min(max(ds * f, self.ds_min), self.ds_max)
            x, lam = self.xl(z)
            return finish("max_steps", f"stopped after max_steps = {self.max_steps} steps at {S.vary} = {lam:.10g}, "
                                       f"short of the range's end")

        try:
            return walk()
        except Stop:  # on_point said stop: the orbits so far, the one just reported the last
            return finish(STOPPED, f"stopped by the caller at {S.vary} = {lam_list[-1]:.10g} after "
                                   f"{len(lam_list)} orbits")


def _crossing_label(mu_a, mu_b) -> str | None:
    """Type of the unit-circle crossing between consecutive multiplier sets, if any."""
    na = int(np.sum(np.abs(mu_a) > 1))
    nb = int(np.sum(np.abs(mu_b) > 1))
    if na == nb:
        return None
    # the crossing multiplier: on the side with more multipliers outside, the outside one
    # nearest the unit circle (a complex pair that collides on the real axis and leaves
    # through -1 within one step is a period doubling, not a torus)
    out = mu_b if nb > na else mu_a
    cand = out[np.abs(out) > 1]
    m = cand[np.argmin(np.abs(cand) - 1)]
    if abs(m.imag) > 1e-6 * max(1.0, abs(m)):
        return "neimark-sacker"
    return "fold" if m.real > 0 else "period-doubling"


def _branch_result(res: dict, T: _Tracker, vary, p0, model, multiple, start, stop) -> OrbitBranch:
    S = T.S
    info = res["info"]
    k = len(info)
    stats = {key: np.array([d.get(key, np.nan) for d in info]) for key in (*STAT_KEYS, "period")}
    mu = np.array([d["multipliers"] for d in info]) if k else np.empty((0, 4), complex)
    stable = np.array([d["stable"] for d in info], dtype=bool)
    labels = list(res["labels"])
    for i in range(k - 1):
        lab = _crossing_label(mu[i], mu[i + 1])
        # +1 crossings are labelled by the test functions (fold: tangent, BP: bordered determinant)
        if lab in ("period-doubling", "neimark-sacker"):
            labels.append((i, lab))  # the last orbit before the crossing
    labels.sort()
    status = res["status"]
    n_steps = max(k - 1, 0)
    raw = Branch(lam=res["lam"], x=res["x"], stable=stable, labels=labels, info=tuple(info), status=status,
                 message=res["message"], n_steps=n_steps, n_rejected=T.n_rejected, n_newton=T.n_newton,
                 n_residual=T.n_newton, n_jacobian=T.n_newton, lam0=start, lam_end=stop,
                 options=ContinuationOptions(ds=T.ds, ds_min=min(T.ds_min, T.ds), ds_max=max(T.ds_max, T.ds),
                                             max_steps=T.max_steps))
    return OrbitBranch(vary=vary, lam=res["lam"], x0=res["x"], period=stats.pop("period"), multipliers=mu,
                       stable=stable, labels=labels, status=status, message=res["message"], n_steps=n_steps,
                       n_newton=T.n_newton, n_integrations=S.n_integrations, n_rhs=S.n_rhs, params=p0,
                       model=model, period_multiple=multiple, continuation=raw, **stats)
