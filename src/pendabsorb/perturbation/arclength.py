"""Compiled pseudo-arclength continuation of fixed points over tabulated coefficients (resonance
curves, docs/engine.md "Pipeline"), and the properties of every point of a branch: Jacobian,
Routh-Hurwitz verdict (docs/physics.md §7) and steady amplitudes.

This module imports numpy, numba, :mod:`numeric` and :mod:`reconstruct` only.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .numeric import _charpoly4, det_small, mod_jac, mod_rhs, solve_small
from .reconstruct import steady_amplitudes


@njit(cache=True, inline="always")
def _cell(lo, h, lam, ng):
    """Row i and weight w of ``lam`` in a table of ``ng`` rows from ``lo`` in steps ``h`` (clamped)."""
    u = (lam - lo) / h
    i = int(np.floor(u))
    if i < 0:
        i = 0
    if i > ng - 2:
        i = ng - 2
    return i, u - i


@njit(cache=True)
def _interp(tm, tl, lo, h, lam, modc, la, dm, dl):
    i, w = _cell(lo, h, lam, tm.shape[0])
    for k in range(tm.shape[1]):
        modc[k] = (1.0 - w) * tm[i, k] + w * tm[i + 1, k]
        dm[k] = (tm[i + 1, k] - tm[i, k]) / h
    for k in range(2):
        la[k] = (1.0 - w) * tl[i, k] + w * tl[i + 1, k]
        dl[k] = (tl[i + 1, k] - tl[i, k]) / h


@njit(cache=True)
def _resjac(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2):
    for q in range(4):
        x[q] = z[q] * xs
    lam = z[4] * ls
    _interp(tm, tl, lo, h, lam, modc, la, dm, dl)
    mod_rhs(x, modc, amp, mono, la, R)
    mod_jac(x, modc, amp, mono, la, Jx)
    mod_rhs(x, dm, amp, mono, dl, r2)  # the equations are linear in the coefficients
    for i in range(4):
        for q in range(4):
            Jz[i, q] = Jx[i, q] * xs
        Jz[i, 4] = r2[i] * ls


@njit(cache=True)
def _bordered_det(Jz, t, A):
    """det [Jz; t] (5x5): the branch-point test function (changes sign at a simple branch point,
    not at a fold, when the tangent t keeps its orientation)."""
    A[:4, :] = Jz
    A[4, :] = t
    return np.linalg.det(A)


@njit(cache=True)
def _correct_at_fixed_lam(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2):
    """Newton on the four x components of ``z`` with ``z[4]`` (lam) held; True when converged."""
    for _ in range(30):
        _resjac(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
        dx = np.linalg.solve(Jz[:, :4].copy(), -R)
        for q in range(4):
            z[q] += dx[q]
        if np.max(np.abs(dx)) < 1e-12:
            return True
    return False


@njit(cache=True)
def arclength(x0, lam0, lam_end, t0, lam_lo, lam_hi, tm, tl, lo, h, amp, mono, xs, ls, ds, ds_max, ds_min, max_steps,
              cos_turn, stops, stop_r, out_x, out_l, out_fold, out_tau):
    """Keller pseudo-arclength continuation of dB/dt = 0 in (x/xs, lam/ls); returns (points, status).

    Two ways to start:

    * ``t0`` all zero (a seed): ``x0`` is corrected at fixed ``lam0``, the first tangent points
      towards ``lam_end``, and the branch ends at the first crossing of ``lam_end`` or (folded
      back) of ``lam0``;
    * ``t0`` given (scaled tangent, a switched branch): ``(x0, lam0)`` is already on the branch,
      the branch follows ``t0`` and ends at the first crossing of ``lam_lo`` or ``lam_hi``, or when
      it comes within ``stop_r`` (scaled) of a row ``(x, lam)`` of ``stops`` after having left
      the start by more than ``2 stop_r`` -- that row (a known branch point) is then the last point.

    status 0: reached an end, 1: max_steps, 2: step too small, 3: start failed, 4: joined a stop point.
    Step control: grow by 1.3 up to ``ds_max`` after fast Newton convergence, halve after a
    failure or when consecutive tangents turn by more than ``arccos(cos_turn)``.
    Folds: sign change of the lam-component of the unit tangent, flagged at the point nearer the turn.
    ``out_tau`` receives ``det [J; t]`` at every point (see :func:`_bordered_det`).
    """
    nm = tm.shape[1]
    modc = np.empty(nm, dtype=np.complex128)
    dm = np.empty(nm, dtype=np.complex128)
    la = np.empty(2)
    dl = np.empty(2)
    x = np.empty(4)
    Jx = np.empty((4, 4))
    r2 = np.empty(4)
    R = np.empty(4)
    Jz = np.empty((4, 5))
    A = np.zeros((5, 5))
    Ad = np.zeros((5, 5))
    b = np.zeros(5)
    z = np.empty(5)
    dz = np.empty(5)
    tn = np.empty(5)
    W5 = np.empty((5, 6))
    for q in range(4):
        z[q] = x0[q] / xs
    z[4] = lam0 / ls
    seeded = True
    for q in range(5):
        if t0[q] != 0.0:
            seeded = False
    if seeded:
        # corrector at fixed lam0
        ok = _correct_at_fixed_lam(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
        if not ok:
            return 0, 3
    sgn = 1.0 if lam_end > lam0 else -1.0
    _resjac(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
    A[:4, :] = Jz
    b[:] = 0.0
    b[4] = 1.0
    if seeded:
        # initial tangent: [Jz; e5] t = [0; 1]
        A[4, :] = 0.0
        A[4, 4] = 1.0
        t = np.linalg.solve(A, b)
        t /= np.sqrt(np.sum(t * t))
        if t[4] * sgn < 0:
            t = -t
    else:
        t = t0 / np.sqrt(np.sum(t0 * t0))
        A[4, :] = t
        t = np.linalg.solve(A, b)  # the exact tangent at x0, oriented along t0
        t /= np.sqrt(np.sum(t * t))
    n = 0
    for q in range(4):
        out_x[n, q] = z[q] * xs
    out_l[n] = z[4] * ls
    out_fold[n] = False
    out_tau[n] = _bordered_det(Jz, t, Ad)
    n += 1
    status = 1
    zk = z.copy()
    zn = np.empty(5)
    Lend, L0 = lam_end / ls, lam0 / ls
    Llo, Lhi = lam_lo / ls, lam_hi / ls
    ns_ = stops.shape[0]
    zs = np.empty((ns_, 5))
    for k in range(ns_):
        for q in range(4):
            zs[k, q] = stops[k, q] / xs
        zs[k, 4] = stops[k, 4] / ls
    travelled = 0.0
    for _step in range(max_steps):
        conv = False
        its = 0
        while True:
            for q in range(5):
                zn[q] = zk[q] + ds * t[q]
            conv = False
            for its in range(1, 9):  # noqa: B007 (its steers the step size)
                _resjac(zn, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
                A[:4, :] = Jz
                A[4, :] = t
                for q in range(4):
                    b[q] = -R[q]
                s = 0.0
                for q in range(5):
                    s += t[q] * (zn[q] - zk[q])
                b[4] = -(s - ds)
                if solve_small(A, b, dz, W5) == 0.0:
                    break
                for q in range(5):
                    zn[q] += dz[q]
                if np.max(np.abs(dz)) < 1e-11:
                    conv = True
                    break
            if conv:
                break
            ds *= 0.5
            if ds < ds_min:
                return n, 2
        # new tangent, same orientation
        _resjac(zn, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
        A[:4, :] = Jz
        A[4, :] = t
        b[:] = 0.0
        b[4] = 1.0
        if solve_small(A, b, tn, W5) == 0.0:
            ds *= 0.5  # exactly on a branch point: step again, smaller
            if ds < ds_min:
                return n, 2
            continue
        tn /= np.sqrt(np.sum(tn * tn))
        turn = 0.0
        for q in range(5):
            turn += tn[q] * t[q]
        if turn < cos_turn and ds > 4.0 * ds_min:
            ds *= 0.5  # a sharp turn: retry smaller, so peaks and folds stay resolved
            continue
        fold = tn[4] * t[4] < 0
        travelled += ds
        if seeded:
            crossed_end = (zn[4] - Lend) * (zk[4] - Lend) <= 0.0 and zn[4] != zk[4]
            crossed_start = n > 2 and (zn[4] - L0) * (zk[4] - L0) < 0.0
            Lt = Lend if crossed_end else L0
        else:
            crossed_end = (zn[4] - Lhi) * (zk[4] - Lhi) <= 0.0 and zn[4] != zk[4]
            crossed_start = (zn[4] - Llo) * (zk[4] - Llo) <= 0.0 and zn[4] != zk[4]
            Lt = Lhi if crossed_end else Llo
        if crossed_end or crossed_start:
            w = (Lt - zk[4]) / (zn[4] - zk[4])
            for q in range(4):
                z[q] = zk[q] + w * (zn[q] - zk[q])
            z[4] = Lt
            _correct_at_fixed_lam(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
            for q in range(4):
                out_x[n, q] = z[q] * xs
            out_l[n] = z[4] * ls
            out_fold[n] = False
            _resjac(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
            out_tau[n] = _bordered_det(Jz, tn, Ad)
            n += 1
            status = 0
            break
        joined = -1
        if travelled > 2.0 * stop_r:
            for k in range(ns_):
                d2 = 0.0
                for q in range(5):
                    d2 += (zn[q] - zs[k, q]) ** 2
                if d2 < stop_r * stop_r:
                    joined = k
                    break
        if joined >= 0:
            for q in range(4):
                out_x[n, q] = stops[joined, q]
            out_l[n] = stops[joined, 4]
            out_fold[n] = False
            out_tau[n] = 0.0
            n += 1
            status = 4
            break
        for q in range(4):
            out_x[n, q] = zn[q] * xs
        out_l[n] = zn[4] * ls
        out_fold[n] = False
        out_tau[n] = _bordered_det(Jz, tn, Ad)
        if fold:
            # flag whichever of the two points has the smaller |t_lam|
            if abs(tn[4]) < abs(t[4]):
                out_fold[n] = True
            else:
                out_fold[n - 1] = True
        n += 1
        zk[:] = zn
        t[:] = tn
        if its <= 3:
            ds = min(ds * 1.3, ds_max)
        if n >= out_x.shape[0] - 1:
            break
    return n, status


@njit(cache=True)
def branch_properties(xs_, ls_, n, tm, tl, ts, tw, lo, h, amp, mono, svar, smono, sfreq, eps_tab, ns,
                      jac, stable_rh, phi_amp, u_amp):
    """Jacobian, Routh-Hurwitz verdict and half peak-to-peak amplitudes at each branch point.

    The eigenvalues are left to the caller (``numpy.linalg.eigvals`` on the stack ``jac`` runs
    the real LAPACK routine on all points at once, several times faster than a complex
    eigen-solve per point here).
    """
    nm = tm.shape[1]
    nsr = ts.shape[1]
    modc = np.empty(nm, dtype=np.complex128)
    dm = np.empty(nm, dtype=np.complex128)
    la = np.empty(2)
    dl = np.empty(2)
    J = np.empty((4, 4))
    Js = np.empty((4, 4))
    M = np.empty((4, 4))
    T = np.empty((4, 4))
    H = np.empty((4, 4))
    W = np.empty((4, 4))
    c = np.empty(5)
    serc = np.empty(nsr, dtype=np.complex128)
    w = np.empty(4)
    amps = np.empty(4)
    ng = tm.shape[0]
    for p in range(n):
        lam = ls_[p]
        x = xs_[p]
        _interp(tm, tl, lo, h, lam, modc, la, dm, dl)
        mod_jac(x, modc, amp, mono, la, J)
        jac[p] = J
        s = np.max(np.abs(J))
        if s == 0.0:
            s = 1.0
        for i in range(4):
            for q in range(4):
                Js[i, q] = J[i, q] / s
        _charpoly4(Js, c, M, T)  # as charpoly / hurwitz_determinants, without their allocations
        for i in range(4):
            for q in range(4):
                k = 2 * q - i + 1
                H[i, q] = c[k] if 0 <= k <= 4 else 0.0
        rh = c[4] > 1e-13
        for q in range(4):
            rh = rh and det_small(H, q + 1, W) > 1e-13
        stable_rh[p] = rh
        i, wt = _cell(lo, h, lam, ng)
        for k in range(nsr):
            serc[k] = (1.0 - wt) * ts[i, k] + wt * ts[i + 1, k]
        for q in range(4):
            w[q] = (1.0 - wt) * tw[i, q] + wt * tw[i + 1, q]
        e = (1.0 - wt) * eps_tab[i] + wt * eps_tab[i + 1]
        steady_amplitudes(x, la, serc, svar, smono, sfreq, w, ns, amps)
        phi_amp[p] = e * amps[0]
        u_amp[p] = e * amps[2]
