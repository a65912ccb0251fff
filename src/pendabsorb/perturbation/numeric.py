"""Generic numba kernels over the term tables of a derived case (one compiled copy serves all):
the modulation equations, their RK4 flow and fixed points, and small dense algebra.

Modulation equations in the rotating frame ``A_j = B_j exp(i lam_j t)`` (docs/physics.md §5)::

    dB_j/dt = sum_k modc_k B1^p1 conj(B1)^q1 B2^p2 conj(B2)^q2 - i lam_j B_j

(terms of equation ``j = amp_k``), written as a real system in ``x = (Re B1, Im B1, Re B2,
Im B2)``.  The series kernels are in :mod:`reconstruct`, the compiled continuation of
resonance curves in :mod:`arclength`.  This module imports numpy and numba only.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _pw(z, k):
    r = 1.0 + 0.0j
    for _ in range(k):
        r *= z
    return r


@njit(cache=True, inline="always")
def _mono(z, mono, k):
    return (_pw(z[0], mono[k, 0]) * _pw(z[1], mono[k, 1]) * _pw(z[2], mono[k, 2]) * _pw(z[3], mono[k, 3]))


@njit(cache=True, inline="always")
def _m4(z0, z1, z2, z3, mono, k):
    return _pw(z0, mono[k, 0]) * _pw(z1, mono[k, 1]) * _pw(z2, mono[k, 2]) * _pw(z3, mono[k, 3])


@njit(cache=True)
def mod_rhs(x, modc, amp, mono, lam, out):
    """out[:] = real form of dB/dt at x (scalars only: this is the inner loop of RK4 and Newton)."""
    B1 = x[0] + 1j * x[1]
    B2 = x[2] + 1j * x[3]
    c1 = B1.conjugate()
    c2 = B2.conjugate()
    F1 = -1j * lam[0] * B1
    F2 = -1j * lam[1] * B2
    for k in range(modc.shape[0]):
        v = modc[k] * _m4(B1, c1, B2, c2, mono, k)
        if amp[k] == 0:
            F1 += v
        else:
            F2 += v
    out[0], out[1], out[2], out[3] = F1.real, F1.imag, F2.real, F2.imag


@njit(cache=True)
def mod_jac(x, modc, amp, mono, lam, J):
    """J[:, :] = d(real dB/dt)/dx at x (analytic, from the monomial exponents)."""
    z = np.empty(4, dtype=np.complex128)
    B1 = x[0] + 1j * x[1]
    B2 = x[2] + 1j * x[3]
    z[0], z[1], z[2], z[3] = B1, np.conj(B1), B2, np.conj(B2)
    dF = np.zeros((2, 4), dtype=np.complex128)  # d F_j / d (B1, cB1, B2, cB2)
    dF[0, 0] = -1j * lam[0]
    dF[1, 2] = -1j * lam[1]
    for k in range(modc.shape[0]):
        j = amp[k]
        for v in range(4):
            e = mono[k, v]
            if e == 0:
                continue
            d = modc[k] * e
            for w in range(4):
                d *= _pw(z[w], mono[k, w] - (1 if w == v else 0))
            dF[j, v] += d
    for j in range(2):
        for a in range(2):
            dz = dF[j, 2 * a] + dF[j, 2 * a + 1]  # d/dRe
            dy = 1j * (dF[j, 2 * a] - dF[j, 2 * a + 1])  # d/dIm
            J[2 * j, 2 * a] = dz.real
            J[2 * j + 1, 2 * a] = dz.imag
            J[2 * j, 2 * a + 1] = dy.real
            J[2 * j + 1, 2 * a + 1] = dy.imag


@njit(cache=True)
def _rk4_step(x, h, modc, amp, mono, lam, k1, k2, k3, k4, tmp):
    mod_rhs(x, modc, amp, mono, lam, k1)
    for q in range(4):
        tmp[q] = x[q] + 0.5 * h * k1[q]
    mod_rhs(tmp, modc, amp, mono, lam, k2)
    for q in range(4):
        tmp[q] = x[q] + 0.5 * h * k2[q]
    mod_rhs(tmp, modc, amp, mono, lam, k3)
    for q in range(4):
        tmp[q] = x[q] + h * k3[q]
    mod_rhs(tmp, modc, amp, mono, lam, k4)
    for q in range(4):
        x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])


@njit(cache=True)
def integrate_rk4(tgrid, x0, modc, amp, mono, lam, hmax, out):
    """Classical RK4 on [0, tgrid[-1]] in equal steps <= hmax, cubic Hermite onto the output grid.

    The slow flow is smooth on the step scale (h * rate <= 0.01), so the Hermite interpolant
    (values and slopes at both step ends) is as accurate as the steps; returns the step count.
    """
    T = tgrid[tgrid.shape[0] - 1]
    n = max(1, int(np.ceil(T / hmax))) if T > 0 else 1
    h = T / n if T > 0 else 0.0
    xs = np.empty((n + 1, 4))
    fs = np.empty((n + 1, 4))
    x = x0.copy()
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    for q in range(4):
        xs[0, q] = x[q]
    mod_rhs(x, modc, amp, mono, lam, k1)
    for q in range(4):
        fs[0, q] = k1[q]
    for i in range(n):
        _rk4_step(x, h, modc, amp, mono, lam, k1, k2, k3, k4, tmp)
        mod_rhs(x, modc, amp, mono, lam, k1)
        for q in range(4):
            xs[i + 1, q] = x[q]
            fs[i + 1, q] = k1[q]
    for j in range(tgrid.shape[0]):
        tj = tgrid[j]
        if h == 0.0:
            for q in range(4):
                out[j, q] = xs[0, q]
            continue
        i = int(tj / h)
        if i >= n:
            i = n - 1
        s = (tj - i * h) / h
        h00 = (1 + 2 * s) * (1 - s) * (1 - s)
        h10 = s * (1 - s) * (1 - s)
        h01 = s * s * (3 - 2 * s)
        h11 = s * s * (s - 1)
        for q in range(4):
            out[j, q] = h00 * xs[i, q] + h10 * h * fs[i, q] + h01 * xs[i + 1, q] + h11 * h * fs[i + 1, q]
    return n



@njit(cache=True)
def unwrap_rows(ph, r0, r1):
    """``numpy.unwrap`` (period 2 pi) of rows ``r0:r1`` of ``ph``, in place."""
    n = ph.shape[1]
    pi = np.pi
    for r in range(r0, r1):
        corr = 0.0
        prev = ph[r, 0] if n else 0.0
        for i in range(1, n):
            cur = ph[r, i]
            dd = cur - prev
            prev = cur
            ddmod = (dd + pi) % (2.0 * pi) - pi
            if ddmod == -pi and dd > 0:
                ddmod = pi
            if abs(dd) >= pi:
                corr += ddmod - dd
            ph[r, i] = cur + corr


@njit(cache=True)
def _eliminate(W, n, ncol):
    """Gaussian elimination with partial pivoting of the n rows of ``W[:, :ncol]``, in place.

    Returns the determinant of the leading n x n block (0.0 when it is singular: the
    elimination then stops there).  The one elimination behind :func:`solve_small` (ncol = n + 1:
    the right-hand side rides along) and :func:`det_small` (ncol = n).
    """
    det = 1.0
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(W[i, c]) > abs(W[p, c]):
                p = i
        if W[p, c] == 0.0:
            return 0.0
        if p != c:
            det = -det
            for j in range(c, ncol):
                tmp = W[c, j]
                W[c, j] = W[p, j]
                W[p, j] = tmp
        det *= W[c, c]
        for i in range(c + 1, n):
            f = W[i, c] / W[c, c]
            if f != 0.0:
                for j in range(c, ncol):
                    W[i, j] -= f * W[c, j]
    return det


@njit(cache=True)
def solve_small(A, b, out, W):
    """out = A^-1 b by Gaussian elimination with partial pivoting (n <= 5, no allocation: ``W`` is
    an (n, n+1) work array).  Returns the determinant of A (0.0 when A is singular; out is then
    left undefined)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            W[i, j] = A[i, j]
        W[i, n] = b[i]
    det = _eliminate(W, n, n + 1)
    if det == 0.0:
        return 0.0
    for i in range(n - 1, -1, -1):
        acc = W[i, n]
        for j in range(i + 1, n):
            acc -= W[i, j] * out[j]
        out[i] = acc / W[i, i]
    return det


