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

This module imports numpy (and, lazily, the perturbation engine for comparisons) only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..errors import ParameterError
from ..integrate import integrate_raw
from ..model import equations as models
from ..model.parameters import SCALED_TWIN, Parameters, _check_model
from .choices import VARY
from .continuation import Branch, ContinuationOptions, newton

__all__ = [
    "VARY", "params_with", "OrbitOptions", "PeriodicOrbit", "OrbitBranch", "forcing_period", "linear_response",
    "periodic_orbit", "follow_orbits", "follow_period_doubled", "floquet_multipliers", "orbit_stats",
    "resonance_rows", "compare_with_mst", "compare_resonance", "format_multipliers", "locate_period_doubling",
    "OrbitCurve", "resonance_orbits", "thin_indices",
]


_I4 = np.eye(4).ravel()


@dataclass(frozen=True)
class OrbitOptions:
    """Options of shooting and of the orbit statistics.

    Parameters
    ----------
    rtol, atol : float
        Tolerances of the integrations (state and variational equations together).
    newton_tol : float
        Newton tolerance on ``max|P(x0) - x0|`` (rad, rad/s, m, m/s).
    newton_max_iter : int
        Newton iterations of a single shooting solve.
    samples : int
        Samples per orbit period for amplitudes and harmonics (a power of two is fastest).
    rational_tol : float
        Relative tolerance of the commensurability test of ``Omega/Omega1``.
    max_denominator : int
        Largest ``q`` of ``Omega/Omega1 = p/q`` treated as commensurate.
    unit_tol : float
        ``max|mu| <= 1 + unit_tol`` counts as stable (neutral orbits of undamped runs included).
    settle_periods : int
        Periods integrated from the initial state when a first Newton solve fails.
    state_tol_factor : float
        Tolerances of state-only integrations (chord residuals, parameter differences) are
        ``rtol, atol`` times this factor (the variational ones are not).
    """

    rtol: float = 1e-11
    atol: float = 1e-13
    newton_tol: float = 1e-10
    newton_max_iter: int = 25
    samples: int = 128
    rational_tol: float = 1e-9
    max_denominator: int = 12
    unit_tol: float = 1e-6
    settle_periods: int = 200
    state_tol_factor: float = 0.01

    def __post_init__(self):
        for name in ("rtol", "atol", "newton_tol", "rational_tol", "unit_tol", "state_tol_factor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, f"a finite {name} > 0")
        for name, lo, hi in (("newton_max_iter", 1, 1000), ("samples", 8, 65536), ("max_denominator", 1, 1000),
                             ("settle_periods", 0, 10_000_000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not (lo <= v <= hi):
                raise ParameterError(name, v, f"an integer in [{lo}, {hi}]")


_HATS = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat")


def params_with(params: Parameters, vary: str, value: float, other: dict | None = None) -> Parameters:
    """``params`` with ``vary = value`` (and the ``other`` name: value pairs).

    ``eps`` is varied as the scaled entry does (physics.md section 4): the hatted damping,
    forcing and pivot values are held, so every small effect moves with ``eps`` (the
    perturbation engine's convention too); every other name is a physical value.
    """
    vals = dict(other or {})
    vals[vary] = value
    if "eps" in vals:
        sc = params.scaled
        for h in _HATS:
            if SCALED_TWIN[h][0] not in vals:  # a physical value named explicitly wins
                vals[h] = getattr(sc, h)
    return params.with_values(**vals)


# ---- periods --------------------------------------------------------------------------------
def _active(params: Parameters, vary: str | None = None) -> tuple[bool, bool]:
    torque = params.Omega1 > 0 and (params.F > 0 or vary == "F")
    pivot = params.Omega > 0 and (params.a > 0 or params.b > 0 or vary in ("a", "b"))
    return torque, pivot


def forcing_period(params: Parameters, *, vary: str | None = None, options: OrbitOptions | None = None) -> float:
    """The period T (s) of the forcing: ``2 pi/Omega1``, ``2 pi/Omega`` or their common period.

    With both forcings active and ``Omega/Omega1 = p/q`` (lowest terms, ``q <= max_denominator``,
    relative tolerance ``rational_tol``), ``T = 2 pi q/Omega1 = 2 pi p/Omega``.

    Raises
    ------
    ParameterError
        Without any forcing (no periodic orbit to shoot for: the free motion has no fixed
        period), for incommensurate frequencies (the response is quasi-periodic: only sweeps
        apply), or when ``vary`` is a frequency while both forcings are active (their ratio
        would change along the branch).
    """
    opts = options or OrbitOptions()
    torque, pivot = _active(params, vary)
    if not torque and not pivot:
        raise ParameterError("F", params.F, "a forcing: F > 0 with Omega1 > 0, or a, b > 0 with Omega > 0",
                             "a periodic orbit is a response to periodic forcing; the unforced motion has no "
                             "fixed period")
    if torque and not pivot:
        return 2 * math.pi / params.Omega1
    if pivot and not torque:
        return 2 * math.pi / params.Omega
    if vary in ("Omega", "Omega1"):
        raise ParameterError("vary", vary, "F, a, b or eps while both the torque and the pivot drive the system",
                             "varying one frequency makes Omega/Omega1 irrational almost everywhere: the response "
                             "is quasi-periodic and only sweeps apply")
    r = params.Omega / params.Omega1
    fr = Fraction(r).limit_denominator(opts.max_denominator)
    if fr.numerator == 0 or abs(fr.numerator / fr.denominator - r) > opts.rational_tol * r:
        raise ParameterError("Omega", params.Omega,
                             f"Omega/Omega1 = p/q with q <= {opts.max_denominator} (relative tolerance "
                             f"{opts.rational_tol:g}); here Omega/Omega1 = {r:.12g}",
                             "the forcing frequencies are incommensurate, so the response is quasi-periodic: "
                             "there is no periodic orbit to shoot for, only sweeps (method 'sweep') apply")
    return 2 * math.pi * fr.denominator / params.Omega1


# ---- the linear model's exact frequency response ------------------------------------------------
def linear_response(params: Parameters) -> dict:
    """Exact steady response of the ``linear`` model (closed form, superposed per forcing).

    The ``linear`` model is ``I0 phi'' + c1 phi' + k phi = f cos(Omega1 t) + Omega^2 G0 b sin(Omega t)``
    and ``v'' + c2 v' + w2^2 v = Omega^2 a cos(Omega t)`` (``v = u - u_s``, ``G0 = 1/ellc + beta u_s``,
    ``k = g G0``, ``I0 = M/(m+M) + beta (ell+ell0+u_s)^2``, ``w2^2 = omega2_lin^2``): for each forcing
    ``Re(Fc e^{i w t})`` the complex amplitudes solve the 2x2 system
    ``(K - w^2 Mm + i w C) Q = Fc`` with ``Mm = diag(I0, 1)``, ``C = diag(c1, c2)``, ``K = diag(k, w2^2)``.

    Returns
    -------
    dict
        ``{"terms": [(w, Q_phi, Q_v), ...], "x0": state at t = 0 (u includes u_s),
        "phi_amp", "u_amp"}`` (amplitudes are exact half peak-to-peak values when one
        frequency is present, else the sum of the moduli, an upper bound).
    """
    r = params.reduced
    us = r.u_s["linear"]
    G0 = 1.0 / r.ellc + r.beta * us
    Mm = np.diag([r.inertia0["linear"], 1.0])
    C = np.diag([r.c1, r.c2])
    K = np.diag([params.g * G0, r.omega2_lin["linear"] ** 2])
    forcings = []
    if params.F > 0 and params.Omega1 > 0:
        forcings.append((params.Omega1, np.array([r.f, 0.0], dtype=complex)))
    if params.Omega > 0 and (params.a > 0 or params.b > 0):
        W2 = params.Omega**2
        # sin(W t) = Re(-i e^{iWt})
        forcings.append((params.Omega, np.array([-1j * W2 * G0 * params.b, W2 * params.a], dtype=complex)))
    terms, x0 = [], np.array([0.0, 0.0, us, 0.0])
    for w, Fc in forcings:
        Q = np.linalg.solve(K - w * w * Mm + 1j * w * C, Fc)
        terms.append((w, complex(Q[0]), complex(Q[1])))
        x0 += np.array([Q[0].real, (1j * w * Q[0]).real, Q[1].real, (1j * w * Q[1]).real])
    return {"terms": terms, "x0": x0, "phi_amp": sum(abs(q[1]) for q in terms),
            "u_amp": sum(abs(q[2]) for q in terms)}


# ---- Fourier statistics of one period ---------------------------------------------------------
def _extrema(c: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Max and min of the trigonometric interpolant with rfft coefficients ``c`` of samples ``y``.

    Sampled extrema are off by O((pi/N)^2) relative; Newton on the interpolant's derivative
    from the best samples makes half peak-to-peak spectrally accurate (quadratic convergence
    from within half a sample: three or four iterations).
    """
    N = len(y)
    ik = 2j * np.pi * np.arange(len(c))
    ck = 2.0 * c
    ck[0] = c[0]
    if N % 2 == 0:
        ck[-1] = c[-1]
    out = []
    for j0 in (int(np.argmax(y)), int(np.argmin(y))):
        tau = j0 / N  # fraction of the period
        for _ in range(6):
            v1 = ck * ik * np.exp(ik * tau)
            d1 = v1.sum().real
            d2 = (v1 * ik).sum().real
            if d2 == 0:
                break
            step = -d1 / d2
            if abs(step) > 1.0 / N:  # stay in the sample's neighbourhood
                break
            tau += step
            if abs(step) < 1e-13:
                break
        out.append(float((ck * np.exp(ik * tau)).sum().real))
    return out[0], out[1]


def orbit_stats(Y: np.ndarray, period: float, params: Parameters, model: str) -> dict:
    """Amplitude (half peak-to-peak), RMS of the fluctuation, mean and harmonics of one period.

    Parameters
    ----------
    Y : ndarray (N, >= 4)
        ``N`` uniform samples of ``[phi, dphi, u, du]`` over one period, end point excluded.
    period : float
        The orbit's period (s).

    Returns
    -------
    dict
        ``phi_amp, u_amp`` (rad, m), ``phi_rms, u_rms`` (RMS of ``x - mean``), ``phi_mean,
        u_mean``, and ``a1, a2``: the amplitudes of the phi harmonic nearest omega1 and of the u
        harmonic nearest omega2 (linear frequencies of ``model``), divided by eps (the scaled
        amplitudes of the multiple-scales solution, physics.md section 4).
    """
    N = Y.shape[0]
    wb = 2 * math.pi / period
    w1, w2 = params.omega_linear(model)
    out = {}
    for name, col, wj, key in (("phi", 0, w1, "a1"), ("u", 2, w2, "a2")):
        y = Y[:, col]
        c = np.fft.rfft(y) / N
        ymax, ymin = _extrema(c, y)
        mean = float(c[0].real)
        out[f"{name}_amp"] = 0.5 * (ymax - ymin)
        out[f"{name}_rms"] = float(np.sqrt(np.mean((y - mean) ** 2)))
        out[f"{name}_mean"] = mean
        kh = min(max(1, int(round(wj / wb))), len(c) - 1)
        out[key] = float(2 * abs(c[kh])) / params.eps
    return out


def floquet_multipliers(monodromy: np.ndarray) -> np.ndarray:
    """Eigenvalues of the monodromy matrix, sorted by decreasing modulus."""
    mu = np.linalg.eigvals(monodromy)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def format_multipliers(mu) -> str:
    """``"re+imj;..."`` with 10 significant digits (the ``multipliers`` column)."""
    return ";".join(f"{complex(m).real:.10g}{complex(m).imag:+.10g}j" for m in mu)


# ---- shooting problem ------------------------------------------------------------------------
class _Shooting:
    """``R(x0, lam) = x(T(lam); x0, lam) - x0`` of ``model`` with cached monodromy."""

    _FAST = {"Omega1": models.P_OMEGA1, "Omega": models.P_OMEGA, "a": models.P_A, "b": models.P_B}

    def __init__(self, params: Parameters, model: str, vary: str | None, multiple: int, opts: OrbitOptions):
        self.params, self.model, self.vary, self.multiple, self.opts = params, model, vary, multiple, opts
        self.mid = models.model_id(model)
        self.pk0 = models.pack(params, model)
        self._lam_cache: dict = {}
        self._last = self._end = self._desc = None
        self.cheap = False  # residuals without the variational equations (chord corrector)
        self.sampled = False  # residuals with the samples of the description (the tracker's)
        self._pending = None  # (x, lam, (samples, T)) of the last sampled residual
        self.n_integrations = 0
        self.n_rhs = 0
        self.n_failed = 0
        self.lam_base = getattr(params, vary) if vary else None

    def params_at(self, lam) -> Parameters:
        if self.vary is None or lam == self.lam_base:
            return self.params
        return params_with(self.params, self.vary, float(lam))

    def setup(self, lam):
        """(packed parameters, period) at ``lam``; frequencies and amplitudes patch the vector."""
        if self.vary is None:
            key = None
        else:
            key = float(lam)
        hit = self._lam_cache.get(key)
        if hit is not None:
            return hit
        if self.vary is None:
            pk, P = self.pk0, self.params
        elif self.vary in self._FAST:
            pk = self.pk0.copy()
            pk[self._FAST[self.vary]] = lam
            P = None
        elif self.vary == "F":
            pk = self.pk0.copy()
            pk[models.P_F] = lam / (self.params.ell**2 * (self.params.m + self.params.M))
            P = None
        else:  # eps moves every scaled small quantity: rebuild
            P = self.params_at(lam)
            pk = models.pack(P, self.model)
        if P is None:
            # the period only depends on the frequencies and which forcings are on
            W1 = pk[models.P_OMEGA1]
            W = pk[models.P_OMEGA]
            T = self._period(W, W1)
        else:
            T = forcing_period(P, vary=self.vary, options=self.opts)
        out = (pk, T * self.multiple)
        if len(self._lam_cache) > 64:
            self._lam_cache.clear()
        self._lam_cache[key] = out
        return out

    def _period(self, W, W1):
        # one active forcing when a frequency varies (forcing_period refused the other case);
        # F, a, b leave the period alone
        if self.vary in ("Omega", "Omega1"):
            torque, _ = _active(self.params, self.vary)
            return 2 * math.pi / (W1 if torque else W)
        return forcing_period(self.params, vary=self.vary, options=self.opts)

    def flow(self, x, lam, variational: bool, samples: int = 0, tight: bool = True):
        try:
            pk, T = self.setup(lam)
        except ParameterError:  # a predictor step left the parameter's domain (eps <= 0, ...)
            self.n_failed += 1
            return None, math.nan
        if not (math.isfinite(T) and T > 0) or not np.all(np.isfinite(x)):
            self.n_failed += 1  # e.g. a frequency stepped through zero: reject the step
            return None, T
        if samples:
            te = np.linspace(0.0, T, samples + 1)
        else:
            te = np.array([0.0, T])
        rtol, atol = self.opts.rtol, self.opts.atol
        if variational:
            y0 = np.concatenate([x, _I4])
            mid = models.VARIATIONAL + self.mid
        else:
            y0 = np.asarray(x, dtype=float)
            mid = self.mid
            # the state alone takes larger steps than with the variational equations in the
            # error norm; its error e becomes an orbit error (M - I)^-1 e, large for light
            # damping (|mu| near 1): integrate it tighter
            if tight:
                rtol, atol = max(rtol * self.opts.state_tol_factor, 1e-14), atol * self.opts.state_tol_factor
        Y, n_out, status, _ns, _na, _nr, n_rhs = integrate_raw(mid, y0, pk, te, rtol, atol)
        self.n_integrations += 1
        self.n_rhs += n_rhs
        if status != 0 or n_out != len(te):
            self.n_failed += 1
            return None, T
        return Y, T

    @staticmethod
    def _same(cache, x, lam) -> bool:
        return cache is not None and cache[1] == lam and np.array_equal(cache[0], x)

    def residual(self, x, lam):
        """``x(T) - x``; with ``cheap`` the state alone is integrated (no monodromy)."""
        x = np.asarray(x, dtype=float)
        if self.cheap:
            Y, _ = self.flow(x, lam, False)
            if Y is None:
                return np.full(4, np.nan)
            self._end = (x.copy(), lam, Y[-1].copy())
            return Y[-1] - x
        if self.sampled:  # keep the samples: the tracker describes its last iterate without integrating again
            Y, T = self.flow(x, lam, True, samples=self.opts.samples)
            if Y is None:
                return np.full(4, np.nan)
            self._last = (x.copy(), lam, Y[-1, 4:].reshape(4, 4).copy())
            self._end = (x.copy(), lam, Y[-1, :4].copy())
            self._pending = (x.copy(), lam, (Y, T))
            return Y[-1, :4] - x
        Y, _ = self.flow(x, lam, True)
        if Y is None:
            return np.full(4, np.nan)
        self._last = (x.copy(), lam, Y[-1, 4:].reshape(4, 4).copy())
        self._end = (x.copy(), lam, Y[-1, :4].copy())
        return Y[-1, :4] - x

    def _full(self, x, lam):
        """Variational integration with samples: monodromy, end state and the description."""
        x = np.asarray(x, dtype=float)
        N = self.opts.samples
        if self._same(self._pending, x, lam):
            Y, T = self._pending[2]
        else:
            Y, T = self.flow(x, lam, True, samples=N)
        if Y is None:
            d = {"stable": False, "multipliers": np.full(4, np.nan + 0j), "period": T,
                 "monodromy": np.full((4, 4), np.nan)}
            self._desc = (x.copy(), lam, d)
            return d
        Mo = Y[-1, 4:].reshape(4, 4).copy()
        mu = floquet_multipliers(Mo)
        # the linear frequencies and eps (all orbit_stats reads) move only with eps
        st = orbit_stats(Y[:N, :4], T, self.params_at(lam) if self.vary == "eps" else self.params, self.model)
        st.update(stable=bool(np.max(np.abs(mu)) <= 1 + self.opts.unit_tol), multipliers=mu, period=T,
                  monodromy=Mo)
        self._last = (x.copy(), lam, Mo)
        self._end = (x.copy(), lam, Y[-1, :4].copy())
        self._desc = (x.copy(), lam, st)
        return st

    def monodromy(self, x, lam):
        x = np.asarray(x, dtype=float)
        if self._same(self._last, x, lam):
            return self._last[2]
        return self._full(x, lam)["monodromy"]

    def jacobian(self, x, lam):
        x = np.asarray(x, dtype=float)
        Jx = self.monodromy(x, lam) - np.eye(4)
        if self.vary is None:
            return Jx, np.zeros(4)
        # forward difference against the end state just computed (cached): one integration;
        # its O(h) error only slows the corrector's last digits, not the answer
        h = 1e-7 * max(1.0, abs(lam))
        if self._same(self._end, x, lam):
            base = self._end[2]
        else:
            Y0, _ = self.flow(x, lam, False)
            if Y0 is None:
                return Jx, np.full(4, np.nan)
            base = Y0[-1]
        # at the base's own tolerance: the base (a variational run) sets the difference's error,
        # and a tighter perturbed run costs ~1.8x the steps for nothing
        Yp, _ = self.flow(x, lam + h, False, tight=not self._same(self._end, x, lam))
        if Yp is None:
            return Jx, np.full(4, np.nan)
        return Jx, (Yp[-1] - base) / h

    def describe(self, x, lam) -> dict:
        """Multipliers, stability and statistics of the orbit through ``x`` at ``lam`` (cached)."""
        x = np.asarray(x, dtype=float)
        if self._same(self._desc, x, lam):
            return self._desc[2]
        return self._full(x, lam)


# ---- results ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodicOrbit:
    """One periodic orbit of the full equations.

    Attributes
    ----------
    x0 : ndarray (4,)
        State ``[phi, dphi, u, du]`` at ``t = 0`` (forcing phase 0).
    period : float
        Period (s): the forcing period times ``period_multiple``.
    multipliers : ndarray (4,) complex
        Floquet multipliers, by decreasing modulus.
    stable : bool
    monodromy : ndarray (4, 4)
    stats : dict
        :func:`orbit_stats` (``phi_amp, u_amp, phi_rms, u_rms, phi_mean, u_mean, a1, a2``).
    status, message : str
        ``"converged"`` or ``"failed"``.
    n_newton, n_integrations, n_rhs : int
    params : Parameters
    model : str
    period_multiple : int
    """

    x0: np.ndarray
    period: float
    multipliers: np.ndarray
    stable: bool
    monodromy: np.ndarray
    stats: dict
    status: str
    message: str
    n_newton: int
    n_integrations: int
    n_rhs: int
    params: Parameters
    model: str
    period_multiple: int = 1

    @property
    def success(self) -> bool:
        return self.status == "converged"


@dataclass(frozen=True)
class OrbitBranch:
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
        Orbit statistics (:func:`orbit_stats`).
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
    phi_amp: np.ndarray
    u_amp: np.ndarray
    phi_rms: np.ndarray
    u_rms: np.ndarray
    phi_mean: np.ndarray
    u_mean: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    labels: list
    status: str
    message: str
    n_steps: int
    n_newton: int
    n_integrations: int
    n_rhs: int
    params: Parameters
    model: str
    period_multiple: int
    continuation: Branch = field(repr=False)

    @property
    def success(self) -> bool:
        return self.status == "done"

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
        cancelled = []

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
            if self.on_point is not None and self.on_point(lam, d) is False:
                cancelled.append(True)
            return d

        def finish(status, message):
            return {"x": np.array(xs_list).reshape(-1, 4), "lam": np.array(lam_list), "info": infos,
                    "labels": labels, "bps": bps, "status": status, "message": message}

        z, t, J = z0.copy(), t0 / np.linalg.norm(t0), J0
        d = accept(z)
        D = self.bp_test(J, t)
        ds = min(self.ds, self.ds_max)
        lo, hi = self.lo / sc.ls, self.hi / sc.ls
        cos_max = math.cos(_TURN_MAX)
        start = z.copy()
        kappa, n_labels = None, 0
        for step in range(self.max_steps):
            if cancelled:
                return finish("cancelled", f"stopped by the caller at {S.vary} = {lam_list[-1]:.10g} after "
                                           f"{len(lam_list) - 1} steps")
            room = sc.lam_room(z[4] * sc.ls, t[4], self.ds_max)
            if abs(t[4]) * ds > room:
                ds = max(room / abs(t[4]), self.ds_min)
            while True:
                # second-order predictor: the tangent's change over the last step estimates the
                # curvature, so Newton starts O(ds^3) off instead of O(ds^2) (one iteration less)
                zp = z + ds * t
                if kappa is not None:
                    zp = zp + 0.5 * ds * ds * kappa
                res = self.correct(zp, t, z, ds)
                if res is not None:
                    zc, it, Jc = res
                    tc = self.tangent(Jc, t)
                    cosang = float(np.clip(tc @ t, -1.0, 1.0))
                    if cosang >= cos_max or ds <= 1.000001 * self.ds_min:
                        break
                self.n_rejected += 1
                ds *= 0.5
                if ds < self.ds_min:
                    x, lam = self.xl(z)
                    return finish("step_too_small", f"step fell below ds_min = {self.ds_min:.3g} at {S.vary} = "
                                                    f"{lam:.10g}: Newton failed to converge or the branch turns "
                                                    "too sharply (a singular point or a failing integration)")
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


# ---- public API -------------------------------------------------------------------------------
def _check_common(params, model, options):
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    opts = options or OrbitOptions()
    if not isinstance(opts, OrbitOptions):
        raise ParameterError("options", type(opts).__name__, "an OrbitOptions")
    return opts


def _check_multiple(period_multiple):
    if isinstance(period_multiple, bool) or period_multiple not in (1, 2, 3, 4, 6, 8):
        raise ParameterError("period_multiple", period_multiple, "one of 1, 2, 3, 4, 6, 8")


def _initial_guess(params: Parameters, model: str) -> np.ndarray:
    """The linear response shifted to ``model``'s equilibrium: exact for ``linear``, and a good
    Newton start off resonance for the others."""
    lin = linear_response(params)["x0"]
    x = lin.copy()
    x[2] = lin[2] - params.u_s("linear") + params.u_s(model)
    return x


def periodic_orbit(params: Parameters, *, model: str = "centered", x0=None, options: OrbitOptions | None = None,
                   period_multiple: int = 1) -> PeriodicOrbit:
    """Shoot for the periodic orbit of ``model`` at ``params``.

    Parameters
    ----------
    params : Parameters
    model : str
    x0 : array_like (4,), optional
        Newton start; default the linear response (exact for the ``linear`` model), and if
        Newton fails from there, the state after ``settle_periods`` forcing periods from the
        parameters' initial state.
    options : OrbitOptions
    period_multiple : int
        Shoot on ``period_multiple * T`` (2 for a period-doubled orbit).

    Returns
    -------
    PeriodicOrbit
        ``status == "failed"`` (with a message) when Newton does not converge.

    Raises
    ------
    ParameterError
        For bad inputs, no forcing, or incommensurate forcing frequencies.
    """
    opts = _check_common(params, model, options)
    _check_multiple(period_multiple)
    forcing_period(params, options=opts)  # raises for no forcing / quasi-periodic response
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise ParameterError("x0", x0, "4 finite numbers [phi, dphi, u, du]")
    return _periodic_orbit_impl(params, model, x0, opts, period_multiple)


def _newton_orbit(S: _Shooting, x, lam, opts):
    co = ContinuationOptions(newton_tol=opts.newton_tol, newton_max_iter=opts.newton_max_iter)
    return newton(S.residual, x, 0.0 if lam is None else lam, co, jacobian=S.jacobian)


def _periodic_orbit_impl(params, model, x0, opts, multiple) -> PeriodicOrbit:
    S = _Shooting(params, model, None, multiple, opts)
    guesses = [x0] if x0 is not None else [_initial_guess(params, model)]
    n_newton = 0
    x, ok = None, False
    for attempt in range(2):
        g = guesses[-1]
        x, ok, it = _newton_orbit(S, g, None, opts)
        n_newton += it
        if ok or attempt == 1 or opts.settle_periods == 0:
            break
        # settle from the initial state by brute force, then Newton again
        pk, T = S.setup(None)
        te = np.array([0.0, T * max(1, opts.settle_periods // multiple) * multiple])
        Y, n_out, status, *_ = integrate_raw(S.mid, models.initial_state(params, model), pk, te, 1e-9, 1e-11)
        S.n_integrations += 1
        if status != 0:
            break
        guesses.append(Y[-1])
    d = S.describe(x, None) if ok else {}
    T = S.setup(None)[1]
    if not ok:
        return PeriodicOrbit(x0=np.asarray(x), period=T, multipliers=np.full(4, np.nan + 0j), stable=False,
                             monodromy=np.full((4, 4), np.nan), stats={}, status="failed",
                             message=f"shooting did not converge within {opts.newton_max_iter} Newton iterations",
                             n_newton=n_newton, n_integrations=S.n_integrations, n_rhs=S.n_rhs, params=params,
                             model=model, period_multiple=multiple)
    stats = {k: d[k] for k in ("phi_amp", "u_amp", "phi_rms", "u_rms", "phi_mean", "u_mean", "a1", "a2")}
    return PeriodicOrbit(x0=np.asarray(x), period=T, multipliers=d["multipliers"], stable=d["stable"],
                         monodromy=d["monodromy"], stats=stats, status="converged",
                         message=f"converged in {n_newton} Newton iterations; max|mu| = "
                                 f"{np.max(np.abs(d['multipliers'])):.6g}",
                         n_newton=n_newton, n_integrations=S.n_integrations, n_rhs=S.n_rhs, params=params,
                         model=model, period_multiple=multiple)


def _check_vary(params, vary, start, stop):
    if vary not in VARY:
        raise ParameterError("vary", vary, "one of " + ", ".join(VARY))
    for name, v in (("start", start), ("stop", stop)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
            raise ParameterError(name, v, "a finite real number")
    if start == stop:
        raise ParameterError("stop", stop, f"stop != start = {start!r}")
    lo = min(start, stop)
    if vary == "eps" and not (0 < lo and max(start, stop) <= 0.5):
        raise ParameterError("start" if not 0 < start <= 0.5 else "stop", lo, "0 < eps <= 0.5")
    if vary != "eps" and lo < 0:
        raise ParameterError("start" if start < 0 else "stop", lo, f"{vary} >= 0")
    if vary in ("Omega", "Omega1") and lo <= 0:
        raise ParameterError("start" if start <= 0 else "stop", lo, f"{vary} > 0 rad/s")


def _linear_estimate(params: Parameters, model: str, vary: str | None = None, values=None):
    """(phi, u) amplitudes of ``model``'s own linearisation (its frequencies and inertia), each
    forcing on its own coordinate: a size estimate for scaling the arclength.

    With ``vary`` one of ``Omega1, Omega, F, a, b`` and ``values`` an array, the estimates at
    those values (arrays; nothing else in the linearisation depends on them).
    """
    r = params.reduced
    w1, w2 = params.omega_linear(model)
    I0 = r.inertia0[model]
    G0 = 1.0 / r.ellc + r.beta * r.u_s[model]
    v = {"Omega1": params.Omega1, "Omega": params.Omega, "F": params.F, "a": params.a, "b": params.b}
    if vary is not None:
        v[vary] = np.asarray(values, dtype=float)
    f = r.f * (v["F"] / params.F) if params.F > 0 else v["F"] / (params.ell**2 * (params.m + params.M))
    phi = u = 0.0
    W1, W = v["Omega1"], v["Omega"]
    phi = phi + np.where((v["F"] > 0) & (W1 > 0), f / np.abs(I0 * (w1 * w1 - W1 * W1) + 1j * r.c1 * W1 + 1e-300),
                         0.0)
    piv = (W > 0) & ((v["a"] > 0) | (v["b"] > 0))
    den1 = np.abs(I0 * (w1 * w1 - W * W) + 1j * r.c1 * W) + 1e-300
    den2 = np.abs(w2 * w2 - W * W + 1j * r.c2 * W) + 1e-300
    phi = phi + np.where(piv, W * W * G0 * v["b"] / den1, 0.0)
    u = u + np.where(piv, W * W * v["a"] / den2, 0.0)
    if vary is None:
        return float(phi), float(u)
    return np.broadcast_to(phi, np.shape(values)), np.broadcast_to(u, np.shape(values))


def _scales(S: _Shooting, x0, start, stop, points: int | None, copts: ContinuationOptions | None):
    """Scales of the arclength and the step bounds of a branch from ``start`` to ``stop``.

    Sizes come from the larger of the first orbit and ``model``'s linear response over the
    range, evaluated on a fine grid plus the linear resonance frequencies inside it (closed
    form, cheap; a coarse grid misses a lightly damped peak and then the arclength through it
    is underestimated by its height over the grid's largest value).  ``ds_max`` is that
    arclength over ``max(_TRACK_MIN, 0.35 (points - 1))``: the output density never makes the
    tracking coarser (curvature control refines it where the branch turns).
    Returns ``(_Scales, ds, ds_min, ds_max, max_steps, arc)``.
    """
    d = S.describe(x0, start)
    lo, hi = min(start, stop), max(start, stop)
    grid = list(np.linspace(lo, hi, 401))
    if S.vary in ("Omega", "Omega1"):
        # clusters at the linear resonances: a lightly damped peak is ~c/omega wide
        for w in S.params.omega_linear(S.model):
            if lo < w < hi:
                off = w * np.geomspace(1e-7, 0.3, 80)
                grid += [w] + [v for v in np.concatenate([w - off, w + off]) if lo < v < hi]
    grid = sorted(set(grid))
    lin = []
    if S.vary in ("Omega1", "Omega", "F", "a", "b"):
        lin = np.column_stack(_linear_estimate(S.params, S.model, S.vary, np.asarray(grid)))
    else:  # eps moves every scaled quantity: one parameter set per value
        for lam in grid:
            try:
                P = S.params if lam == S.lam_base else params_with(S.params, S.vary, float(lam))
                lin.append(_linear_estimate(P, S.model))
            except ParameterError:
                continue
    lin = np.array(lin) if len(lin) else np.zeros((1, 2))
    ws = [2 * math.pi / S.setup(lam)[1] * S.multiple for lam in (start, stop)]
    w = max(ws)
    amp_phi = max(d.get("phi_amp", 0.0), float(np.max(lin[:, 0])), 1e-6)
    # the u-equation holds only even powers of phi: a u response the torque drives through phi
    # grows like phi^2, so scale the first orbit's u by (amp_phi/phi_amp0)^2
    phi0, u0 = d.get("phi_amp", 0.0), d.get("u_amp", 0.0)
    # (only when nothing drives u directly, and never beyond the absorber's own length scale)
    direct = S.params.a > 0 or S.vary == "a"
    u_quad = u0 * (amp_phi / phi0) ** 2 if phi0 > 0 and not direct else 0.0
    u_quad = min(u_quad, 0.5 * (S.params.ell + S.params.ell0))
    amp_u = max(u0, u_quad, float(np.max(lin[:, 1])), 0.1 * amp_phi, 1e-7)
    xs = np.array([amp_phi, amp_phi * w, amp_u, amp_u * w])
    span = abs(stop - start)
    if len(lin) == len(grid):
        g = np.asarray(grid)
        Z = np.column_stack([lin[:, :1] / amp_phi, lin[:, :1] / amp_phi, lin[:, 1:] / amp_u,
                             lin[:, 1:] / amp_u, (g - lo) / span])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Z, axis=0), axis=1))])
        arc = float(cum[-1])
        guide = (g, cum)
    else:
        arc, guide = 1.0, None
    n = max(_TRACK_MIN, int(_TRACK_PER_ROW * ((points or 200) - 1)))
    ds_max = max(arc, 1.0) / n
    if copts is not None:
        if copts.x_scale is not None:
            xs = np.asarray(copts.x_scale, float)
        sc = _Scales(xs=xs.copy(), ls=float(copts.lam_scale), w=w, guide=guide)
        return sc, copts.ds, copts.ds_min, copts.ds_max, copts.max_steps, arc
    sc = _Scales(xs=xs, ls=span, w=w, guide=guide)
    return sc, 0.25 * ds_max, 1e-9 * ds_max, ds_max, 40 * n + 2000, arc


def follow_orbits(params: Parameters, *, model: str = "centered", vary: str = "Omega1", start: float,
                  stop: float, x0=None, options: OrbitOptions | None = None,
                  continuation_options: ContinuationOptions | None = None, period_multiple: int = 1,
                  points: int | None = None, on_point=None) -> OrbitBranch:
    """Continue the periodic orbit at ``vary = start`` to ``vary = stop`` (pseudo-arclength).

    Step control (``_Tracker``): the step is sized on the turning of the branch's tangent in
    scaled variables (amplitudes over their size along the range, ``lam`` over the range), so
    narrow peaks and folds are resolved whatever ``points`` is; ``points`` only caps the longest
    step (at least 80 steps per estimated arclength, ``0.35 (points - 1)`` for more points).
    Every tracked orbit is returned; :func:`resonance_orbits` thins curves to about ``points``
    rows.

    Parameters
    ----------
    params : Parameters
        The parameter set; ``vary`` is replaced by ``start`` first.
    model : str
    vary : str
        ``Omega1``, ``Omega`` (rad/s), ``F`` (N m), ``a``, ``b`` (m) or ``eps`` (scaled values
        held, so every small effect moves with it).
    start, stop : float
    x0 : array_like (4,), optional
        Newton start of the first orbit (default as in :func:`periodic_orbit`).
    options : OrbitOptions
    continuation_options : ContinuationOptions, optional
        Overrides ``ds, ds_min, ds_max, max_steps, newton_tol, newton_max_iter, lam_scale,
        x_scale`` of the default step control.
    period_multiple : int
        Follow orbits of ``period_multiple`` forcing periods.
    points : int, optional
        Output density (default 200): the longest step is the estimated arclength over
        ``max(80, 0.35 (points - 1))``.
    on_point : callable, optional
        ``on_point(lam, description)`` after each accepted orbit (points stream to a UI as they
        are computed); returning ``False`` cancels: the branch so far comes back with status
        ``"cancelled"``.

    Returns
    -------
    OrbitBranch
        Labels ``fold``, ``BP`` (branch point: a multiplier through +1 that is not a fold),
        ``period-doubling``, ``neimark-sacker``; ``status`` is ``"done"`` when the branch reached
        an end of the range (``message`` says which), else ``"max_steps"``, ``"step_too_small"``
        or ``"cancelled"`` with the parameter value where it stopped.

    Raises
    ------
    ParameterError
        For bad inputs, quasi-periodic forcing, or when no first orbit is found.
    """
    opts = _check_common(params, model, options)
    _check_vary(params, vary, start, stop)
    _check_multiple(period_multiple)
    if points is not None and (isinstance(points, bool) or not isinstance(points, (int, np.integer))
                               or not 2 <= points <= 1_000_000):
        raise ParameterError("points", points, "an integer in [2, 1000000]")
    if continuation_options is not None and not isinstance(continuation_options, ContinuationOptions):
        raise ParameterError("continuation_options", type(continuation_options).__name__, "a ContinuationOptions")
    p0 = params_with(params, vary, float(start))
    forcing_period(p0, vary=vary, options=opts)
    return _follow_impl(p0, model, vary, float(start), float(stop), x0, opts, continuation_options,
                        period_multiple, points, on_point)


def _first_orbit(p0, model, vary, start, x0, opts, multiple):
    if x0 is None:
        orb = _periodic_orbit_impl(p0, model, None, opts, multiple)
        if not orb.success:
            raise ParameterError("start", start, f"a {vary} where a periodic orbit is found by shooting",
                                 orb.message)
        x0 = orb.x0
    return np.asarray(x0, dtype=float)


def _make_tracker(S, sc, start, stop, ds, ds_min, ds_max, max_steps, opts, copts, on_point=None) -> _Tracker:
    tol = copts.newton_tol if copts is not None else opts.newton_tol
    it = copts.newton_max_iter if copts is not None else 12
    return _Tracker(S, sc, min(start, stop), max(start, stop), ds, ds_min, ds_max, max_steps, tol, it, on_point)


def _follow_impl(p0, model, vary, start, stop, x0, opts, copts, multiple, points, on_point=None,
                 want_tracker=False):
    S = _Shooting(p0, model, vary, multiple, opts)
    x0 = _first_orbit(p0, model, vary, start, x0, opts, multiple)
    sc, ds, ds_min, ds_max, max_steps, _arc = _scales(S, x0, start, stop, points, copts)
    T = _make_tracker(S, sc, start, stop, ds, ds_min, ds_max, max_steps, opts, copts, on_point)
    z0 = T.z_of(x0, start)
    r, J = T.RJ(z0)
    if r is None:
        raise ParameterError("start", start, f"a {vary} where the first orbit can be integrated")
    e = np.zeros(5)
    e[4] = 1.0 if stop > start else -1.0
    t0 = T.tangent(J, e)
    if t0[4] * e[4] < 0:
        t0 = -t0
    res = T.run(z0, t0, J)
    br = _branch_result(res, T, vary, p0, model, multiple, start, stop)
    return (br, T, res) if want_tracker else br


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
    stats = {key: np.array([d.get(key, np.nan) for d in info]) for key in
             ("phi_amp", "u_amp", "phi_rms", "u_rms", "phi_mean", "u_mean", "a1", "a2", "period")}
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


def locate_period_doubling(branch: OrbitBranch, index: int, options: OrbitOptions | None = None) -> dict:
    """Refine a ``period-doubling`` label: the lam where ``det(M + I) = 0`` (a multiplier at -1).

    Secant (Illinois) iteration in ``lam`` between the labelled point and the neighbour across
    which ``det(M + I)`` changes sign; each trial point is a Newton shooting solve at fixed lam.

    Returns
    -------
    dict
        ``lam, x0, multipliers, monodromy, residual`` (the final ``det(M + I)``).
    """
    opts = options or OrbitOptions()
    S = _Shooting(branch.params, branch.model, branch.vary, branch.period_multiple, opts)
    g = np.real(np.prod(branch.multipliers + 1.0, axis=1))
    pair = None
    for a, b in ((index - 1, index), (index, index + 1), (index - 2, index - 1), (index + 1, index + 2)):
        if 0 <= a and b < len(branch) and g[a] * g[b] <= 0:
            pair = (a, b)
            break
    if pair is None:
        raise ParameterError("index", index, "a period-doubling label with det(M + I) changing sign beside it")
    a, b = pair
    la, lb, xa, xb, fa, fb = branch.lam[a], branch.lam[b], branch.x0[a], branch.x0[b], g[a], g[b]
    best = (la, xa, fa) if abs(fa) < abs(fb) else (lb, xb, fb)
    co = ContinuationOptions(newton_tol=opts.newton_tol, newton_max_iter=opts.newton_max_iter)
    for _ in range(40):
        lc = lb - fb * (lb - la) / (fb - fa) if fb != fa else 0.5 * (la + lb)
        if not min(la, lb) < lc < max(la, lb):
            lc = 0.5 * (la + lb)
        w = (lc - la) / (lb - la)
        xc, ok, _ = newton(S.residual, xa + w * (xb - xa), lc, co, jacobian=S.jacobian)
        if not ok:
            break
        fc = float(np.real(np.linalg.det(S.monodromy(xc, lc) + np.eye(4))))
        best = (lc, xc, fc)
        if abs(fc) < 1e-12 or abs(lb - la) < 1e-13 * max(1.0, abs(lc)):
            break
        if fc * fb < 0:
            la, xa, fa = lb, xb, fb
        else:
            fa *= 0.5
        lb, xb, fb = lc, xc, fc
    lam, x, f = best
    Mo = S.monodromy(x, lam)
    return {"lam": float(lam), "x0": np.asarray(x), "multipliers": floquet_multipliers(Mo), "monodromy": Mo,
            "residual": f}


def follow_period_doubled(branch: OrbitBranch, index: int | None = None, *, stop: float | None = None,
                          offset: float = 0.02, options: OrbitOptions | None = None,
                          continuation_options: ContinuationOptions | None = None,
                          points: int | None = None) -> OrbitBranch:
    """Follow the period-2T branch born at a period-doubling point of ``branch``.

    The PD point is refined (:func:`locate_period_doubling`); the period-doubled orbit is then
    sought at ``lam_pd +- offset * span`` by shooting on ``2T`` from the PD orbit perturbed
    along the eigenvector of the multiplier -1 (phi perturbations 0.01, 0.05, 0.2 rad, both
    signs), and failing that from the state where the perturbed orbit, or the motion from
    rest with ``phi = 0.05``, settles (:func:`pendabsorb.dynamics.sweeps.settle`; after a subcritical
    PD the motion jumps to a distant period-2T orbit).  It is continued towards ``stop``
    (default: the end of ``branch`` on the side where it was found).

    Raises
    ------
    ParameterError
        When ``branch`` has no period-doubling label (or ``index`` is not one), or no
        period-2 orbit is found near it.
    """
    opts = options or OrbitOptions()
    pds = branch.indices("period-doubling")
    if index is None:
        if not pds:
            raise ParameterError("branch", "no period-doubling", "a branch with a period-doubling label")
        index = pds[0]
    if index not in pds:
        raise ParameterError("index", index, "an index labelled period-doubling: " + repr(pds))
    vary = branch.vary
    pd = locate_period_doubling(branch, index, opts)
    lam_pd, x_pd = pd["lam"], pd["x0"]
    w, V = np.linalg.eig(pd["monodromy"])
    v = np.real(V[:, np.argmin(np.abs(w + 1))])
    # normalise on the largest of phi and u/L, whichever the eigenvector moves
    L = branch.params.ell + branch.params.ell0
    v = v / max(abs(v[0]), abs(v[2]) / L, 1e-300)
    scale = np.array([max(branch.phi_amp[index], 1e-2)] * 2 + [max(branch.u_amp[index], 1e-3)] * 2)
    lo, hi = float(branch.lam.min()), float(branch.lam.max())
    span = hi - lo
    mult = 2 * branch.period_multiple
    found = None
    trials = [(side, f) for side in (+1, -1) for f in (1.0, 5.0, 15.0)]
    for side, f in trials:
        lam_try = lam_pd + side * f * offset * span
        if not lo <= lam_try <= hi and stop is None:
            continue
        P_try = params_with(branch.params, vary, lam_try)
        S2 = _Shooting(P_try, branch.model, None, mult, opts)
        guesses = [x_pd + sgn * amp * v for amp in (0.01, 0.05, 0.2) for sgn in (1, -1)]
        rest = models.initial_state(P_try, branch.model)
        rest[0] = 0.05
        for g0 in guesses + [x_pd + 0.05 * v, rest]:
            if not any(g0 is g for g in guesses):
                # settle (a subcritical PD jumps to a distant period-2T orbit), then shoot
                from .sweeps import settle

                st = settle(P_try, model=branch.model, y0=g0)
                if st["diverged"] or st["response_periods"] != 2:
                    continue
                g0 = st["x_end"]
            x, ok, _ = _newton_orbit(S2, g0, None, opts)
            if ok and _is_period_two(S2, x, scale):
                found = (lam_try, x, side)
                break
        if found:
            break
    if found is None:
        raise ParameterError("index", index, "a period-doubling point with a period-2T orbit nearby",
                             "shooting on 2T from the perturbed orbit converged only to the period-T orbit")
    lam_try, x, side = found
    if stop is None:
        stop = hi if side > 0 else lo
        if stop == lam_try:
            stop = lam_try + side * offset * span
    return follow_orbits(branch.params, model=branch.model, vary=vary, start=lam_try, stop=stop, x0=x,
                         options=opts, continuation_options=continuation_options, period_multiple=mult,
                         points=points)


def _is_period_two(S2: _Shooting, x, scale) -> bool:
    """True when the orbit through ``x`` is not already periodic with half its period."""
    pk, T2 = S2.setup(None)
    te = np.array([0.0, 0.5 * T2])
    Y, n_out, status, *_ = integrate_raw(S2.mid, np.asarray(x, float), pk, te, S2.opts.rtol, S2.opts.atol)
    return status == 0 and np.max(np.abs(Y[-1] - x) / scale) > 1e-4


# ---- rows for the resonance CLI -----------------------------------------------------------------
ROW_KEYS = ("branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label", "multipliers")


def resonance_rows(params: Parameters, *, model: str = "centered", vary: str = "Omega1", start: float,
                   stop: float, points: int = 200, method: str = "orbits", options: OrbitOptions | None = None,
                   follow_pd: bool = False) -> list[dict]:
    """Resonance-curve rows of the full equations, the same columns as the multiple-scales rows.

    Parameters
    ----------
    method : {"orbits", "sweep"}
        ``orbits``: every branch of :func:`resonance_orbits` (``branch`` 0 from ``start``, then
        the branches switched onto at branch points, and the period-doubled branch when
        ``follow_pd``), with stability from the Floquet multipliers and bifurcation labels
        (``fold``, ``BP``, ``period-doubling``, ``neimark-sacker``); rows thinned to about
        ``points`` per branch.  Use :func:`resonance_orbits` for the status and message.
        ``sweep``: an up sweep (``branch`` 0) and a down sweep (``branch`` 1) of ``points`` values
        each, settled by the stroboscopic-map criterion of :mod:`pendabsorb.dynamics.sweeps`; ``stable``
        is True where the sweep settled, ``multipliers`` is empty.

    Returns
    -------
    list of dict
        Keys ``<vary>, branch, phi_amp, u_amp, a1, a2, stable, label, multipliers``.
    """
    if method not in ("orbits", "sweep"):
        raise ParameterError("method", method, "orbits or sweep (mst is the perturbation engine's)")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 2 <= points <= 100_000:
        raise ParameterError("points", points, "an integer in [2, 100000]")
    if method == "sweep":
        from .sweeps import sweep

        _check_vary(params, vary, start, stop)
        res = sweep(params, model=model, vary=vary, values=np.linspace(start, stop, points), direction="both")
        rows = []
        for b, part in enumerate((res.up, res.down)):
            for i in range(len(part.values)):
                rows.append({vary: float(part.values[i]), "branch": b, "phi_amp": float(part.phi_amp[i]),
                             "u_amp": float(part.u_amp[i]), "a1": float(part.a1[i]), "a2": float(part.a2[i]),
                             "stable": bool(part.settled[i]), "label": "", "multipliers": ""})
        return rows
    return resonance_orbits(params, model=model, vary=vary, start=start, stop=stop, points=points,
                            options=options, follow_pd=follow_pd).rows()


# ---- comparison with the multiple-scales engine -----------------------------------------------
def compare_with_mst(full, mst_lam, mst_amp, mst_stable, *, mst_folds=(), quantity: str = "phi_amp",
                     fold_margin: float = 0.002, refine: bool = True) -> dict:
    """Discrepancy between a multiple-scales branch and full-equation branch(es).

    Parameters
    ----------
    full : OrbitBranch or sequence of OrbitBranch
    mst_lam, mst_amp, mst_stable : array_like
        The MST branch (e.g. from ``pendabsorb.perturbation.resonance_curve``): parameter
        values, amplitudes comparable with ``full.<quantity>`` (half peak-to-peak), stability.
    mst_folds : sequence of float
        Parameter values of the MST folds.
    fold_margin : float
        Fraction of the parameter range around each fold (widened to cover the MST/full fold
        gap) where a stable point has no counterpart on the same branch of the other solution:
        those points are left out of the amplitude gap (the fold gap measures them instead).
    refine : bool
        Shoot for the full-equation orbit at each compared MST parameter value (from the
        interpolated branch state), so the gap carries no interpolation error of the branch.

    Returns
    -------
    dict
        ``max_rel_gap``: max over the compared stable MST points of ``|A_mst - A_full|/A_full``,
        ``A_full`` the nearest stable full-equation amplitude at that lam (interpolated along
        stable segments), at ``worst_at``; ``n_compared``, ``n_excluded``; ``full_folds``, ``mst_folds`` and
        ``fold_gaps`` (each MST fold minus the nearest full fold).
    """
    branches = [full] if isinstance(full, OrbitBranch) else list(full)
    mst_lam = np.asarray(mst_lam, float)
    mst_amp = np.asarray(mst_amp, float)
    mst_stable = np.asarray(mst_stable, bool)
    ffolds = sorted(float(B.lam[i]) for B in branches for i in B.indices("fold"))
    mfolds = [float(m) for m in mst_folds]
    fold_gaps = [float(m - min(ffolds, key=lambda f: abs(f - m))) for m in mfolds] if ffolds else []
    lo = min(float(np.min(B.lam)) for B in branches)
    hi = max(float(np.max(B.lam)) for B in branches)
    margin = fold_margin * (hi - lo)
    zones = []
    for m, g in zip(mfolds, fold_gaps or [0.0] * len(mfolds)):
        zones.append((min(m, m - g) - margin, max(m, m - g) + margin))
    for f in ffolds:
        zones.append((f - margin, f + margin))
    gaps, where, excluded = [], [], 0
    for lam, A in zip(mst_lam[mst_stable], mst_amp[mst_stable]):
        if any(a <= lam <= b for a, b in zones):
            excluded += 1
            continue
        cands = []
        for B in branches:
            lam_f, amp_f, st_f = np.asarray(B.lam), np.asarray(getattr(B, quantity)), np.asarray(B.stable)
            for i in range(len(lam_f) - 1):
                if not (st_f[i] and st_f[i + 1]):
                    continue
                l0, l1 = lam_f[i], lam_f[i + 1]
                if min(l0, l1) <= lam <= max(l0, l1) and l1 != l0:
                    w = (lam - l0) / (l1 - l0)
                    cands.append((amp_f[i] + w * (amp_f[i + 1] - amp_f[i]), B, i, w))
        if cands:
            Af, B, i, w = min(cands, key=lambda c: abs(c[0] - A))
            if refine:
                Af = _refined_amplitude(B, i, w, float(lam), quantity, Af)
            if Af > 0:
                gaps.append(abs(A - Af) / Af)
                where.append(float(lam))
    k = int(np.argmax(gaps)) if gaps else -1
    return {"max_rel_gap": float(max(gaps)) if gaps else float("nan"), "worst_at": where[k] if gaps else float("nan"),
            "n_compared": len(gaps),
            "n_excluded": excluded, "full_folds": ffolds, "mst_folds": mfolds, "fold_gaps": fold_gaps}


def _refined_amplitude(B: OrbitBranch, i: int, w: float, lam: float, quantity: str, fallback: float) -> float:
    """``quantity`` of the orbit shot at ``lam`` from the interpolated state of segment ``i``."""
    S = _Shooting(B.params, B.model, B.vary, B.period_multiple, OrbitOptions())
    x, ok, _ = newton(S.residual, B.x0[i] + w * (B.x0[i + 1] - B.x0[i]), lam,
                      ContinuationOptions(newton_tol=1e-10, newton_max_iter=15), jacobian=S.jacobian)
    if not ok:
        return fallback
    d = S.describe(x, lam)
    return float(d.get(quantity, fallback)) if d.get("stable") else fallback


def compare_resonance(params: Parameters, *, model: str = "centered", resonance: str = "primary",
                      vary: str = "Omega1", start: float, stop: float, points: int = 200,
                      options: OrbitOptions | None = None) -> dict:
    """MST resonance curve and full-equation periodic orbits over the same range, compared.

    The perturbation engine (``pendabsorb.perturbation.resonance_curve``) is imported here, so
    this works only where it is installed; each MST branch is compared with the orbit branch by
    :func:`compare_with_mst`.

    Returns
    -------
    dict
        ``{"mst": ResonanceCurve, "full": OrbitBranch, "branches": [comparison per MST branch],
        "max_rel_gap": worst over branches}``.
    """
    try:
        from ..perturbation import resonance_curve
    except ImportError:  # pragma: no cover - engine absent
        try:
            from ..perturbation.steady import resonance_curve
        except ImportError as exc:
            raise ParameterError("resonance", resonance, "an installed perturbation engine",
                                 "pendabsorb.perturbation.resonance_curve is not available") from exc
    mc = resonance_curve(params, model=model, resonance=resonance, vary=vary, start=start, stop=stop, points=points)
    br = follow_orbits(params, model=model, vary=vary, start=start, stop=stop, points=points, options=options)
    comps = []
    for b in mc.branches:
        folds = [float(b.values[i]) for i, lab in enumerate(b.labels) if lab == "fold"]
        comps.append(compare_with_mst(br, b.values, b.phi_amp, b.stable, mst_folds=folds))
    worst = [c["max_rel_gap"] for c in comps if c["n_compared"]]
    return {"mst": mc, "full": br, "branches": comps, "max_rel_gap": max(worst) if worst else float("nan")}


# ---- whole curves: every branch connected to the first, by switching at branch points ---------
@dataclass(frozen=True)
class OrbitCurve:
    """All branches of periodic orbits found over a range (a small bifurcation diagram).

    Attributes
    ----------
    vary : str
    start, stop : float
    branches : list of OrbitBranch
        ``branches[k]`` is branch number ``k`` (the ``branch`` column of :meth:`rows`): 0 is the
        branch continued from ``start``; the others were switched onto at branch points (or
        period doubling, with ``follow_pd``).
    parents : list of dict or None
        Per branch: ``None`` for a branch continued from an end of the range (branch 0 from
        ``start``; branch 1 from ``stop`` when branch 0 folds back to ``start``), else
        ``{"branch": parent number, "lam": value at the branch point, "side": +1 or -1
        (direction along the null vector)}``.
    branch_points : list of dict
        Every located BP: ``branch, index, lam, phi_amp, u_amp, depth, children`` (branch numbers
        started there) and ``note`` (why none, e.g. "reached from branch 1", "mirror image").
    status : str
        ``"ok"`` when the branches from the ends covered the requested range and every switch
        was tried;
        ``"incomplete"`` otherwise (``message`` says where and why), ``"cancelled"``.
    message : str
    points : int
        The requested output density (rows per branch at most about this many).
    """

    vary: str
    start: float
    stop: float
    branches: list
    parents: list
    branch_points: list
    status: str
    message: str
    points: int

    def rows(self) -> list[dict]:
        """Rows ``<vary>, branch, phi_amp, u_amp, a1, a2, stable, label, multipliers`` of every branch,
        each thinned to about ``points`` rows (labelled points, peaks and ends always kept)."""
        out = []
        for b, B in enumerate(self.branches):
            for i in thin_indices(B, self.points):
                out.append({self.vary: float(B.lam[i]), "branch": b, "phi_amp": float(B.phi_amp[i]),
                            "u_amp": float(B.u_amp[i]), "a1": float(B.a1[i]), "a2": float(B.a2[i]),
                            "stable": bool(B.stable[i]), "label": B.label_at(i),
                            "multipliers": format_multipliers(B.multipliers[i])})
        return out


def thin_indices(B: OrbitBranch, points: int) -> list[int]:
    """About ``points`` indices of ``B``, evenly spread in arclength of (lam, phi_amp, u_amp) scaled
    by their ranges, always keeping both ends, labelled points and local extrema of the amplitudes."""
    k = len(B)
    if k <= points:
        return list(range(k))
    keep = {0, k - 1} | {i for i, _ in B.labels}
    for a in (B.phi_amp, B.u_amp):
        a = np.asarray(a)
        inner = np.nonzero(((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) | ((a[1:-1] < a[:-2]) & (a[1:-1] <= a[2:])))[0]
        keep |= set((inner + 1).tolist())
    cols = [np.asarray(B.lam), np.asarray(B.phi_amp), np.asarray(B.u_amp)]
    Z = np.column_stack([(c - np.nanmin(c)) / max(float(np.nanmax(c) - np.nanmin(c)), 1e-300) for c in cols])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Z, axis=0), axis=1))])
    n_free = max(points - len(keep), 2)
    keep |= set(np.clip(np.searchsorted(s, np.linspace(0.0, s[-1], n_free)), 0, k - 1).tolist())
    if len(keep) < points:  # arclength targets that fell on one orbit: fill up evenly in index
        free = np.array(sorted(set(range(k)) - keep))
        keep |= set(free[np.linspace(0, len(free) - 1, points - len(keep)).astype(int)].tolist())
    return sorted(keep)


def _bp_close(T: _Tracker, a: dict, b: dict) -> bool:
    """Same branch point: states within 2 % and lam within 1e-3 of their scales (a pitchfork met
    along the branch it starts turns in lam there, so its secant location is the looser one)."""
    dx = np.max(np.abs((np.asarray(a["x"]) - np.asarray(b["x"])) / T.sc.xs))
    return bool(dx < 2e-2 and abs(a["lam"] - b["lam"]) / T.sc.ls < 1e-3)


def _on_branches(T: _Tracker, z, branches, tol: float) -> int | None:
    """Number of the branch whose polyline of scaled states ``(x/xs, lam/ls)`` passes within ``tol``."""
    for k, B in enumerate(branches):
        Q = np.column_stack([B.x0 / T.sc.xs[None, :], B.lam / T.sc.ls])
        if len(Q) == 1:
            dist = float(np.linalg.norm(Q[0] - z))
        else:
            A, AB = Q[:-1], np.diff(Q, axis=0)
            w = np.clip(np.einsum("ij,ij->i", z - A, AB) / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300), 0, 1)
            dist = float(np.min(np.linalg.norm(A + w[:, None] * AB - z, axis=1)))
        if dist < tol:
            return k
    return None


def _mirror_pitchfork(T: _Tracker, bp: dict) -> bool:
    """True at a symmetry-breaking BP of the torque-forced system: there the null vector ``v`` of
    ``M - I`` is odd under the half-period map ``G = S Phi(T/2)``, ``S = diag(-1, -1, 1, 1)``
    (``G v = -v``), and the two sides of the BP are mirror images with the same amplitudes."""
    S = T.S
    torque, pivot = _active(S.params_at(bp["lam"]), S.vary)
    if pivot or not torque or S.multiple != 1:
        return False
    pk, Tp = S.setup(bp["lam"])
    x = np.asarray(bp["x"], float)
    Y, n_out, status, *_ = integrate_raw(models.VARIATIONAL + S.mid, np.concatenate([x, _I4]), pk,
                                         np.array([0.0, 0.5 * Tp]), S.opts.rtol, S.opts.atol)
    if status != 0:
        return False
    G = np.diag([-1.0, -1.0, 1.0, 1.0]) @ Y[-1, 4:].reshape(4, 4)
    w, V = np.linalg.eig(G)
    k = int(np.argmin(np.abs(w + 1)))
    return bool(abs(w[k] + 1) < 1e-3)


def _switch_start(T: _Tracker, bp: dict, side: int, parent: OrbitBranch):
    """First point of the branch crossing at ``bp`` on ``side`` of it: (z, tangent, J) or None.

    At a simple branch point ``[dR/dx, dR/dlam]`` has a two-dimensional null space spanned by
    the branch's tangent and a second direction; for the symmetry-breaking BP of the torque-
    forced system that second direction is the null vector of ``M - I`` (with a zero
    lam-component): the orbit's antisymmetric perturbation.  Predictor: ``z_bp + side * delta
    * tau`` with ``tau`` the null direction orthogonal to the tangent; corrector: Newton with
    ``tau . (z - z_bp) = side * delta`` (BifurcationKit's and AUTO's branch switching).
    """
    zb = T.z_of(bp["x"], bp["lam"])
    tp = bp["t"] / np.append(T.sc.xs, T.sc.ls)
    tp = tp / np.linalg.norm(tp)
    r, Jb = T.RJ(zb)
    if r is None:
        return None
    N = np.linalg.svd(Jb)[2][3:5]  # the two smallest right singular vectors (5,)
    c = N @ tp
    tau = N.T @ np.array([-c[1], c[0]])
    if np.linalg.norm(tau) < 1e-12:
        return None
    tau = tau - (tau @ tp) * tp
    tau /= np.linalg.norm(tau)
    for delta in (0.05, 0.02, 0.12, 0.005):
        res = T.correct(zb + side * delta * tau, tau, zb, side * delta)
        if res is None:
            continue
        z1, _, J1 = res
        t1 = T.tangent(J1, side * tau)
        dist = float(np.linalg.norm(z1 - zb))
        if abs(t1 @ tp) > 0.95 or not 0.5 * delta <= dist <= 3 * delta or \
                _on_branches(T, z1, [parent], 0.2 * delta) is not None:
            continue  # back on the branch it crosses
        return z1, t1, J1
    return None


def resonance_orbits(params: Parameters, *, model: str = "centered", vary: str = "Omega1", start: float,
                     stop: float, points: int = 200, switch: bool = True, max_depth: int = 2,
                     follow_pd: bool = False, options: OrbitOptions | None = None, on_point=None,
                     max_steps: int | None = None) -> OrbitCurve:
    """Every branch of periodic orbits over ``[start, stop]`` connected to the one at ``start``.

    Branch 0 is continued from the orbit at ``start`` (:func:`follow_orbits`).  At every branch
    point (``BP``: a Floquet multiplier through +1 where the tangent's lam-component does not
    change sign; ``det([J; t^T])`` of the bordered shooting Jacobian changes sign, located by a
    secant along the arclength) the crossing branch is started on both sides of it
    (:func:`_switch_start`) and continued to the ends of the range, a closed loop, or a branch
    point already known (where it stops: that point's crossing branch is this one).  BPs on
    switched branches are switched again down to ``max_depth`` levels.  A side whose first
    orbit lies on a branch already found (within 1 % of the scales in lam, phi_amp, u_amp) is
    not continued: for the symmetry-breaking pitchfork of the torque-forced system the two sides
    are mirror images, (phi, u)(t) -> (-phi, u)(t + T/2), with the same amplitudes.

    Parameters
    ----------
    points : int
        Rows per branch of :meth:`OrbitCurve.rows` (about; labelled points and extrema are kept).
    switch : bool
        False: branch 0 only (its BPs are still labelled).
    max_depth : int
        Levels of switching (1: only at branch 0's BPs).
    follow_pd : bool
        Also follow the period-2T branch at branch 0's first period doubling.
    on_point : callable, optional
        ``on_point(branch, lam, description)`` per tracked orbit; ``False`` cancels.
    max_steps : int, optional
        Cap on tracked steps per branch (default ``40 * max(100, points/2) + 2000``).

    Returns
    -------
    OrbitCurve
        ``status`` ``"incomplete"`` (with where and why in ``message``) when a branch stopped
        short of the range's ends or a switch failed.
    """
    opts = _check_common(params, model, options)
    _check_vary(params, vary, start, stop)
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 2 <= points <= 100_000:
        raise ParameterError("points", points, "an integer in [2, 100000]")
    if isinstance(max_depth, bool) or not isinstance(max_depth, (int, np.integer)) or not 0 <= max_depth <= 10:
        raise ParameterError("max_depth", max_depth, "an integer in [0, 10]")
    p0 = params_with(params, vary, float(start))
    forcing_period(p0, vary=vary, options=opts)
    start, stop = float(start), float(stop)
    current = [0]
    cb = None
    if on_point is not None:
        def cb(lam, d):
            return on_point(current[0], lam, d)

    copts = None
    if max_steps is not None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ParameterError("max_steps", max_steps, "an integer >= 1")
        S0 = _Shooting(p0, model, vary, 1, opts)
        sc0, ds, ds_min, ds_max, _, _ = _scales(S0, _first_orbit(p0, model, vary, start, None, opts, 1), start,
                                                 stop, points, None)
        copts = ContinuationOptions(ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=int(max_steps),
                                    newton_tol=opts.newton_tol, newton_max_iter=12, lam_scale=sc0.ls,
                                    x_scale=tuple(sc0.xs))
    br0, T, _res = _follow_impl(p0, model, vary, start, stop, None, opts, copts, 1, points, cb, want_tracker=True)
    branches, parents, bps = [br0], [None], []
    problems = []
    tol_end = 1e-9 * abs(stop - start)
    cancelled = br0.status == "cancelled"
    seeds = [(0, _res)]
    if br0.status == "done" and math.isclose(float(br0.lam[-1]), start, rel_tol=0, abs_tol=tol_end):
        # branch 0 folded back to the start: the stretch at the other end is continued from stop
        current[0] = 1
        try:
            p1 = params_with(params, vary, stop)
            brR, _TR, resR = _follow_impl(p1, model, vary, stop, start, None, opts, copts, 1, points, cb,
                                          want_tracker=True)
        except ParameterError as exc:
            problems.append(f"branch 0 folded back to {vary} = {start:.10g} and no orbit was found at {stop:.10g}: "
                            f"{exc}")
        else:
            if _on_branches(T, T.z_of(brR.x0[0], float(brR.lam[0])), [br0], 0.02) is None:
                branches.append(brR)
                parents.append(None)
                seeds.append((1, resR))
                cancelled = brR.status == "cancelled"
                if brR.status != "done":
                    problems.append(f"branch 1 (from {vary} = {stop:.10g}) stopped at {vary} = "
                                    f"{float(brR.lam[-1]):.10g}: {brR.message}")
    elif br0.status != "done" or not math.isclose(float(br0.lam[-1]), stop, rel_tol=0, abs_tol=tol_end):
        problems.append(f"branch 0 stopped at {vary} = {float(br0.lam[-1]):.10g}: {br0.message}")
    queue = []
    for num, res0 in seeds:
        Bs = branches[num]
        for bp in res0["bps"]:
            rec = {"branch": num, "index": bp["index"], "lam": bp["lam"], "phi_amp": float(Bs.phi_amp[bp["index"]]),
                   "u_amp": float(Bs.u_amp[bp["index"]]), "depth": 1, "children": [], "note": "", "_bp": bp}
            if any(_bp_close(T, b["_bp"], bp) for b in bps):
                continue
            bps.append(rec)
            queue.append(rec)
    while queue and switch and not cancelled:
        rec = queue.pop(0)
        if rec["depth"] > max_depth:
            rec["note"] = rec["note"] or f"not switched (max_depth = {max_depth})"
            continue
        if rec["note"]:
            continue  # reached from a switched branch: its crossing branch is known
        mirror = _mirror_pitchfork(T, rec["_bp"])
        for side in (+1, -1):
            if side < 0 and mirror and rec["children"]:
                rec["note"] = "side -1 is the mirror image of side +1: (phi, u)(t) -> (-phi, u)(t + T/2)"
                continue
            st = _switch_start(T, rec["_bp"], side, branches[rec["branch"]])
            if st is None:
                problems.append(f"no branch found on side {side:+d} of the BP at {vary} = {rec['lam']:.10g}")
                continue
            z1, t1, J1 = st
            x1, l1 = T.xl(z1)
            dup = _on_branches(T, z1, branches[1:], 0.02)
            if dup is not None:
                rec["note"] = f"side {side:+d} lies on branch {dup + 1}"
                continue
            known = [b["_bp"] for b in bps]
            current[0] = len(branches)
            res = T.run(z1, t1, J1, stop_bps=known, bp_match=lambda a, b: _bp_close(T, a, b))
            B = _branch_result(res, T, vary, p0, model, 1, start, stop)
            num = len(branches)
            branches.append(B)
            parents.append({"branch": rec["branch"], "lam": rec["lam"], "side": side})
            rec["children"].append(num)
            if res["status"] == "cancelled":
                cancelled = True
                break
            if res["status"] not in ("done",):
                problems.append(f"branch {num} stopped at {vary} = {float(B.lam[-1]):.10g}: {B.message}")
            for bp in res["bps"]:
                match = next((b for b in bps if _bp_close(T, b["_bp"], bp)), None)
                if match is not None:
                    match["note"] = match["note"] or f"reached from branch {num}"
                    continue
                new = {"branch": num, "index": bp["index"], "lam": bp["lam"],
                       "phi_amp": float(B.phi_amp[bp["index"]]), "u_amp": float(B.u_amp[bp["index"]]),
                       "depth": rec["depth"] + 1, "children": [], "note": "", "_bp": bp}
                bps.append(new)
                queue.append(new)
    if follow_pd and not cancelled and br0.indices("period-doubling"):
        try:
            B = follow_period_doubled(br0, options=opts, points=points)
            parents.append({"branch": 0, "lam": float(br0.lam[br0.indices("period-doubling")[0]]), "side": 0})
            branches.append(B)
        except ParameterError as exc:
            problems.append(f"no period-doubled branch: {exc}")
    for rec in bps:
        rec.pop("_bp", None)
    status = "cancelled" if cancelled else ("incomplete" if problems else "ok")
    n_bp = len(bps)
    msg = f"{len(branches)} branch{'es' if len(branches) != 1 else ''}, {n_bp} branch point{'s' if n_bp != 1 else ''}"
    if problems:
        msg += "; " + "; ".join(problems)
    return OrbitCurve(vary=vary, start=start, stop=stop, branches=branches, parents=parents, branch_points=bps,
                      status=status, message=msg, points=int(points))
