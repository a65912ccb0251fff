"""The numerical pieces of pseudo-arclength continuation: the options, the scaled and counted
problem, the bordered Newton correctors, the tangent and the locators of folds and branch points.

Private to :mod:`pendabsorb.dynamics.continuation` (which documents the algorithm and re-exports
:class:`ContinuationOptions`).  This module imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["ContinuationOptions"]


@dataclass(frozen=True)
class ContinuationOptions:
    """Options of :func:`continuation` (all lengths in the scaled variables, see ``x_scale``).

    Parameters
    ----------
    ds, ds_min, ds_max : float
        Initial, smallest and largest pseudo-arclength step, ``0 < ds_min <= ds <= ds_max``.
    max_steps : int
        Cap on accepted steps (>= 1).
    newton_tol : float
        Convergence tolerance on ``max|R|`` and on the scaled Newton update.
    newton_max_iter : int
        Newton iterations per corrector before the step is halved.
    direction : {+1, -1}
        +1 starts towards ``lam_end``, -1 away from it.
    fd_step : float
        Relative step of the forward differences used when no ``jacobian`` is given.
    lam_scale : float
        ``lam`` is continued as ``lam / lam_scale`` so that it weighs like the scaled ``x``.
    x_scale : tuple of float or None
        Per-component scale of ``x`` (same role as ``lam_scale``); None means 1.
    locate_folds : bool
        Locate each fold by a secant iteration and insert it in the branch.
    fold_tol : float
        Tolerance on the lam-component of the unit tangent at a located fold.
    max_turn : float
        Largest angle (rad) between consecutive tangents before a step is retried smaller.
    corrector : {"newton", "chord"}
        ``chord`` keeps the previous point's Jacobian through the corrector and evaluates one
        Jacobian per accepted point (worth it when a Jacobian costs several residuals).
    detect_branch_points : bool
        Locate simple branch points (sign change of ``det [J_x J_lam; t^T]``) and insert them
        with the label ``"BP"``; their tangents are kept in :attr:`Branch.bp_tangents`.
    bp_tol : float
        Bracket width (scaled arclength) to which a branch point is located.
    """

    ds: float = 0.02
    ds_min: float = 1e-7
    ds_max: float = 0.2
    max_steps: int = 2000
    newton_tol: float = 1e-10
    newton_max_iter: int = 10
    direction: int = +1
    fd_step: float = 1e-7
    lam_scale: float = 1.0
    x_scale: tuple | None = None
    locate_folds: bool = True
    fold_tol: float = 1e-9
    max_turn: float = 0.5
    corrector: str = "newton"
    detect_branch_points: bool = False
    bp_tol: float = 1e-10

    def __post_init__(self):
        for name in ("ds", "ds_min", "ds_max", "newton_tol", "fd_step", "lam_scale", "fold_tol", "max_turn", "bp_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, f"a finite {name} > 0")
        if not (self.ds_min <= self.ds <= self.ds_max):
            raise ParameterError("ds", self.ds, f"ds_min <= ds <= ds_max ({self.ds_min:g} .. {self.ds_max:g})")
        if not (isinstance(self.max_steps, int) and 1 <= self.max_steps <= 10_000_000):
            raise ParameterError("max_steps", self.max_steps, "an integer in [1, 10000000]")
        if not (isinstance(self.newton_max_iter, int) and 1 <= self.newton_max_iter <= 1000):
            raise ParameterError("newton_max_iter", self.newton_max_iter, "an integer in [1, 1000]")
        if self.corrector not in ("newton", "chord"):
            raise ParameterError("corrector", self.corrector, "newton or chord")
        if self.direction not in (1, -1):
            raise ParameterError("direction", self.direction, "+1 or -1")
        if self.x_scale is not None:
            xs = np.asarray(self.x_scale, dtype=float)
            if xs.ndim != 1 or not np.all(np.isfinite(xs)) or not np.all(xs > 0):
                raise ParameterError("x_scale", self.x_scale, "a sequence of finite positive scales")
            object.__setattr__(self, "x_scale", tuple(float(v) for v in xs))


class _Counted:
    """The scaled problem with evaluation counts (the public function reports them)."""

    def __init__(self, residual, jacobian, n, opts: ContinuationOptions):
        self.residual, self.jacobian, self.n, self.opts = residual, jacobian, n, opts
        self.xs = np.ones(n) if opts.x_scale is None else np.asarray(opts.x_scale)
        if len(self.xs) != n:
            raise ParameterError("x_scale", opts.x_scale, f"{n} scales, one per component of x0")
        self.ls = opts.lam_scale
        self.n_res = 0
        self.n_jac = 0

    def unscale(self, z):
        return z[:-1] * self.xs, z[-1] * self.ls

    def R(self, z) -> np.ndarray:
        x, lam = self.unscale(z)
        self.n_res += 1
        r = np.asarray(self.residual(x, lam), dtype=float)
        if r.shape != (self.n,):
            raise ParameterError("residual", r.shape, f"residual(x, lam) of shape ({self.n},)")
        return r

    def J(self, z, r0=None) -> np.ndarray:
        """``[dR/dX, dR/dL]`` (n, n+1) in the scaled variables."""
        x, lam = self.unscale(z)
        self.n_jac += 1
        if self.jacobian is not None:
            jx, jl = self.jacobian(x, lam)
            jx = np.asarray(jx, dtype=float)
            jl = np.asarray(jl, dtype=float).reshape(self.n)
            return np.column_stack([jx * self.xs[None, :], jl * self.ls])
        if r0 is None:
            r0 = self.R(z)
        out = np.empty((self.n, self.n + 1))
        h0 = self.opts.fd_step
        for j in range(self.n + 1):
            h = h0 * max(1.0, abs(z[j]))
            zp = z.copy()
            zp[j] += h
            out[:, j] = (self.R(zp) - r0) / h
        return out


def _tangent(J: np.ndarray, t_prev: np.ndarray) -> np.ndarray:
    """Unit null vector of ``J`` (n, n+1), oriented along ``t_prev``."""
    A = np.vstack([J, t_prev[None, :]])
    rhs = np.zeros(J.shape[1])
    rhs[-1] = 1.0
    try:
        t = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError:
        # the bordered matrix is singular only at branch points: fall back to the SVD null vector
        t = np.linalg.svd(J)[2][-1]
    t /= np.linalg.norm(t)
    return t if t @ t_prev >= 0 else -t


def _correct(P: _Counted, z_pred, t, z_ref, s, opts, J_ref=None):
    """Newton on [R(z); t.(z - z_ref) - s] from ``z_pred``; returns (z, iterations, ok, J).

    With ``opts.corrector == "chord"`` and ``J_ref`` (the Jacobian at ``z_ref``) the iteration
    keeps ``J_ref`` and evaluates only residuals, then one Jacobian at the converged point (for
    the tangent): for shooting, residuals are much cheaper than Jacobians.
    """
    if opts.corrector == "chord" and J_ref is not None:
        return _correct_chord(P, z_pred, t, z_ref, s, opts, J_ref)
    z = z_pred.copy()
    J = None
    for it in range(1, opts.newton_max_iter + 1):
        r = P.R(z)
        if not np.all(np.isfinite(r)):
            return z, it, False, None
        J = P.J(z, r)
        A = np.vstack([J, t[None, :]])
        g = np.append(r, t @ (z - z_ref) - s)
        try:
            dz = np.linalg.solve(A, -g)
        except np.linalg.LinAlgError:
            return z, it, False, None
        z = z + dz
        if np.max(np.abs(dz)) <= opts.newton_tol * max(1.0, np.max(np.abs(z))):
            # quadratic convergence: the residual after this update is O(|dz|^2), and the
            # Jacobian of this iteration gives the tangent to O(|dz|) -- no extra evaluations
            # (each one is a shooting integration for periodic orbits)
            return z, it, True, J
    r = P.R(z)
    ok = bool(np.all(np.isfinite(r)) and np.max(np.abs(r)) <= opts.newton_tol)
    return z, opts.newton_max_iter, ok, (P.J(z, r) if ok else None)


def _correct_chord(P: _Counted, z_pred, t, z_ref, s, opts, J_ref):
    z = z_pred.copy()
    A = np.vstack([J_ref, t[None, :]])
    try:
        lu = np.linalg.inv(A)  # (n+1)^2, tiny: reused for every iteration
    except np.linalg.LinAlgError:
        return z, 1, False, None
    prev = math.inf
    for it in range(1, 3 * opts.newton_max_iter + 1):
        r = P.R(z)
        if not np.all(np.isfinite(r)):
            return z, it, False, None
        g = np.append(r, t @ (z - z_ref) - s)
        dz = -(lu @ g)
        z = z + dz
        if not np.all(np.isfinite(z)):
            return z, it, False, None
        nd = float(np.max(np.abs(dz)))
        # linear convergence at rate rho leaves an error of rho/(1-rho) |dz|: judge that, not |dz|
        rho = nd / prev if prev < math.inf else 0.5
        if rho >= 0.95 and it > 2:
            return z, it, False, None  # not contracting: a smaller step will
        prev = nd
        tol = opts.newton_tol * max(1.0, np.max(np.abs(z)))
        if nd <= tol and nd * rho / (1.0 - min(rho, 0.95)) <= tol:
            J = P.J(z)
            if not np.all(np.isfinite(J)):
                return z, it, False, None
            # report chord iterations as their Newton equivalent for the step control
            return z, max(1, (it + 1) // 3), True, J
    return z, 3 * opts.newton_max_iter, False, None


def _newton_fixed(P: _Counted, X, L, opts):
    """Newton in x at fixed (scaled) lam; returns (X, iterations, ok)."""
    n = P.n
    for it in range(1, opts.newton_max_iter + 1):
        z = np.append(X, L)
        r = P.R(z)
        if not np.all(np.isfinite(r)):
            return X, it, False
        if np.max(np.abs(r)) <= opts.newton_tol and it > 1:
            return X, it, True
        Jx = P.J(z, r)[:, :n]
        dx = np.linalg.lstsq(Jx, -r, rcond=None)[0]
        X = X + dx
        if np.max(np.abs(dx)) <= opts.newton_tol * max(1.0, np.max(np.abs(X))):
            r = P.R(np.append(X, L))
            return X, it, bool(np.all(np.isfinite(r)) and np.max(np.abs(r)) <= max(opts.newton_tol, 1e-12))
    r = P.R(np.append(X, L))
    return X, opts.newton_max_iter, bool(np.all(np.isfinite(r)) and np.max(np.abs(r)) <= opts.newton_tol)


def _locate_fold(P: _Counted, z, t, ds, opts, Jz=None):
    """Point of zero lam-tangent on the arc from ``z`` (arclength 0) to ``ds`` (Illinois secant)."""
    n_newton = 0

    def g(s):
        nonlocal n_newton
        zc, it, ok, Jc = _correct(P, z + s * t, t, z, s, opts, Jz)
        n_newton += it
        if not ok:
            return None, None
        return _tangent(Jc, t)[-1], zc

    a, fa = 0.0, t[-1]
    b = ds
    fb, zb = g(b)
    if fb is None or fa * fb > 0:
        return None, n_newton
    zbest = zb
    for _ in range(60):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        fc, zc = g(c)
        if fc is None:
            return None, n_newton
        zbest = zc
        if abs(fc) <= opts.fold_tol or abs(b - a) <= 1e-14 * ds:
            break
        if fc * fb < 0:
            a, fa = b, fb
        else:
            fa *= 0.5  # Illinois: halve the stale end's value so the bracket shrinks from both sides
        b, fb = c, fc
    return zbest, n_newton


def _bp_test(J: np.ndarray, t: np.ndarray) -> float:
    """det [J_x J_lam; t^T]: changes sign at a simple branch point, keeps it at a fold."""
    return float(np.linalg.det(np.vstack([J, t[None, :]])))


def _locate_bp(P: _Counted, z, t, ds, tau0, opts, Jz=None):
    """Zero of the branch-point test function on the arc from ``z`` (arclength 0) to ``ds``.

    Illinois secant on ``tau(s)``; next to the branch point the corrector's bordered matrix is
    nearly singular (the hyperplane cuts both branches), so a failed corrector there ends the
    iteration with the best bracket end.  Returns (z, tangent, newton iterations).
    """
    n_newton = 0

    def g(s):
        nonlocal n_newton
        zc, it, ok, Jc = _correct(P, z + s * t, t, z, s, opts)
        n_newton += it
        if not ok:
            return None, None, None
        tc = _tangent(Jc, t)
        return _bp_test(Jc, tc), zc, tc

    a, fa, ea = 0.0, tau0, (z, t)
    b = ds
    fb, zb, tb = g(b)
    if fb is None or fa * fb > 0:
        return None, None, n_newton
    eb = (zb, tb)
    for _ in range(80):
        if abs(b - a) <= opts.bp_tol:
            break
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        fc, zc, tc = g(c)
        if fc is None:
            c = 0.5 * (a + b)
            fc, zc, tc = g(c)
        if fc is None:
            if abs(b - a) > 1e-6:
                return None, None, n_newton
            # the bracket is tiny: the zero on the chord between its ends is as good as a corrected point
            w = fa / (fa - fb) if fa != fb else 0.5
            zi = ea[0] + w * (eb[0] - ea[0])
            ti = ea[1] + w * (eb[1] - ea[1])
            return zi, ti / np.linalg.norm(ti), n_newton
        if fc == 0.0:
            return zc, tc, n_newton
        if fc * fb < 0:
            a, fa, ea = b, fb, eb
        else:
            fa *= 0.5
        b, fb, eb = c, fc, (zc, tc)
    zbest, tbest = eb if abs(fb) <= abs(fa) else ea
    return zbest, tbest, n_newton


def halving_step(attempt, ds: float, ds_min: float, cos_min: float, *args):
    """Step control shared by :func:`pendabsorb.dynamics.continuation.continuation` and the orbit
    tracker: try the step ``ds``, halve it after a failed corrector or a turn of the tangent
    sharper than ``acos(cos_min)``; at ``ds_min`` any converged step is taken.

    ``attempt(ds, *args)`` returns ``(cos of the tangent's turn, ...)`` or None (no convergence).
    Returns ``(ds, result, rejected)``; ``result`` is None when the step fell below ``ds_min``.
    """
    rejected = 0
    while True:
        res = attempt(ds, *args)
        if res is not None and (res[0] >= cos_min or ds <= 1.000001 * ds_min):
            return ds, res, rejected
        rejected += 1
        ds *= 0.5
        if ds < ds_min:
            return ds, None, rejected


def step_too_small(name: str, lam: float, ds_min: float) -> str:
    """The message of a branch whose step fell below ``ds_min`` at ``name = lam``."""
    return (f"the step fell below ds_min = {ds_min:.3g} at {name} = {lam:.10g}: Newton failed to converge or the "
            "branch turns too sharply (a branch point, a singular point or a failing integration)")
