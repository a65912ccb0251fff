"""Every branch of a resonance curve: branch points, branch switching and a global search.

The steady states of the modulation equations are followed by the compiled pseudo-arclength
kernel (:func:`arclength.arclength`) in the scaled variables ``z = (x/xs, lam/ls)``,
``x = (Re B1, Im B1, Re B2, Im B2)``.  On top of it:

* **Branch points** (simple bifurcation points that are not folds).  The test function is
  ``tau = det [J_x J_lam; t^T]`` with the unit tangent ``t`` carried with one orientation
  along the branch: at a fold ``J_x`` is singular but the bordered matrix is not, so ``tau``
  keeps its sign; at a simple branch point the bordered matrix is singular and ``tau`` changes
  sign.  A sign change between two points is located by an Illinois secant iteration on ``tau``
  along the arclength (corrector on the hyperplane ``t_k . (z - z_k) = s``) to a bracket of
  1e-10 in scaled arclength -- far inside the continuation's own tolerance.
* **Branch switching.**  At a branch point ``[J_x J_lam]`` has a two-dimensional null space:
  the current tangent and a second vector ``phi`` orthogonal to it (from the SVD).  The new
  branch is started at ``z* +- h phi`` (corrected on the hyperplane ``phi . (z - z*) = +-h``) and
  followed away from the branch point until it leaves the range or comes back to a known branch
  point (the usual end of the symmetry-breaking branch of the 1:1 absorber: it leaves the
  ``a2 = 0`` branch at one pitchfork and rejoins it at the other).  This is the pitchfork case
  of BifurcationKit's switching; for the ``Z2``-symmetric pitchfork ``a2 = 0 -> a2 != 0`` the
  two sides are mirror images (same ``a1, a2``) and one is kept.  Branch points found on a
  switched branch are switched again, to ``depth`` levels.
* **Global search** for branches that are not connected to the seeds (isolas): multistart
  Newton at sampled parameter values; every fixed point not on a traced branch seeds a new one.

This module imports numpy only (and the compiled kernels).
"""

from __future__ import annotations

import math

import numpy as np

from . import numeric as N
from .arclength import arclength

_STATUS = {0: "done", 1: "max_steps", 2: "step_too_small", 3: "start_failed", 4: "done"}
_ZERO5 = np.zeros(5)
_NO_STOPS = np.empty((0, 5))
DS_MAX = 3.0
"""Largest step, in units of ``ds = 1/points`` (the step grows there where Newton converges fast)."""
COS_TURN = math.cos(0.2)
"""Steps that turn the tangent by more than 0.2 rad are retried smaller."""
MAX_BRANCHES = 40
"""Cap on the branches of one curve (a safeguard against runaway switching)."""


def _polyline_distance(P: np.ndarray, q: np.ndarray) -> float:
    """Smallest distance from the point ``q`` to the polyline through the rows of ``P``."""
    if len(P) == 1:
        return float(np.linalg.norm(P[0] - q))
    return _segments_distance(P[:-1], P[1:], q)


