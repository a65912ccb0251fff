"""The low-level entry point :func:`integrate_raw`, the checks of every entry point, the run's messages.

For other modules (shooting, sweeps): an integer model id, a state, packed parameters and output
times in; arrays and integer counts out (docs/engine.md).  This module imports numpy only
(and the compiled kernel).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..model.parameters import PHI_MAX
from .kernel import (
    MAX_STEPS_DEFAULT,
    ST_COLLAPSE,
    ST_NONFINITE,
    ST_PHI_BOUND,
    ST_STATE_BOUND,
    ST_SUCCESS,
    Y_MAX,
    _dop853_impl,
)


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


def check_state(y0) -> np.ndarray:
    """``y0`` as a contiguous non-empty 1-D array of finite floats (else ParameterError("y0"))."""
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    if y0.ndim != 1 or y0.size == 0:
        raise ParameterError("y0", y0.shape, "a non-empty 1-D state vector")
    if not np.all(np.isfinite(y0)):
        raise ParameterError("y0", y0.tolist(), "finite values")
    return y0


def check_times(t_eval, at_least: int = 2) -> np.ndarray:
    """Output times as a contiguous 1-D array: finite, non-decreasing, at least ``at_least`` of them
    (two or more must also span an interval)."""
    t_eval = np.ascontiguousarray(t_eval, dtype=np.float64)
    if t_eval.ndim != 1 or t_eval.size < at_least:
        raise ParameterError("t_eval", t_eval.shape, f"a 1-D array of at least {at_least} times")
    if not np.all(np.isfinite(t_eval)):
        raise ParameterError("t_eval", "non-finite", "finite times")
    if np.any(np.diff(t_eval) < 0) or (at_least >= 2 and not t_eval[-1] > t_eval[0]):
        raise ParameterError("t_eval", "unsorted", "non-decreasing times with t_eval[-1] > t_eval[0]")
    return t_eval


def check_bounds(phi_max, y_max, fixed_step) -> tuple[float, float, float]:
    """``(phi_max, y_max, h_fixed)`` checked; ``h_fixed = 0`` when ``fixed_step`` is None."""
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
    return phi_max, y_max, h_fixed


def _integrate_checked(model_id, y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, fixed_step):
    rtol, atol, max_steps = _check_tolerances(rtol, atol, max_steps)
    y0 = check_state(y0)
    p = np.ascontiguousarray(p, dtype=np.float64)
    t_eval = check_times(t_eval)
    phi_max, y_max, h_fixed = check_bounds(phi_max, y_max, fixed_step)
    Y = np.full((t_eval.size, y0.size), np.nan)
    n_out, status, n_steps, n_acc, n_rej, n_rhs, t_reached = _dop853_impl(
        int(model_id), y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, h_fixed, Y)
    return Y, int(n_out), int(status), int(n_steps), int(n_acc), int(n_rej), int(n_rhs), float(t_reached)


def _message(status: int, t_reached: float, t_end: float, n_acc: int, n_rej: int, n_rhs: int,
             max_steps: int, phi_max: float) -> str:
    counts = f"{n_acc} steps accepted, {n_rej} rejected, {n_rhs} RHS evaluations"
    if status == ST_SUCCESS:
        return f"integrated to t = {t_end:g} s ({counts})"
    at = f"t = {t_reached:.6g} s"
    why = {
        ST_NONFINITE: f"diverged near {at}: the state became non-finite (inf/NaN); the motion blew up",
        ST_PHI_BOUND: f"diverged at {at}: |phi| exceeded {phi_max:g} rad, the pendulum is whirling without bound",
        ST_STATE_BOUND: (f"diverged at {at}: a state component exceeded {Y_MAX:g} (the absorber left its "
                         "spring's well or the motion blew up)"),
        ST_COLLAPSE: (f"step-size collapse at {at}: the step fell below 10 ulp of t, the equations are singular "
                      "or far too stiff here"),
    }.get(status, f"stopped at {at} after max_steps = {max_steps} step attempts")
    return f"{why} ({counts})"
