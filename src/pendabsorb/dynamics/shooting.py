"""Shooting for periodic orbits of the full equations, and their Floquet multipliers.

A periodic response to periodic forcing is a fixed point of the period map ``P(x0) = x(T; x0)``
where ``T`` is the forcing period (see :func:`forcing_period`).  Shooting solves
``R(x0, lam) = P(x0; lam) - x0 = 0`` by Newton's method with the exact Jacobian ``dP/dx0 - I``
from the variational equations (``models.rhs`` with ids ``>= models.VARIATIONAL``), integrated
together with the state by the compiled DOP853.  The monodromy matrix ``dP/dx0`` also gives the
Floquet multipliers ``mu``: the orbit is asymptotically stable when all ``|mu| < 1``
(docs/physics.md section 7).  Public names are re-exported by :mod:`pendabsorb.dynamics.orbits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..integrate import integrate_raw
from ..model import equations as models
from ..model.parameters import Parameters, _check_model
from .continuation import ContinuationOptions, newton
from .forcing import _active, linear_response, orbit_stats, params_with, strobe_period

__all__ = ["OrbitOptions", "PeriodicOrbit", "forcing_period", "floquet_multipliers", "format_multipliers",
           "periodic_orbit"]



_I4 = np.eye(4).ravel()  # the variational equations start from the identity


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


def forcing_period(params: Parameters, *, vary: str | None = None, options: OrbitOptions | None = None) -> float:
    """The period T (s) of the forcing a periodic orbit is shot over: :func:`strobe_period` with
    ``strict=True`` and the commensurability test of ``options`` (see there for what raises)."""
    opts = options or OrbitOptions()
    return strobe_period(params, opts.max_denominator, opts.rational_tol, vary=vary, strict=True)[0]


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