def _segments_distance(A: np.ndarray, B: np.ndarray, q: np.ndarray) -> float:
    """Smallest distance from ``q`` to the segments from the rows of ``A`` to those of ``B``."""
    d = B - A
    dd = np.einsum("ij,ij->i", d, d)
    u = np.clip(np.einsum("ij,ij->i", q - A, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return float(np.sqrt(np.min(np.einsum("ij,ij->i", A + u[:, None] * d - q, A + u[:, None] * d - q))))


class Tracer:
    """All branches of dB/dt = 0 along the varied parameter over a tabulated case.

    Parameters
    ----------
    case, tab :
        The derived case and its coefficient table (``table._Table``).
    start, stop : float
        The requested range of the varied parameter.
    points : int
        Sets the continuation step ``ds = 1/points`` (scaled arclength).
    depth : int
        Levels of branch switching (0: branch points are located and labelled, not switched).
    """

    def __init__(self, case, tab, start, stop, points, depth):
        self.case, self.tab = case, tab
        self.amp, self.mono = case.MOD_AMP, case.MOD_MONO
        self.start, self.stop = start, stop
        self.lo, self.hi = min(start, stop), max(start, stop)
        self.ls = self.hi - self.lo
        self.ds = 1.0 / points
        self.max_steps = 8 * points
        self.depth = depth
        self.raw = []  # branches: dict(lam, x, fold, tau, status, xs, parent, origin, depth, bps)
        self.bps = []  # branch points: dict(x, lam, t, xs, branch, children)
        self.n_steps = 0
        self.x_scale = 1.0  # amplitude unit of the scaled arclength (at least the seed's)
        self._r = np.empty(4)
        self._rl = np.empty(4)
        self._J = np.empty((4, 4))

    # ---- the scaled problem (Python side: branch points only) --------------------------------------
    def _resjac(self, z, xs):
        x = np.ascontiguousarray(z[:4] * xs)
        modc, la, dm, dl = self.tab.coef(z[4] * self.ls)
        N.mod_rhs(x, modc, self.amp, self.mono, la, self._r)
        N.mod_jac(x, modc, self.amp, self.mono, la, self._J)
        N.mod_rhs(x, dm, self.amp, self.mono, dl, self._rl)  # the equations are linear in the coefficients
        return self._r.copy(), np.column_stack([self._J * xs, self._rl * self.ls])

    def _correct(self, zp, n, zref, s, xs, its=20):
        """Newton on [R(z); n.(z - zref) - s] from zp; returns (z, J, ok).

        Next to a branch point the bordered matrix is nearly singular (the hyperplane cuts both
        branches there) and Newton slows down: an update below 1e-9 is then accepted too.
        """
        z = zp.copy()
        step = math.inf
        for _ in range(its):
            r, J = self._resjac(z, xs)
            A = np.vstack([J, n[None, :]])
            try:
                dz = np.linalg.solve(A, -np.append(r, n @ (z - zref) - s))
            except np.linalg.LinAlgError:
                return z, J, False
            z = z + dz
            if not np.all(np.isfinite(z)):
                return z, J, False
            step = float(np.max(np.abs(dz)))
            if step < 1e-12:
                break
        r, J = self._resjac(z, xs)
        return z, J, step < 1e-9

    # ---- continuation runs -----------------------------------------------------------------------
    def _run(self, x0, lam0, lam_end, t0, xs, stops):
        tab, ds = self.tab, self.ds
        m = self.max_steps + 3
        ox, ol = np.empty((m, 4)), np.empty(m)
        of, ot = np.zeros(m, dtype=np.bool_), np.empty(m)
        n, st = arclength(np.ascontiguousarray(x0, dtype=float), float(lam0), float(lam_end), t0, self.lo, self.hi,
                            tab.modc, tab.lam, tab.lo, tab.h, self.amp, self.mono, xs, self.ls, ds, DS_MAX * ds,
                            1e-6 * ds, self.max_steps, COS_TURN, stops, 1.5 * DS_MAX * ds, ox, ol, of, ot)
        self.n_steps += n
        return ol[:n].copy(), ox[:n].copy(), of[:n].copy(), ot[:n].copy(), int(st)

    def _stops(self):
        if not self.bps:
            return _NO_STOPS
        return np.array([np.append(b["x"], b["lam"]) for b in self.bps])

    def on_traced(self, x, lam, tol) -> bool:
        """Is the fixed point (x, lam) within ``tol`` of a traced branch in (lam/ls, a1, a2)?"""
        q = np.array([lam / self.ls, 2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3])])
        for b in self.raw:
            P = b.get("P")
            if P is None:
                P = b["P"] = np.column_stack([b["lam"] / self.ls, 2 * np.hypot(b["x"][:, 0], b["x"][:, 1]),
                                              2 * np.hypot(b["x"][:, 2], b["x"][:, 3])])
            if len(P) < 2:
                continue
            # only segments whose lam-extent comes within tol of q can be that close
            a, c = P[:-1, 0], P[1:, 0]
            k = np.flatnonzero((np.minimum(a, c) - tol <= q[0]) & (q[0] <= np.maximum(a, c) + tol))
            if len(k) and _segments_distance(P[k], P[k + 1], q) < tol:
                return True
        return False

    def seed(self, x, lam_s, origin):
        """Follow the branch through the fixed point x at lam_s to both ends of the range."""
        if len(self.raw) >= MAX_BRANCHES:
            return
        xs = max(self.x_scale, float(np.max(np.abs(x))))  # large responses: arclength in units of the largest
        parts = []
        for end in (self.stop, self.start):
            parts.append(None if end == lam_s else self._run(x, lam_s, end, _ZERO5, xs, _NO_STOPS))
        fw, bw = parts
        pieces = []
        if bw is not None and len(bw[0]):
            # the backward run's tangent points the other way: its tau has the opposite sign
            pieces.append((bw[0][::-1], bw[1][::-1], bw[2][::-1], -bw[3][::-1]))
        if fw is not None and len(fw[0]):
            sl = slice(1, None) if pieces else slice(None)
            pieces.append((fw[0][sl], fw[1][sl], fw[2][sl], fw[3][sl]))
        if not pieces:
            return
        sts = [_STATUS[p[4]] for p in (fw, bw) if p is not None]
        status = "done" if all(v == "done" for v in sts) else "/".join(sts)
        self._add(np.concatenate([p[0] for p in pieces]), np.vstack([p[1] for p in pieces]),
                  np.concatenate([p[2] for p in pieces]), np.concatenate([p[3] for p in pieces]), status, xs, -1,
                  origin, 0, "reached both ends" if status == "done" else f"stopped: {status}")

    def _add(self, lam, x, fold, tau, status, xs, parent, origin, depth, message, ends=(False, False)):
        if len(lam) < 2:
            return
        b = dict(lam=lam, x=x, fold=fold, tau=tau, status=status, xs=xs, parent=parent, origin=origin, depth=depth,
                 bps=[], message=message, ends=ends)
        self.raw.append(b)
        i = len(self.raw) - 1
        new = self._detect(i)
        if depth < self.depth:
            for k in new:
                self._switch(k)

    # ---- branch points ---------------------------------------------------------------------------
    def _detect(self, i):
        """Locate the sign changes of tau on branch i; returns the indices of new branch points."""
        b = self.raw[i]
        tau = b["tau"]
        new = []
        for k in np.nonzero(tau[:-1] * tau[1:] < 0)[0]:
            loc = self._locate(b, int(k))
            if loc is None:
                continue
            z, t = loc
            x, lam = z[:4] * b["xs"], z[4] * self.ls
            if not (self.lo <= lam <= self.hi):
                continue
            known = self._known_bp(x, lam)
            if known is None:
                self.bps.append(dict(x=x, lam=lam, z=z, t=t, xs=b["xs"], branch=i, children=[]))
                known = len(self.bps) - 1
                new.append(known)
            b["bps"].append((int(k), known, x, lam))
        return new

    def _known_bp(self, x, lam):
        a = (2 * math.hypot(x[0], x[1]), 2 * math.hypot(x[2], x[3]))
        for j, p in enumerate(self.bps):
            ap = (2 * math.hypot(p["x"][0], p["x"][1]), 2 * math.hypot(p["x"][2], p["x"][3]))
            if abs(p["lam"] - lam) <= 1e-6 * self.ls and max(abs(a[0] - ap[0]), abs(a[1] - ap[1])) <= 1e-5 * max(
                    1.0, a[0] + a[1]):
                return j
        return None

    def _locate(self, b, k):
        """Branch point between points k and k+1 of branch b: Illinois secant on tau along the arc."""
        xs = b["xs"]
        zk = np.append(b["x"][k] / xs, b["lam"][k] / self.ls)
        zk1 = np.append(b["x"][k + 1] / xs, b["lam"][k + 1] / self.ls)
        _, Jk = self._resjac(zk, xs)
        tk = np.linalg.svd(Jk)[2][-1]
        if tk @ (zk1 - zk) < 0:
            tk = -tk
        D = float(tk @ (zk1 - zk))
        e5 = np.zeros(5)
        e5[-1] = 1.0

        def g(s):
            z, J, ok = self._correct(zk + s * tk, tk, zk, s, xs)
            if not ok:
                return None, None, None
            A = np.vstack([J, tk[None, :]])
            try:
                t = np.linalg.solve(A, e5)
            except np.linalg.LinAlgError:
                return 0.0, z, tk
            t /= np.linalg.norm(t)
            return float(np.linalg.det(np.vstack([J, t[None, :]]))), z, t

        a, fa = 0.0, float(np.linalg.det(np.vstack([Jk, tk[None, :]])))
        za = (zk, tk)
        bb = D
        fb, zb, tb = g(bb)
        if fb is None or fa * fb > 0:
            return None
        zb = (zb, tb)
        for _ in range(80):
            if abs(bb - a) <= 1e-10:
                break
            c = bb - fb * (bb - a) / (fb - fa) if fb != fa else 0.5 * (a + bb)
            if not (min(a, bb) < c < max(a, bb)):
                c = 0.5 * (a + bb)
            fc, zc, tc = g(c)
            if fc is None:  # right next to the branch point the corrector may fail: try the midpoint
                c = 0.5 * (a + bb)
                fc, zc, tc = g(c)
            if fc is None:
                if abs(bb - a) > 1e-6:
                    return None
                # the bracket is tiny: the zero on the chord between its ends
                w = fa / (fa - fb) if fa != fb else 0.5
                ti = za[1] + w * (zb[1] - za[1])
                return za[0] + w * (zb[0] - za[0]), ti / np.linalg.norm(ti)
            if fc == 0.0:
                return zc, tc
            if fc * fb < 0:
                a, fa, za = bb, fb, zb
            else:
                fa *= 0.5  # Illinois: the stale end's value halved, so the bracket shrinks from both sides
            bb, fb, zb = c, fc, (zc, tc)
        return zb if abs(fb) <= abs(fa) else za

    def _adir(self, x0, lam0, x, lam):
        """Unit direction from (x0, lam0) to (x, lam) in (lam/ls, a1, a2): mirror images coincide there."""
        d = np.array([(lam - lam0) / self.ls, 2 * (math.hypot(x[0], x[1]) - math.hypot(x0[0], x0[1])),
                      2 * (math.hypot(x[2], x[3]) - math.hypot(x0[2], x0[3]))])
        n = np.linalg.norm(d)
        return d / n if n > 0 else d

    def _switch(self, j):
        """Start and follow the branches bifurcating at branch point j."""
        p = self.bps[j]
        z0, t0, xs = p["z"], p["t"], p["xs"]
        _, J = self._resjac(z0, xs)
        V = np.linalg.svd(J)[2]
        cands = [v - (v @ t0) * t0 for v in V[-2:]]
        phi = max(cands, key=np.linalg.norm)
        phi /= np.linalg.norm(phi)
        h = 2.0 * self.ds
        parent = self.raw[p["branch"]]
        Pp = np.column_stack([parent["x"] / xs, parent["lam"] / self.ls])
        e5 = np.zeros(5)
        e5[-1] = 1.0
        for sgn in (1.0, -1.0):
            if len(self.raw) >= MAX_BRANCHES:
                return
            n = sgn * phi
            z, Jz, ok = self._correct(z0 + h * n, n, z0, h, xs)
            if not ok or _polyline_distance(Pp, z) < 0.25 * h:
                continue  # Newton fell back onto the parent branch
            x, lam = z[:4] * xs, z[4] * self.ls
            if not (self.lo <= lam <= self.hi):
                continue
            # the other side of a symmetric pitchfork is a mirror image: same (lam, a1, a2)
            if self.on_traced(x, lam, 0.05 * h):
                continue
            # a branch that already arrived here from another branch point (or its mirror image)
            e = self._adir(p["x"], p["lam"], x, lam)
            if any(float(e @ d) > 0.9 for d in p.setdefault("arrivals", [])):
                continue
            try:
                t = np.linalg.solve(np.vstack([Jz, n[None, :]]), e5)
            except np.linalg.LinAlgError:
                continue
            t /= np.linalg.norm(t)
            lam_r, x_r, f_r, tau_r, st = self._run(x, lam, self.stop, np.ascontiguousarray(t), xs, self._stops())
            if len(lam_r) < 2:
                continue
            status = _STATUS[st]
            if st == 4:
                msg = f"from a branch point to a branch point ({len(lam_r) + 1} points)"
                for q in self.bps:  # the joined branch point: its stop row was copied exactly
                    if q["lam"] == lam_r[-1] and np.array_equal(q["x"], x_r[-1]):
                        q.setdefault("arrivals", []).append(self._adir(q["x"], q["lam"], x_r[-2], lam_r[-2]))
            elif st == 0:
                msg = "from a branch point to the end of the range"
            else:
                msg = f"from a branch point; stopped: {status}"
            p["children"].append(len(self.raw))
            self._add(np.concatenate([[p["lam"]], lam_r]), np.vstack([p["x"][None, :], x_r]),
                      np.concatenate([[False], f_r]), np.concatenate([[0.0], tau_r]), status, xs, p["branch"],
                      "switch", self.raw[p["branch"]]["depth"] + 1, msg, ends=(True, st == 4))
