"""The compiled DOP853 kernel: scipy's method, step by step, resumable between sample chunks.

A numba transcription of scipy's ``DOP853`` (``scipy/integrate/_ivp/rk.py``): the same Butcher
tableau (scipy's own coefficient arrays, read at import), the same error norm (the E5/E3 blend of
Hairer's DOP853), the same step-size control (``SAFETY = 0.9``, ``MIN_FACTOR = 0.2``,
``MAX_FACTOR = 10``, no growth right after a rejection) and the same initial step
(``select_initial_step``).  It therefore takes the same steps as ``solve_ivp(method="DOP853")``
and evaluates the same dense interpolant (the three extra stages ``A[13:]``, ``C[13:]`` and the
matrix ``D``) at the output times (docs/engine.md).

The integrator's state between calls lives in arrays (:func:`new_state`): :func:`_start` fills
it at ``t0``, :func:`_advance` continues it through a chunk of output times and keeps the last
accepted step's interpolant, so a run sampled in chunks takes exactly the steps of one run over
the whole span.  :func:`_dop853_impl` is both in one call.

The right-hand side is :func:`pendabsorb.model.equations.rhs` dispatched on an integer model id
(one compiled kernel serves every model, numba ``cache=True``: DEVELOPERS.md says why).

This module imports numpy, numba (and scipy's coefficient file) only.
"""

from __future__ import annotations

import importlib.util
import math
import os

import numpy as np
from numba import njit

from ..model import equations as models
from .cache_guard import guard_numba_cache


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


# indices of the float and int state arrays of a run in progress
_T, _T_OLD, _H, _H_ABS, _T0, _T_BOUND = range(6)
_N_ACC, _N_REJ, _N_RHS, _STATUS, _HAVE_DENSE = range(5)


def new_state(n: int):
    """Empty state arrays ``(y, f, y_old, Fd, fs, ints)`` of an ``n``-dimensional run."""
    return (np.empty(n), np.empty(n), np.empty(n), np.zeros((INTERPOLATOR_POWER, n)), np.zeros(6),
            np.zeros(5, dtype=np.int64))


@njit(cache=True)
def _start(model, y0, p, t0, t_bound, rtol, atol, h_fixed, y, f, fs, ints):
    """Set the state to ``y0`` at ``t0`` (run to ``t_bound``) with scipy's initial step."""
    n = y0.shape[0]
    ytmp = np.empty(n)
    y_new = np.empty(n)
    for i in range(n):
        y[i] = y0[i]
    ints[:] = 0
    fs[_T] = t0
    fs[_T_OLD] = t0
    fs[_H] = 0.0
    fs[_T0] = t0
    fs[_T_BOUND] = t_bound
    models.rhs(model, t0, y, p, f)
    ints[_N_RHS] = 1
    for i in range(n):
        if not math.isfinite(y[i]) or not math.isfinite(f[i]):
            ints[_STATUS] = ST_NONFINITE
            return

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
        ints[_N_RHS] += 1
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
    fs[_H_ABS] = h_abs