@njit(cache=True)
def det_small(A, m, W):
    """Determinant of the leading m x m block of A (no allocation: ``W`` is at least m x m)."""
    for i in range(m):
        for j in range(m):
            W[i, j] = A[i, j]
    return _eliminate(W, m, m)


@njit(cache=True)
def newton_starts(starts, modc, amp, mono, lam, tol, maxit, out, ok):
    """Newton from each row of ``starts`` on dB/dt = 0; converged roots in ``out``, flags in ``ok``."""
    r = np.empty(4)
    J = np.empty((4, 4))
    W = np.empty((4, 5))
    dx = np.empty(4)
    for s in range(starts.shape[0]):
        x = starts[s].copy()
        ok[s] = False
        for _ in range(maxit):
            mod_rhs(x, modc, amp, mono, lam, r)
            nr = 0.0
            for q in range(4):
                nr = max(nr, abs(r[q]))
            if nr < tol:
                ok[s] = True
                break
            mod_jac(x, modc, amp, mono, lam, J)
            for q in range(4):
                r[q] = -r[q]
            if abs(solve_small(J, r, dx, W)) < 1e-300:
                break
            big = 0.0
            for q in range(4):
                big = max(big, abs(dx[q]))
            if big > 10.0:  # damped step far from a root
                for q in range(4):
                    dx[q] *= 10.0 / big
            for q in range(4):
                x[q] += dx[q]
            if not np.all(np.isfinite(x)):
                break
        for q in range(4):
            out[s, q] = x[q]


