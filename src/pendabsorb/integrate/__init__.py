"""Compiled adaptive DOP853 integrator with 7th-order dense output; :func:`simulate`.

The kernel is a numba transcription of scipy's ``DOP853`` (``scipy/integrate/_ivp/rk.py``):
the same Butcher tableau (scipy's own coefficient arrays, read at import), the same error norm
(the E5/E3 blend of Hairer's DOP853), the same step-size control (``SAFETY = 0.9``,
``MIN_FACTOR = 0.2``, ``MAX_FACTOR = 10``, no growth right after a rejection) and the same
initial step (``select_initial_step``).  It therefore takes the same steps as
``solve_ivp(method="DOP853")`` and evaluates the same dense interpolant (the three extra
stages ``A[13:]``, ``C[13:]`` and the matrix ``D``) at the output times.

Layers (problem / algorithm / options / result kept apart):

* :func:`integrate_raw` -- low level, for other engineers (shooting, sweeps): model id,
  state, packed parameters and output times in; arrays and integer counts out.  The state
  dimension is ``len(y0)``; the right-hand side is always :func:`pendabsorb.model.equations.rhs`
  dispatched on the integer model id, so variational systems added there (any ``n``) work
  unchanged.
* :class:`SimulationOptions` -- validated, frozen options of a run.
* :func:`simulate` -- the public entry point: a :class:`Parameters` set and a model name
  in, a :class:`Trajectory` (arrays, energy, Cartesian positions, status, counts, the
  parameters and options that made it) out.

No run ends in an exception or a hang: a non-finite state or ``|phi| > PHI_MAX``
(``"diverged"``), a step below ten units in the last place of ``t``
(``"step_size_collapse"``) and the step cap (``"max_steps"``) all stop the run with a status
and a message, and the output is truncated to the samples reached.

This module imports numpy, numba (and scipy's coefficient file) only.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
from dataclasses import asdict, dataclass, field

import numpy as np
from numba import njit

from ..errors import ParameterError
from ..model import equations as models
from ..model.parameters import PHI_MAX, Parameters, _check_model


# ---- scipy's DOP853 coefficients ---------------------------------------------------------
def _load_dop853_coefficients():
    """scipy's ``dop853_coefficients`` module, loaded from its file.

    Importing ``scipy.integrate`` costs ~0.5-0.9 s (it pulls in most of scipy), a large part
    of the 2 s start-up budget of the CLI; the coefficient file itself imports numpy only,
    so it is loaded on its own.  Falls back to the normal import if the layout differs.
    """
    try:
        spec = importlib.util.find_spec("scipy")
        path = os.path.join(os.path.dirname(spec.origin), "integrate", "_ivp", "dop853_coefficients.py")
        fspec = importlib.util.spec_from_file_location("_pendabsorb_dop853_coefficients", path)
        mod = importlib.util.module_from_spec(fspec)
        fspec.loader.exec_module(mod)
        return mod
    except Exception:  # pragma: no cover - unusual scipy layout
        from scipy.integrate._ivp import dop853_coefficients

        return dop853_coefficients


_co = _load_dop853_coefficients()
N_STAGES = int(_co.N_STAGES)  # 12
N_STAGES_EXTENDED = int(_co.N_STAGES_EXTENDED)  # 16
INTERPOLATOR_POWER = int(_co.INTERPOLATOR_POWER)  # 7
A = np.ascontiguousarray(_co.A, dtype=np.float64)  # (16, 16)
B = np.ascontiguousarray(_co.B, dtype=np.float64)  # (12,)
C = np.ascontiguousarray(_co.C, dtype=np.float64)  # (16,)
E3 = np.ascontiguousarray(_co.E3, dtype=np.float64)  # (13,)
E5 = np.ascontiguousarray(_co.E5, dtype=np.float64)  # (13,)
D = np.ascontiguousarray(_co.D, dtype=np.float64)  # (4, 16)
del _co

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
ERROR_EXPONENT = -1.0 / 8.0  # -1/(error_estimator_order + 1), estimator order 7

# status codes of the kernel
ST_SUCCESS, ST_NONFINITE, ST_COLLAPSE, ST_MAX_STEPS, ST_PHI_BOUND, ST_STATE_BOUND = 0, 1, 2, 3, 4, 5
STATUS_NAMES = {ST_SUCCESS: "success", ST_NONFINITE: "diverged", ST_COLLAPSE: "step_size_collapse",
                ST_MAX_STEPS: "max_steps", ST_PHI_BOUND: "diverged", ST_STATE_BOUND: "diverged"}
Y_MAX = 1e12  # |y_i| beyond which a run is declared divergent (nothing here is physical there)
MAX_STEPS_DEFAULT = 10_000_000


# ---- the compiled kernel -----------------------------------------------------------------
@njit(cache=True, inline="always")
def _stages(model, t, y, h, p, K, ytmp, s_from, s_to):
    """Runge-Kutta stages ``K[s_from:s_to]`` of the step ``(t, y, h)`` (main or dense-output ones)."""
    n = y.shape[0]
    for s in range(s_from, s_to):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += K[j, i] * A[s, j]
            ytmp[i] = y[i] + acc * h
        models.rhs(model, t + C[s] * h, ytmp, p, K[s])


@njit(cache=True)
def _dop853_impl(model, y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, h_fixed, Y):
    """DOP853 from ``t_eval[0]`` to ``t_eval[-1]``; dense output written into ``Y``.

    Returns ``(n_out, status, n_steps, n_accepted, n_rejected, n_rhs, t_reached)``.
    ``h_fixed > 0`` switches error control off (constant steps; for order measurements).
    """
    n = y0.shape[0]
    n_eval = t_eval.shape[0]
    t0 = t_eval[0]
    t_bound = t_eval[n_eval - 1]
    K = np.empty((N_STAGES_EXTENDED, n))
    y = y0.copy()
    y_new = np.empty(n)
    ytmp = np.empty(n)
    f = np.empty(n)
    Fd = np.empty((INTERPOLATOR_POWER, n))
    n_rhs = 0
    n_acc = 0
    n_rej = 0
    i_out = 0

    models.rhs(model, t0, y, p, f)
    n_rhs += 1
    for i in range(n):
        if not math.isfinite(y[i]) or not math.isfinite(f[i]):
            return 0, ST_NONFINITE, 0, 0, 0, n_rhs, t0

    # select_initial_step (Hairer, Norsett & Wanner II.4), as scipy does it
    interval = abs(t_bound - t0)
    if h_fixed > 0.0:
        h_abs = h_fixed
    else:
        d0 = 0.0
        d1 = 0.0
        for i in range(n):
            sc = atol + abs(y[i]) * rtol
            d0 += (y[i] / sc) ** 2
            d1 += (f[i] / sc) ** 2
        d0 = math.sqrt(d0 / n)
        d1 = math.sqrt(d1 / n)
        if d0 < 1e-5 or d1 < 1e-5:
            h0 = 1e-6
        else:
            h0 = 0.01 * d0 / d1
        h0 = min(h0, interval)
        for i in range(n):
            ytmp[i] = y[i] + h0 * f[i]
        models.rhs(model, t0 + h0, ytmp, p, y_new)
        n_rhs += 1
        d2 = 0.0
        for i in range(n):
            sc = atol + abs(y[i]) * rtol
            d2 += ((y_new[i] - f[i]) / sc) ** 2
        d2 = math.sqrt(d2 / n) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
        h_abs = min(100.0 * h0, h1, interval)

    t = t0
    status = ST_SUCCESS
    while t < t_bound:
        # scipy: min_step = 10 * |nextafter(t, +inf) - t|
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        t_new = t
        h = 0.0
        while not accepted:
            if h_abs < min_step:
                status = ST_COLLAPSE
                break
            if n_acc + n_rej >= max_steps:
                status = ST_MAX_STEPS
                break
            if h_fixed > 0.0:
                # grid t0 + k h without accumulated round-off; no sliver of a last step
                t_new = t0 + (n_acc + 1) * h_fixed
                if t_new > t_bound - 1e-9 * h_fixed:
                    t_new = t_bound
            else:
                t_new = t + h_abs
                if t_new > t_bound:
                    t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            # the 12 stages and f(t+h, y_new), K[12]
            for i in range(n):
                K[0, i] = f[i]
            _stages(model, t, y, h, p, K, ytmp, 1, N_STAGES)
            for i in range(n):
                acc = 0.0
                for j in range(N_STAGES):
                    acc += K[j, i] * B[j]
                y_new[i] = y[i] + h * acc
            models.rhs(model, t + h, y_new, p, K[N_STAGES])
            n_rhs += N_STAGES
            finite = True
            for i in range(n):
                if not (math.isfinite(y_new[i]) and math.isfinite(K[N_STAGES, i])):
                    finite = False
            if not finite:
                # scipy would shrink h until it collapses; a NaN/inf state is a divergence
                status = ST_NONFINITE
                break
            if h_fixed > 0.0:
                accepted = True
                n_acc += 1
                continue
            err5 = 0.0
            err3 = 0.0
            for i in range(n):
                sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                e5 = 0.0
                e3 = 0.0
                for j in range(N_STAGES + 1):
                    e5 += K[j, i] * E5[j]
                    e3 += K[j, i] * E3[j]
                err5 += (e5 / sc) ** 2
                err3 += (e3 / sc) ** 2
            if err5 == 0.0 and err3 == 0.0:
                error_norm = 0.0
            else:
                error_norm = abs(h) * err5 / math.sqrt((err5 + 0.01 * err3) * n)
            if not math.isfinite(error_norm):
                status = ST_NONFINITE
                break
            if error_norm < 1.0:
                if error_norm == 0.0:
                    factor = MAX_FACTOR
                else:
                    factor = min(MAX_FACTOR, SAFETY * error_norm ** ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
                n_acc += 1
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** ERROR_EXPONENT)
                rejected = True
                n_rej += 1
        if status != ST_SUCCESS:
            break

        # dense output on the accepted step [t, t_new] for every t_eval in (t, t_new]
        # (the first point t0 belongs to the first step, as in solve_ivp)
        if i_out < n_eval and t_eval[i_out] <= t_new:
            _stages(model, t, y, h, p, K, ytmp, N_STAGES + 1, N_STAGES_EXTENDED)
            n_rhs += N_STAGES_EXTENDED - N_STAGES - 1
            for i in range(n):
                dyi = y_new[i] - y[i]
                Fd[0, i] = dyi
                Fd[1, i] = h * K[0, i] - dyi
                Fd[2, i] = 2.0 * dyi - h * (K[N_STAGES, i] + K[0, i])
                for r in range(INTERPOLATOR_POWER - 3):
                    acc = 0.0
                    for j in range(N_STAGES_EXTENDED):
                        acc += D[r, j] * K[j, i]
                    Fd[3 + r, i] = h * acc
            while i_out < n_eval and t_eval[i_out] <= t_new:
                x = (t_eval[i_out] - t) / h
                for i in range(n):
                    v = 0.0
                    for k in range(INTERPOLATOR_POWER):
                        v += Fd[INTERPOLATOR_POWER - 1 - k, i]
                        if k % 2 == 0:
                            v *= x
                        else:
                            v *= 1.0 - x
                    Y[i_out, i] = v + y[i]
                i_out += 1

        t = t_new
        for i in range(n):
            y[i] = y_new[i]
            f[i] = K[N_STAGES, i]
        if abs(y[0]) > phi_max:
            status = ST_PHI_BOUND
            break
        big = False
        for i in range(n):
            if abs(y[i]) > y_max:
                big = True
        if big:
            # a finite-time blow-up (e.g. u running off a softening spring's well) would
            # otherwise shrink h for thousands of steps and end as a step-size collapse
            status = ST_STATE_BOUND
            break
    return i_out, status, n_acc + n_rej, n_acc, n_rej, n_rhs, t


@njit(cache=True)
def _energy_impl(Y, n_out, p, out):
    """``out[k] = models.energy_exact(Y[k], p)`` for the first ``n_out`` rows."""
    for k in range(n_out):
        out[k] = models.energy_exact(Y[k], p)


def guard_numba_cache(dispatchers, dependencies, stamp_name: str) -> bool:
    """Drop the on-disk numba cache of ``dispatchers`` when a dependency's source changed.

    numba stamps a cached function with its *own* file only ("cache invalidation fails to
    recognize changes in symbols defined in a different file", numba's caching notes; numba
    issue 8851, PR 8396 still open): a kernel that
    inlines ``models.rhs`` keeps running the old right-hand side after ``models.py`` changes
    (say, a new variational system) until its own file is touched.  This keeps a hash of the
    ``dependencies`` beside the cache (file ``stamp_name``) and flushes the dispatchers'
    cache indexes when it moves, so the next call recompiles.

    Parameters
    ----------
    dispatchers : sequence of numba dispatchers
        ``@njit(cache=True)`` functions sharing one cache directory.
    dependencies : sequence of str
        Source files whose code those functions inline.
    stamp_name : str
        File name of the stamp inside the cache directory.

    Returns
    -------
    bool
        True when the cache was flushed.
    """
    try:
        h = hashlib.sha256()
        for path in dependencies:
            with open(path, "rb") as fh:
                h.update(fh.read())
        stamp = h.hexdigest()
        cache_dir = dispatchers[0]._cache.cache_path
        stamp_file = os.path.join(cache_dir, stamp_name)
        old = None
        if os.path.exists(stamp_file):
            with open(stamp_file, encoding="ascii") as fh:
                old = fh.read().strip()
        if old == stamp:
            return False
        for d in dispatchers:
            d._cache.flush()
        os.makedirs(cache_dir, exist_ok=True)
        tmp = f"{stamp_file}.{os.getpid()}"
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write(stamp)
        os.replace(tmp, stamp_file)
        return True
    except Exception:  # pragma: no cover - read-only tree: numba then compiles in memory anyway
        return False


guard_numba_cache([_dop853_impl, _energy_impl], [models.__file__], "integrate.models-stamp")


# ---- low-level API -----------------------------------------------------------------------
def _check_tolerances(rtol, atol, max_steps) -> tuple[float, float, int]:
    rtol = _finite("rtol", rtol)
    atol = _finite("atol", atol)
    if not (1e-14 <= rtol <= 1e-2):
        raise ParameterError("rtol", rtol, "1e-14 <= rtol <= 1e-2")
    if not (1e-30 <= atol <= 1.0):  # a subnormal atol underflows the error norm's scale
        raise ParameterError("atol", atol, "1e-30 <= atol <= 1")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)):
        raise ParameterError("max_steps", max_steps, "an integer in [1, 1e9]")
    if not (1 <= int(max_steps) <= 1_000_000_000):
        raise ParameterError("max_steps", max_steps, "an integer in [1, 1e9]")
    return rtol, atol, int(max_steps)


def _finite(name: str, value) -> float:
    if isinstance(value, bool):
        raise ParameterError(name, value, "a finite real number")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: int beyond float range
        raise ParameterError(name, value, "a finite real number") from None
    if not math.isfinite(v):
        raise ParameterError(name, value, "a finite real number")
    return v


def integrate_raw(model_id: int, y0, p, t_eval, rtol: float, atol: float,
                  max_steps: int = MAX_STEPS_DEFAULT, phi_max: float = PHI_MAX, *,
                  y_max: float = Y_MAX, fixed_step: float | None = None):
    """Integrate ``dy/dt = models.rhs(model_id, t, y, p)`` and sample it at ``t_eval``.

    The low-level entry point for other modules (shooting, sweeps): no Parameters object,
    no model names, no copies of the output.

    Parameters
    ----------
    model_id : int
        Model id understood by :func:`pendabsorb.model.equations.rhs` (``models.MODEL_ID[name]``, or
        the ids of variational systems added there).
    y0 : array_like, shape (n,)
        Initial state at ``t_eval[0]``; ``n = len(y0)`` is the state dimension.
    p : ndarray, shape (models.N_PACK,)
        Packed parameters, :func:`pendabsorb.model.equations.pack`.
    t_eval : array_like, shape (k,)
        Non-decreasing output times (s), ``k >= 2``, ``t_eval[-1] > t_eval[0]``; the run
        goes from the first to the last.
    rtol, atol : float
        Relative (in [1e-14, 1e-2]) and absolute (in (0, 1]) tolerance of the local error,
        as in scipy: ``|err_i| <= atol + rtol * max(|y_i|, |y_new_i|)`` in the RMS norm.
    max_steps : int
        Cap on step attempts (accepted + rejected).
    phi_max : float
        The run stops as diverged once ``|y[0]|`` exceeds it (rad); ``inf`` disables it.
    y_max : float
        The run stops as diverged once any ``|y_i|`` exceeds it (default 1e12; pass ``inf``
        for variational states that may legitimately grow that large).
    fixed_step : float, optional
        Constant step ``h`` (s) with error control off (for measuring the method's order).

    Returns
    -------
    Y : ndarray, shape (k, n)
        Dense-output samples; rows ``n_out:`` (not reached) are NaN.
    n_out : int
        Number of samples reached.
    status_code : int
        0 success, 1 non-finite state, 2 step-size collapse, 3 max_steps, 4 ``|phi| >
        phi_max``, 5 ``|y_i| > y_max`` (names in :data:`STATUS_NAMES`).
    n_steps, n_accepted, n_rejected, n_rhs : int
        Step attempts, accepted and rejected steps, RHS evaluations.
    """
    Y, n_out, status, n_steps, n_acc, n_rej, n_rhs, _ = _integrate_checked(
        model_id, y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, fixed_step)
    return Y, n_out, status, n_steps, n_acc, n_rej, n_rhs


def _integrate_checked(model_id, y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, fixed_step):
    rtol, atol, max_steps = _check_tolerances(rtol, atol, max_steps)
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    if y0.ndim != 1 or y0.size == 0:
        raise ParameterError("y0", y0.shape, "a non-empty 1-D state vector")
    if not np.all(np.isfinite(y0)):
        raise ParameterError("y0", y0.tolist(), "finite values")
    p = np.ascontiguousarray(p, dtype=np.float64)
    t_eval = np.ascontiguousarray(t_eval, dtype=np.float64)
    if t_eval.ndim != 1 or t_eval.size < 2:
        raise ParameterError("t_eval", t_eval.shape, "a 1-D array of at least 2 times")
    if not np.all(np.isfinite(t_eval)):
        raise ParameterError("t_eval", "non-finite", "finite times")
    if np.any(np.diff(t_eval) < 0) or not t_eval[-1] > t_eval[0]:
        raise ParameterError("t_eval", "unsorted", "non-decreasing times with t_eval[-1] > t_eval[0]")
    phi_max = float(phi_max)
    if not phi_max > 0:
        raise ParameterError("phi_max", phi_max, "phi_max > 0 rad (inf to disable)")
    y_max = float(y_max)
    if not y_max > 0:
        raise ParameterError("y_max", y_max, "y_max > 0 (inf to disable)")
    h_fixed = 0.0
    if fixed_step is not None:
        h_fixed = _finite("fixed_step", fixed_step)
        if not h_fixed > 0:
            raise ParameterError("fixed_step", fixed_step, "fixed_step > 0 s")
    Y = np.full((t_eval.size, y0.size), np.nan)
    n_out, status, n_steps, n_acc, n_rej, n_rhs, t_reached = _dop853_impl(
        int(model_id), y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, h_fixed, Y)
    return Y, int(n_out), int(status), int(n_steps), int(n_acc), int(n_rej), int(n_rhs), float(t_reached)


def _message(status: int, t_reached: float, t_end: float, n_acc: int, n_rej: int, n_rhs: int,
             max_steps: int, phi_max: float) -> str:
    counts = f"{n_acc} steps accepted, {n_rej} rejected, {n_rhs} RHS evaluations"
    if status == ST_SUCCESS:
        return f"integrated to t = {t_end:g} s ({counts})"
    if status == ST_NONFINITE:
        return (f"diverged near t = {t_reached:.6g} s: the state became non-finite (inf/NaN); "
                f"the motion blew up ({counts})")
    if status == ST_PHI_BOUND:
        return (f"diverged at t = {t_reached:.6g} s: |phi| exceeded {phi_max:g} rad, the pendulum "
                f"is whirling without bound ({counts})")
    if status == ST_STATE_BOUND:
        return (f"diverged at t = {t_reached:.6g} s: a state component exceeded {Y_MAX:g} (the absorber "
                f"left its spring's well or the motion blew up) ({counts})")
    if status == ST_COLLAPSE:
        return (f"step-size collapse at t = {t_reached:.6g} s: the step fell below 10 ulp of t, "
                f"the equations are singular or far too stiff here ({counts})")
    return f"stopped at t = {t_reached:.6g} s after max_steps = {max_steps} step attempts ({counts})"


# ---- options and result ------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationOptions:
    """Options of one run, validated on creation.

    Parameters
    ----------
    t_end : float
        End time (s), ``t_start < t_end <= t_start + 1e7``.
    points : int
        Uniform output samples on ``[t_start, t_end]``, in [2, 10_000_000].
    rtol, atol : float
        Local error tolerances, ``1e-14 <= rtol <= 1e-2``, ``1e-30 <= atol <= 1``.
    max_steps : int
        Cap on step attempts, in [1, 1e9].
    t_start : float
        Start time (s), finite, ``|t_start| <= 1e9`` (a chunked run continues from here).
    """

    t_end: float = 100.0
    points: int = 2001
    rtol: float = 1e-9
    atol: float = 1e-11
    max_steps: int = MAX_STEPS_DEFAULT
    t_start: float = 0.0

    def __post_init__(self):
        t_start = _finite("t_start", self.t_start)
        if abs(t_start) > 1e9:
            raise ParameterError("t_start", self.t_start, "|t_start| <= 1e9 s")
        t_end = _finite("t_end", self.t_end)
        if not (t_end > t_start):
            raise ParameterError("t_end", self.t_end, f"t_end > t_start = {t_start:g} s")
        if t_end - t_start > 1e7:
            raise ParameterError("t_end", self.t_end, f"t_end - t_start <= 1e7 s (t_start = {t_start:g})")
        pts = self.points
        if isinstance(pts, bool) or not isinstance(pts, (int, np.integer)) or not (2 <= pts <= 10_000_000):
            raise ParameterError("points", pts, "an integer in [2, 10000000]")
        rtol, atol, max_steps = _check_tolerances(self.rtol, self.atol, self.max_steps)
        object.__setattr__(self, "t_start", t_start)
        object.__setattr__(self, "t_end", t_end)
        object.__setattr__(self, "points", int(pts))
        object.__setattr__(self, "rtol", rtol)
        object.__setattr__(self, "atol", atol)
        object.__setattr__(self, "max_steps", max_steps)

    def t_eval(self) -> np.ndarray:
        """The uniform output grid ``linspace(t_start, t_end, points)`` (s)."""
        return np.linspace(self.t_start, self.t_end, self.points)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Trajectory:
    """One integrated run of a model: samples, derived quantities, status and provenance.

    Attributes
    ----------
    t : ndarray
        Output times (s), the uniform grid truncated to the samples reached.
    phi, dphi : ndarray
        Pendulum angle (rad) and angular velocity (rad/s).
    u, du : ndarray
        Absorber coordinate (m; the model's own: spring stretch, or offset from equilibrium
        for ``centered``) and its velocity (m/s).
    energy : ndarray or None
        ``T + V`` (J) of the exact model (:func:`pendabsorb.model.equations.energy_exact`, fixed pivot);
        None for the other models.
    positions : dict
        Cartesian positions (m) of pivot, bob and absorber: ``pivot_x, pivot_y, bob_x, bob_y,
        absorber_x, absorber_y`` (x vertical downward).
    status, message : str
        ``"success"``, ``"diverged"``, ``"step_size_collapse"`` or ``"max_steps"``, and a
        human-readable explanation.
    n_steps, n_accepted, n_rejected, n_rhs : int
        Step attempts, accepted and rejected steps, RHS evaluations.
    params : Parameters
    model : str
    options : SimulationOptions
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    u: np.ndarray
    du: np.ndarray
    energy: np.ndarray | None
    positions: dict
    status: str
    message: str
    n_steps: int
    n_accepted: int
    n_rejected: int
    n_rhs: int
    params: Parameters
    model: str
    options: SimulationOptions
    y0: np.ndarray = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def state(self) -> np.ndarray:
        """The last state ``[phi, dphi, u, du]`` reached (to continue a run with ``y0=``)."""
        return np.array([self.phi[-1], self.dphi[-1], self.u[-1], self.du[-1]]) if len(self.t) else self.y0

    def columns(self) -> dict:
        """``{"t", "phi", "dphi", "u", "du"}`` arrays, in this order (the CSV columns)."""
        return {"t": self.t, "phi": self.phi, "dphi": self.dphi, "u": self.u, "du": self.du}

    def summary(self) -> dict:
        """JSON-able description: status, message, counts, model, options, parameters."""
        return {
            "status": self.status, "message": self.message, "success": self.success,
            "samples": int(len(self.t)), "n_steps": self.n_steps, "n_accepted": self.n_accepted,
            "n_rejected": self.n_rejected, "n_rhs": self.n_rhs, "model": self.model,
            "options": self.options.as_dict(), "parameters": self.params.as_dict(),
            "y0": [float(v) for v in self.y0] if self.y0 is not None else None,
        }


def _start_state(params: Parameters, model: str, y0) -> np.ndarray:
    """``y0`` checked as 4 finite floats, or the model's initial state (``u = u_s + u0``) when None."""
    if y0 is None:
        return models.initial_state(params, model)
    y0 = np.array(y0, dtype=np.float64).ravel()
    if y0.shape != (4,) or not np.all(np.isfinite(y0)):
        raise ParameterError("y0", y0.tolist(), "4 finite values [phi, dphi, u, du]")
    return y0


def samples(params: Parameters, model: str, t_eval, y0=None, *, rtol: float = 1e-9, atol: float = 1e-11,
            max_steps: int = MAX_STEPS_DEFAULT):
    """The full equations of ``model`` sampled at ``t_eval``: the lean twin of :func:`simulate`.

    For a consumer that streams a run in chunks (the dashboard's service): the output times are
    taken as given (a slice of the run's grid, not a ``linspace`` rebuilt from its ends) and
    no :class:`Trajectory` is built -- no energy, no Cartesian positions, no copies of the
    columns.  The same kernel, tolerances, checks and messages as :func:`simulate`.

    Parameters
    ----------
    params : Parameters
    model : str
        One of :data:`pendabsorb.model.parameters.MODELS`.
    t_eval : array_like
        Non-decreasing output times (s), at least 2, ``t_eval[-1] > t_eval[0]``; the run starts
        at ``t_eval[0]``.
    y0 : array_like of 4 floats, optional
        State at ``t_eval[0]``; default :func:`pendabsorb.model.equations.initial_state`.
    rtol, atol, max_steps
        As for :func:`simulate`.

    Returns
    -------
    Y : ndarray, shape (n_out, 4)
        ``[phi, dphi, u, du]`` at ``t_eval[:n_out]`` (fewer rows when the run stopped early).
    status : str
        As ``Trajectory.status``.
    message : str
        As ``Trajectory.message``.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    y0 = _start_state(params, model, y0)
    Y, n_out, status, _, n_acc, n_rej, n_rhs, t_reached = _integrate_checked(
        models.MODEL_ID[model], y0, models.pack(params, model), t_eval, rtol, atol, max_steps, PHI_MAX, Y_MAX, None)
    t_end = float(t_eval[-1])
    return (Y[:n_out], STATUS_NAMES[status],
            _message(status, t_reached, t_end, n_acc, n_rej, n_rhs, int(max_steps), PHI_MAX))


def simulate(params: Parameters, *, model: str = "centered", t_end: float = 100.0, points: int = 2001,
             rtol: float = 1e-9, atol: float = 1e-11, max_steps: int = MAX_STEPS_DEFAULT, y0=None,
             t_start: float = 0.0) -> Trajectory:
    """Integrate the full equations of ``model`` with the compiled DOP853.

    Parameters
    ----------
    params : Parameters
        Physical parameters and initial state.
    model : {"printed", "centered", "exact", "linear"}
        Equation set (physics.md section 2).
    t_end, points, rtol, atol, max_steps, t_start
        See :class:`SimulationOptions`.
    y0 : array_like of 4 floats, optional
        State ``[phi, dphi, u, du]`` at ``t_start`` in the model's own coordinates; default
        :func:`pendabsorb.model.equations.initial_state` (``u = u_s + u0``).  Pass ``traj.state`` and
        ``t_start=traj.t[-1]`` to continue a run in chunks.

    Returns
    -------
    Trajectory
        Never raises for a diverging run: see ``status`` and ``message``.

    Raises
    ------
    ParameterError
        For an unknown model, bad options or a bad ``y0``.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    opts = SimulationOptions(t_end=t_end, points=points, rtol=rtol, atol=atol, max_steps=max_steps,
                             t_start=t_start)
    y0 = _start_state(params, model, y0)
    p = models.pack(params, model)
    t_eval = opts.t_eval()
    Y, n_out, status, n_steps, n_acc, n_rej, n_rhs, t_reached = _integrate_checked(
        models.MODEL_ID[model], y0, p, t_eval, opts.rtol, opts.atol, opts.max_steps, PHI_MAX, Y_MAX, None)
    Y = Y[:n_out]
    t = t_eval[:n_out]
    energy = None
    if model == "exact":
        energy = np.empty(n_out)
        _energy_impl(np.ascontiguousarray(Y), n_out, p, energy)
    phi, dphi, u, du = (np.ascontiguousarray(Y[:, k]) for k in range(4))
    return Trajectory(
        t=t, phi=phi, dphi=dphi, u=u, du=du, energy=energy,
        positions=models.positions(t, phi, u, params, model), status=STATUS_NAMES[status],
        message=_message(status, t_reached, opts.t_end, n_acc, n_rej, n_rhs, opts.max_steps, PHI_MAX),
        n_steps=n_steps, n_accepted=n_acc, n_rejected=n_rej, n_rhs=n_rhs, params=params, model=model,
        options=opts, y0=np.array(y0))
