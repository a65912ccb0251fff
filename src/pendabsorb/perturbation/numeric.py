"""Generic numba kernels over the term tables of a derived case (one compiled copy serves all).

Modulation equations in the rotating frame ``A_j = B_j exp(i lam_j t)``::

    dB_j/dt = sum_k modc_k B1^p1 conj(B1)^q1 B2^p2 conj(B2)^q2 - i lam_j B_j

(terms of equation ``j = amp_k``), written as a real system in ``x = (Re B1, Im B1, Re B2,
Im B2)``.  The reconstructed series sums ``serc_k mono_k(A) exp(i freq_k . w t)`` into
gamma, dgamma/dt, xi, dxi/dt.  This module imports numpy and numba only.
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


@njit(cache=True, inline="always")
def _powers(z, out, row):
    out[row, 0] = 1.0
    for e in range(1, out.shape[1]):
        out[row, e] = out[row, e - 1] * z


@njit(cache=True)
def reconstruct(t, xB, lam, serc, var, mono, freq, w, out):
    """out[v, i] = sum of the series terms of variable v at t[i] (A = B exp(i lam t)).

    Per time: power tables of A1, conj A1, A2, conj A2 and of exp(i k w_b t), k = -f..f, for the
    four base frequencies; each term is then a branch-free product of eight table entries.
    """
    nt = t.shape[0]
    nk = serc.shape[0]
    pmax = 1
    fmax = 1
    for k in range(nk):
        for q in range(4):
            pmax = max(pmax, mono[k, q])
            fmax = max(fmax, abs(freq[k, q]))
    P = np.empty((4, pmax + 1), dtype=np.complex128)
    E = np.empty((4, 2 * fmax + 1), dtype=np.complex128)
    fi = freq + fmax  # column of exp(i f w_b t) in E
    for i in range(nt):
        ti = t[i]
        A1 = (xB[i, 0] + 1j * xB[i, 1]) * np.exp(1j * lam[0] * ti)
        A2 = (xB[i, 2] + 1j * xB[i, 3]) * np.exp(1j * lam[1] * ti)
        _powers(A1, P, 0)
        _powers(A1.conjugate(), P, 1)
        _powers(A2, P, 2)
        _powers(A2.conjugate(), P, 3)
        for b in range(4):
            eb = np.exp(1j * w[b] * ti)
            E[b, fmax] = 1.0
            for e in range(1, fmax + 1):
                E[b, fmax + e] = E[b, fmax + e - 1] * eb
                E[b, fmax - e] = E[b, fmax + e].conjugate()
        o0 = 0.0
        o1 = 0.0
        o2 = 0.0
        o3 = 0.0
        for k in range(nk):
            val = (serc[k] * (P[0, mono[k, 0]] * P[1, mono[k, 1]]) * (P[2, mono[k, 2]] * P[3, mono[k, 3]])
                   * (E[0, fi[k, 0]] * E[1, fi[k, 1]]) * (E[2, fi[k, 2]] * E[3, fi[k, 3]]))
            v = var[k]
            if v == 0:
                o0 += val.real
            elif v == 1:
                o1 += val.real
            elif v == 2:
                o2 += val.real
            else:
                o3 += val.real
        out[0, i] = o0
        out[1, i] = o1
        out[2, i] = o2
        out[3, i] = o3


@njit(cache=True)
def reconstruct_tables(t, xB, lam, serc, var, umono, mi, ufreq, fi, w, out, polar):
    """Like :func:`reconstruct`, over tables of the distinct monomials and frequency vectors.

    ``umono``/``ufreq`` hold the distinct rows of the terms' monomials and frequency vectors,
    ``mi``/``fi`` each term's row in them: per time every distinct monomial and exponential
    product is formed once and each term costs one complex product and a real part; samples
    are processed in blocks, real and imaginary parts in separate arrays (vectorised loops).  Factors
    that are exactly 1 are not formed: ``exp(i lam_j t)`` when ``lam_j == 0`` and
    ``exp(i w_b t)`` when ``w_b == 0`` (a base frequency equal to an earlier one reuses its
    exponential).  Pointwise in ``t``: any slice of the grid gives the same values as the whole.

    ``polar`` of shape (4, len(t)) also receives ``2|A_1|, 2|A_2|, arg A_1, arg A_2`` (the
    phases wrapped, see :func:`unwrap_rows`); of shape (2, len(t)) only the amplitudes; of
    shape (0, 0) nothing.
    """
    nt = t.shape[0]
    nk = serc.shape[0]
    nm = umono.shape[0]
    nf = ufreq.shape[0]
    NB = max(1, min(256, nt))  # a block of samples: the tables of one block stay in L1
    pmax = 1
    fmax = 1
    for u in range(nm):
        for q in range(4):
            pmax = max(pmax, umono[u, q])
    for u in range(nf):
        for q in range(4):
            fmax = max(fmax, abs(ufreq[u, q]))
    used = np.zeros(4, dtype=np.bool_)
    for u in range(nf):
        for q in range(4):
            if ufreq[u, q] != 0:
                used[q] = True
    same = np.empty(4, dtype=np.int64)  # -1: own exponential; -2: w == 0 (all ones); else an earlier base
    for b in range(4):
        same[b] = -1
        if w[b] == 0.0:
            same[b] = -2
        else:
            for c in range(b):
                if w[c] == w[b] and used[c]:
                    same[b] = c
                    break
    ne = 2 * fmax + 1
    # real and imaginary parts apart, samples last: the loops over a block vectorise
    Pr = np.ones((4, pmax + 1, NB))  # powers of A1, conj A1, A2, conj A2
    Pi = np.zeros((4, pmax + 1, NB))
    Er = np.ones((4, ne, NB))  # exp(i e w_b t), e = -fmax..fmax
    Ei = np.zeros((4, ne, NB))
    Mr = np.empty((nm, NB))  # distinct monomials
    Mi = np.empty((nm, NB))
    Fr = np.empty((nf, NB))  # distinct frequency products
    Fi = np.empty((nf, NB))
    acc = np.empty((4, NB))
    npol = polar.shape[0]
    for b0 in range(0, nt, NB):
        nb = min(NB, nt - b0)
        for i in range(nb):
            ti = t[b0 + i]
            A1 = complex(xB[b0 + i, 0], xB[b0 + i, 1])
            if lam[0] != 0.0:
                A1 = A1 * np.exp(1j * lam[0] * ti)
            A2 = complex(xB[b0 + i, 2], xB[b0 + i, 3])
            if lam[1] != 0.0:
                A2 = A2 * np.exp(1j * lam[1] * ti)
            if npol >= 2:
                polar[0, b0 + i] = 2.0 * abs(A1)
                polar[1, b0 + i] = 2.0 * abs(A2)
                if npol >= 4:
                    polar[2, b0 + i] = np.arctan2(A1.imag, A1.real)
                    polar[3, b0 + i] = np.arctan2(A2.imag, A2.real)
            Pr[0, 1, i] = A1.real
            Pi[0, 1, i] = A1.imag
            Pr[1, 1, i] = A1.real
            Pi[1, 1, i] = -A1.imag
            Pr[2, 1, i] = A2.real
            Pi[2, 1, i] = A2.imag
            Pr[3, 1, i] = A2.real
            Pi[3, 1, i] = -A2.imag
            for b in range(4):
                if not used[b] or same[b] != -1:
                    continue
                eb = np.exp(1j * w[b] * ti)
                Er[b, fmax + 1, i] = eb.real
                Ei[b, fmax + 1, i] = eb.imag
        for q in range(4):
            for e in range(2, pmax + 1):
                for i in range(nb):
                    ar = Pr[q, e - 1, i]
                    ai = Pi[q, e - 1, i]
                    br = Pr[q, 1, i]
                    bi = Pi[q, 1, i]
                    Pr[q, e, i] = ar * br - ai * bi
                    Pi[q, e, i] = ar * bi + ai * br
        for b in range(4):
            if not used[b] or same[b] == -2:
                continue
            if same[b] >= 0:
                for e in range(ne):
                    for i in range(nb):
                        Er[b, e, i] = Er[same[b], e, i]
                        Ei[b, e, i] = Ei[same[b], e, i]
                continue
            for e in range(1, fmax + 1):
                for i in range(nb):
                    if e > 1:
                        ar = Er[b, fmax + e - 1, i]
                        ai = Ei[b, fmax + e - 1, i]
                        br = Er[b, fmax + 1, i]
                        bi = Ei[b, fmax + 1, i]
                        Er[b, fmax + e, i] = ar * br - ai * bi
                        Ei[b, fmax + e, i] = ar * bi + ai * br
                    Er[b, fmax - e, i] = Er[b, fmax + e, i]
                    Ei[b, fmax - e, i] = -Ei[b, fmax + e, i]
        for u in range(nm):
            m0 = umono[u, 0]
            m1 = umono[u, 1]
            m2 = umono[u, 2]
            m3 = umono[u, 3]
            for i in range(nb):
                ar = Pr[0, m0, i]
                ai = Pi[0, m0, i]
                br = Pr[1, m1, i]
                bi = Pi[1, m1, i]
                xr = ar * br - ai * bi
                xi = ar * bi + ai * br
                ar = Pr[2, m2, i]
                ai = Pi[2, m2, i]
                br = Pr[3, m3, i]
                bi = Pi[3, m3, i]
                yr = ar * br - ai * bi
                yi = ar * bi + ai * br
                Mr[u, i] = xr * yr - xi * yi
                Mi[u, i] = xr * yi + xi * yr
        for u in range(nf):
            m0 = fmax + ufreq[u, 0]
            m1 = fmax + ufreq[u, 1]
            m2 = fmax + ufreq[u, 2]
            m3 = fmax + ufreq[u, 3]
            for i in range(nb):
                ar = Er[0, m0, i]
                ai = Ei[0, m0, i]
                br = Er[1, m1, i]
                bi = Ei[1, m1, i]
                xr = ar * br - ai * bi
                xi = ar * bi + ai * br
                ar = Er[2, m2, i]
                ai = Ei[2, m2, i]
                br = Er[3, m3, i]
                bi = Ei[3, m3, i]
                yr = ar * br - ai * bi
                yi = ar * bi + ai * br
                Fr[u, i] = xr * yr - xi * yi
                Fi[u, i] = xr * yi + xi * yr
        for v in range(4):
            for i in range(nb):
                acc[v, i] = 0.0
        for k in range(nk):
            sr = serc[k].real
            si = serc[k].imag
            m = mi[k]
            f = fi[k]
            v = var[k]
            for i in range(nb):
                cr = sr * Mr[m, i] - si * Mi[m, i]
                ci = sr * Mi[m, i] + si * Mr[m, i]
                acc[v, i] += cr * Fr[f, i] - ci * Fi[f, i]
        for v in range(4):
            for i in range(nb):
                out[v, b0 + i] = acc[v, i]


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
def solve_small(A, b, out, W):
    """out = A^-1 b by Gaussian elimination with partial pivoting (n <= 5, no allocation: ``W`` is
    an (n, n+1) work array).  Returns the determinant of A (0.0 when A is singular; out is then
    left undefined)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            W[i, j] = A[i, j]
        W[i, n] = b[i]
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
            for j in range(c, n + 1):
                tmp = W[c, j]
                W[c, j] = W[p, j]
                W[p, j] = tmp
        det *= W[c, c]
        for i in range(c + 1, n):
            f = W[i, c] / W[c, c]
            if f != 0.0:
                for j in range(c, n + 1):
                    W[i, j] -= f * W[c, j]
    for i in range(n - 1, -1, -1):
        acc = W[i, n]
        for j in range(i + 1, n):
            acc -= W[i, j] * out[j]
        out[i] = acc / W[i, i]
    return det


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
def steady_half_ptp(x, lam, serc, var, mono, freq, w, T, ns, out):
    """Half peak-to-peak over [0, T) of each reconstructed variable at a fixed point x.

    With B fixed, every term is a constant times exp(i (freq.w + (p-q).lam) t), so each term costs
    one exp and a complex rotation per sample; the extremum is refined by a parabola.
    """
    z = np.empty(4, dtype=np.complex128)
    z[0] = x[0] + 1j * x[1]
    z[1] = np.conj(z[0])
    z[2] = x[2] + 1j * x[3]
    z[3] = np.conj(z[2])
    nk = serc.shape[0]
    sig = np.zeros((4, ns))
    dt = T / ns
    for k in range(nk):
        c = serc[k] * _mono(z, mono, k)
        if c == 0:
            continue
        om = (freq[k, 0] * w[0] + freq[k, 1] * w[1] + freq[k, 2] * w[2] + freq[k, 3] * w[3]
              + (mono[k, 0] - mono[k, 1]) * lam[0] + (mono[k, 2] - mono[k, 3]) * lam[1])
        rot = np.exp(1j * om * dt)
        v = var[k]
        for i in range(ns):
            sig[v, i] += c.real
            c *= rot
    for v in range(4):
        imax = 0
        imin = 0
        for i in range(ns):
            if sig[v, i] > sig[v, imax]:
                imax = i
            if sig[v, i] < sig[v, imin]:
                imin = i
        ext = np.empty(2)
        for q in range(2):
            i0 = imax if q == 0 else imin
            a = sig[v, (i0 - 1) % ns]
            b = sig[v, i0]
            c2 = sig[v, (i0 + 1) % ns]
            den = a - 2.0 * b + c2
            ext[q] = b - 0.125 * (c2 - a) * (c2 - a) / den if den != 0.0 else b
        out[v] = 0.5 * (ext[0] - ext[1])