@njit(cache=True)
def charpoly(J):
    """Characteristic polynomial coefficients c_1..c_n of J by Faddeev-LeVerrier (no eigenvalues)."""
    n = J.shape[0]
    c = np.zeros(n + 1)
    c[0] = 1.0
    Mk = np.zeros((n, n))
    I = np.eye(n)
    for k in range(1, n + 1):
        Mk = J @ Mk + c[k - 1] * I
        c[k] = -np.trace(J @ Mk) / k
    return c


@njit(cache=True)
def hurwitz_determinants(c):
    """Leading principal minors of the Hurwitz matrix of x^n + c1 x^(n-1) + ... + cn."""
    n = c.shape[0] - 1
    H = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            k = 2 * j - i + 1
            if 0 <= k <= n:
                H[i, j] = c[k]
    d = np.empty(n)
    for k in range(1, n + 1):
        d[k - 1] = np.linalg.det(H[:k, :k].copy())
    return d


@njit(cache=True)
def _charpoly4(J, c, M, T):
    """Faddeev-LeVerrier coefficients of the 4x4 J into c (c[0] = 1), without allocation."""
    n = 4
    c[0] = 1.0
    for i in range(n):
        for j in range(n):
            M[i, j] = 0.0
    for k in range(1, n + 1):
        # M <- J M + c[k-1] I
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for q in range(n):
                    acc += J[i, q] * M[q, j]
                T[i, j] = acc
        for i in range(n):
            for j in range(n):
                M[i, j] = T[i, j] + (c[k - 1] if i == j else 0.0)
        tr = 0.0
        for i in range(n):
            for q in range(n):
                tr += J[i, q] * M[q, i]
        c[k] = -tr / k
