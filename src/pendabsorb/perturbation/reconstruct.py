"""Numba kernels of the reconstituted series: gamma, dgamma/dt, xi, dxi/dt from the amplitudes
(docs/physics.md §5), on a time grid or, at a fixed point, over the steady response's period.

The series sums ``serc_k mono_k(A) exp(i freq_k . w t)`` into the four variables.  This module
imports numpy, numba and :mod:`numeric` only.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .numeric import _mono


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


@njit(cache=True, inline="always")
def _cmul(ar, ai, br, bi):
    """(ar + i ai)(br + i bi) as a (real, imaginary) pair."""
    return ar * br - ai * bi, ar * bi + ai * br


@njit(cache=True, inline="always")
def _products(Tr, Ti, rows, off, nb, Or, Oi):
    """``O[u, i] = prod_b T[b, off + rows[u, b], i]`` for every row u of ``rows`` (complex numbers
    as (real, imaginary) arrays, multiplied as ((T0 T1)(T2 T3)))."""
    for u in range(rows.shape[0]):
        m0 = off + rows[u, 0]
        m1 = off + rows[u, 1]
        m2 = off + rows[u, 2]
        m3 = off + rows[u, 3]
        for i in range(nb):
            xr, xi = _cmul(Tr[0, m0, i], Ti[0, m0, i], Tr[1, m1, i], Ti[1, m1, i])
            yr, yi = _cmul(Tr[2, m2, i], Ti[2, m2, i], Tr[3, m3, i], Ti[3, m3, i])
            Or[u, i], Oi[u, i] = _cmul(xr, xi, yr, yi)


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
        _products(Pr, Pi, umono, 0, nb, Mr, Mi)
        _products(Er, Ei, ufreq, fmax, nb, Fr, Fi)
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