# ------------------------------------------------------------------------------------------
# compiled pseudo-arclength continuation over tabulated coefficients (resonance curves)
@njit(cache=True)
def _interp(tm, tl, lo, h, lam, modc, la, dm, dl):
    ng = tm.shape[0]
    u = (lam - lo) / h
    i = int(np.floor(u))
    if i < 0:
        i = 0
    if i > ng - 2:
        i = ng - 2
    w = u - i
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
        ok = False
        for _ in range(30):
            _resjac(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
            dx = np.linalg.solve(Jz[:, :4].copy(), -R)
            for q in range(4):
                z[q] += dx[q]
            if np.max(np.abs(dx)) < 1e-12:
                ok = True
                break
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
            for _ in range(30):
                _resjac(z, xs, ls, tm, tl, lo, h, amp, mono, R, Jz, modc, la, dm, dl, x, Jx, r2)
                dx = np.linalg.solve(Jz[:, :4].copy(), -R)
                for q in range(4):
                    z[q] += dx[q]
                if np.max(np.abs(dx)) < 1e-12:
                    break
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
def common_period(x, la, serc, mono, freq, w, qmax):
    """Common period of the steady response at the fixed point x, in periods of its slowest generator.

    Every series term oscillates at ``(p1-q1) nu1 + (p2-q2) nu2 + n3 Omega + n4 Omega1`` with
    ``nu_j = omega_j + lam_j``; the generators are those of the four that a non-zero term uses.
    Each generator's ratio to the slowest one is matched by a fraction p/q with q <= qmax; the
    response repeats after lcm(q) periods of the slowest.  Returns (T, periods); periods = -1 when
    some ratio is not such a fraction (quasi-periodic response: the caller reads a long window).
    """
    z = np.empty(4, dtype=np.complex128)
    z[0] = x[0] + 1j * x[1]
    z[1] = np.conj(z[0])
    z[2] = x[2] + 1j * x[3]
    z[3] = np.conj(z[2])
    g = np.empty(4)
    g[0] = abs(w[0] + la[0])
    g[1] = abs(w[1] + la[1])
    g[2] = abs(w[2])
    g[3] = abs(w[3])
    cmax = 0.0
    nk = serc.shape[0]
    for k in range(nk):
        cmax = max(cmax, abs(serc[k] * _mono(z, mono, k)))
    used = np.zeros(4, dtype=np.bool_)
    for k in range(nk):
        if abs(serc[k] * _mono(z, mono, k)) <= 1e-12 * cmax:
            continue
        if mono[k, 0] != mono[k, 1]:
            used[0] = True
        if mono[k, 2] != mono[k, 3]:
            used[1] = True
        if freq[k, 2] != 0:
            used[2] = True
        if freq[k, 3] != 0:
            used[3] = True
    f0 = 1e300
    for b in range(4):
        if used[b] and g[b] > 1e-9 and g[b] < f0:
            f0 = g[b]
    if f0 == 1e300:
        f0 = w[0]
        return 2 * np.pi / f0, 1
    m = 1
    for b in range(4):
        if not used[b] or g[b] <= 1e-9:
            continue
        r = g[b] / f0
        qb = 0
        for q in range(1, qmax + 1):
            pq = r * q
            if abs(pq - np.round(pq)) <= 1e-9 * max(1.0, pq):
                qb = q
                break
        if qb == 0:
            return 2 * np.pi / f0, -1
        # lcm(m, qb)
        a_, b_ = m, qb
        while b_:
            a_, b_ = b_, a_ % b_
        m = m * qb // a_
    return 2 * np.pi * m / f0, m


MAX_DENOMINATOR = 12
"""Largest denominator of a frequency ratio taken as rational (as :func:`pendabsorb.dynamics.sweeps.strobe_period`)."""
LONG_WINDOW = 12
"""Periods of the slowest generator read when the drive frequencies are not commensurate."""


@njit(cache=True)
def steady_amplitudes(x, la, serc, var, mono, freq, w, ns, out):
    """Half peak-to-peak over the common period (``ns`` samples per period of the slowest generator)."""
    T, m = common_period(x, la, serc, mono, freq, w, MAX_DENOMINATOR)
    if m < 0:
        m = LONG_WINDOW
        T = T * m
    steady_half_ptp(x, la, serc, var, mono, freq, w, T, ns * m, out)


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


@njit(cache=True)
def _det_small(A, m, W):
    """Determinant of the leading m x m block of A (Gaussian elimination, partial pivoting, no allocation)."""
    for i in range(m):
        for j in range(m):
            W[i, j] = A[i, j]
    det = 1.0
    for col in range(m):
        p = col
        for i in range(col + 1, m):
            if abs(W[i, col]) > abs(W[p, col]):
                p = i
        if W[p, col] == 0.0:
            return 0.0
        if p != col:
            det = -det
            for j in range(col, m):
                tmp = W[col, j]
                W[col, j] = W[p, j]
                W[p, j] = tmp
        det *= W[col, col]
        for i in range(col + 1, m):
            f = W[i, col] / W[col, col]
            for j in range(col, m):
                W[i, j] -= f * W[col, j]
    return det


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
            rh = rh and _det_small(H, q + 1, W) > 1e-13
        stable_rh[p] = rh
        u = (lam - lo) / h
        i = int(np.floor(u))
        if i < 0:
            i = 0
        if i > ng - 2:
            i = ng - 2
        wt = u - i
        for k in range(nsr):
            serc[k] = (1.0 - wt) * ts[i, k] + wt * ts[i + 1, k]
        for q in range(4):
            w[q] = (1.0 - wt) * tw[i, q] + wt * tw[i + 1, q]
        e = (1.0 - wt) * eps_tab[i] + wt * eps_tab[i + 1]
        steady_amplitudes(x, la, serc, svar, smono, sfreq, w, ns, amps)
        phi_amp[p] = e * amps[0]
        u_amp[p] = e * amps[2]