@njit(cache=True)
def _advance(model, p, t_eval, rtol, atol, max_steps, phi_max, y_max, h_fixed, y, f, y_old, Fd, fs, ints, Y):
    """Continue the run through the output times ``t_eval`` (each >= the last one served).

    Writes ``Y[k, :]`` = state at ``t_eval[k]`` (dense output; a time inside the last step taken
    by the previous call is served from its kept interpolant).  Returns the number of rows
    written; the run's status and counts are in ``ints``, its time in ``fs``.
    """
    n = y.shape[0]
    n_eval = t_eval.shape[0]
    K = np.empty((N_STAGES_EXTENDED, n))
    y_new = np.empty(n)
    ytmp = np.empty(n)
    t = fs[_T]
    t_old = fs[_T_OLD]
    h = fs[_H]
    h_abs = fs[_H_ABS]
    t0 = fs[_T0]
    t_bound = fs[_T_BOUND]
    n_acc = ints[_N_ACC]
    n_rej = ints[_N_REJ]
    n_rhs = ints[_N_RHS]
    status = ints[_STATUS]
    have_dense = ints[_HAVE_DENSE]
    i_out = 0
    while i_out < n_eval:
        te = t_eval[i_out]
        if have_dense == 1 and te <= t:
            # dense output on the last accepted step [t_old, t]; the start t0 belongs to the first
            # step, as in solve_ivp (so a run that fails its first step has no sample at all)
            x = (te - t_old) / h
            for i in range(n):
                v = 0.0
                for k in range(INTERPOLATOR_POWER):
                    v += Fd[INTERPOLATOR_POWER - 1 - k, i]
                    if k % 2 == 0:
                        v *= x
                    else:
                        v *= 1.0 - x
                Y[i_out, i] = v + y_old[i]
            i_out += 1
            continue
        if status != ST_SUCCESS or not t < t_bound:
            break
        # scipy: min_step = 10 * |nextafter(t, +inf) - t|
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        t_new = t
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

        # the interpolant of the accepted step [t, t_new], when an output time falls in it
        have_dense = 0
        if t_eval[i_out] <= t_new:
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
            have_dense = 1
        t_old = t
        t = t_new
        for i in range(n):
            y_old[i] = y[i]
            y[i] = y_new[i]
            f[i] = K[N_STAGES, i]
        if abs(y[0]) > phi_max:
            status = ST_PHI_BOUND
            continue  # the output times inside this step are still served
        for i in range(n):
            if abs(y[i]) > y_max:
                # a finite-time blow-up (e.g. u running off a softening spring's well) would
                # otherwise shrink h for thousands of steps and end as a step-size collapse
                status = ST_STATE_BOUND
    fs[_T] = t
    fs[_T_OLD] = t_old
    fs[_H] = h
    fs[_H_ABS] = h_abs
    ints[_N_ACC] = n_acc
    ints[_N_REJ] = n_rej
    ints[_N_RHS] = n_rhs
    ints[_STATUS] = status
    ints[_HAVE_DENSE] = have_dense
    return i_out


@njit(cache=True)
def _dop853_impl(model, y0, p, t_eval, rtol, atol, max_steps, phi_max, y_max, h_fixed, Y):
    """DOP853 from ``t_eval[0]`` to ``t_eval[-1]``; dense output written into ``Y``.

    Returns ``(n_out, status, n_steps, n_accepted, n_rejected, n_rhs, t_reached)``.
    ``h_fixed > 0`` switches error control off (constant steps; for order measurements).
    """
    n = y0.shape[0]
    y = np.empty(n)
    f = np.empty(n)
    y_old = np.empty(n)
    Fd = np.zeros((INTERPOLATOR_POWER, n))
    fs = np.zeros(6)
    ints = np.zeros(5, dtype=np.int64)
    _start(model, y0, p, t_eval[0], t_eval[t_eval.shape[0] - 1], rtol, atol, h_fixed, y, f, fs, ints)
    n_out = _advance(model, p, t_eval, rtol, atol, max_steps, phi_max, y_max, h_fixed, y, f, y_old, Fd, fs, ints, Y)
    n_acc = ints[_N_ACC]
    n_rej = ints[_N_REJ]
    return n_out, ints[_STATUS], n_acc + n_rej, n_acc, n_rej, ints[_N_RHS], fs[_T]


@njit(cache=True)
def _energy_impl(Y, n_out, p, out):
    """``out[k] = models.energy_exact(Y[k], p)`` for the first ``n_out`` rows."""
    for k in range(n_out):
        out[k] = models.energy_exact(Y[k], p)


# the kernels inline models.rhs: recompile them when models.py changes (see guard_numba_cache)
guard_numba_cache([_start, _advance, _dop853_impl, _energy_impl], [models.__file__], "integrate.models-stamp")
