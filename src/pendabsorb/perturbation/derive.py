"""Symbolic derivation: Taylor expansion of a model and multiple scales of order N (3 by default).

Pipeline (docs/physics.md §4-5, docs/engine.md "Pipeline"), all in sympy, no hand-typed coefficient:

1. :func:`expand_model` takes ``symbolic.residuals(model)``, solves the (u-dependent) inertia
   out of the accelerations, substitutes ``phi = eps G``, ``u = u_s + eps X``, ``c_j = eps^2
   c_j_hat``, ``f = eps^3 f_hat``, ``a = eps^3 a_hat``, ``b = eps^3 b_hat`` (the default
   ``ordering``; any exponent per parameter otherwise) and returns, for order N,

       G'' + omega1^2 G = eps P1 + ... + eps^(N-1) P_(N-1),   X'' + omega2^2 X = eps Q1 + ...,

   with P, Q polynomials in ``G, G', X, X'`` and ``cos/sin`` of ``Omega t`` and ``Omega1 t``.
   Every distinct coefficient becomes a symbol ``k_i`` whose formula in the physical inputs is
   kept (so the harmonic algebra stays small and the numeric code evaluates ``k_i`` once).
2. :func:`derive` runs the harmonic algebra: series of terms
   ``c * A1^p1 conj(A1)^q1 A2^p2 conj(A2)^q2 * exp(i n.w T0) * exp(i m.w t)`` with ``n`` the
   fast and ``m`` the slow (detuning) frequency vector over ``w = (omega1, omega2, Omega,
   Omega1)``.  ``D0`` multiplies by ``i n.w``; ``D1, D2`` differentiate the amplitudes with the
   solvability results and the slow factors with their detunings.  Secular terms (those whose
   fast frequency reduces, under the relations, to the oscillator's own) go to ``D_k A_j``;
   the others get ``coefficient * iD`` with ``iD = 1/(omega_j^2 - nu^2)`` kept as a symbol so
   the numeric side can refuse a small divisor instead of dividing by it.  Order N solves the
   orders eps .. eps^(N-1) (``D_1 A_j .. D_(N-1) A_j``); :func:`nonuniform` refuses an
   ordering whose lowest solvability condition for an amplitude holds drive terms only.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import cache

import sympy as sp

from ..model import symbolic as S
from . import sets
from .keys import DEFAULT_ORDERING, ORDER_NAMES

eps = sp.Symbol("epsilon", positive=True)
G, dG, X, dX = sp.symbols("G dG X dX", real=True)
cW, sW, cW1, sW1 = sp.symbols("cW sW cW1 sW1", real=True)
us = sp.Symbol("u_s", positive=True)
c1h, c2h, fh, ah, bh = sp.symbols("c1_hat c2_hat f_hat a_hat b_hat", real=True)
w1, w2, WW, WW1 = sp.symbols("omega1 omega2 Omega Omega1", positive=True)
FREQ_SYMBOLS = (w1, w2, WW, WW1)
SIGMAS = {n: sp.Symbol(n, real=True) for n in sets.DETUNINGS}

# numeric inputs of every generated case, in this order
INPUT_NAMES = ("M", "m", "ell", "ell0", "g", "k1", "k2", "u_s", "c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat",
               "Omega", "Omega1", "eps")
INPUT_SYMBOLS = (S.M, S.m, S.ell, S.ell0, S.g, S.k1, S.k2, us, c1h, c2h, fh, ah, bh, S.Omega, S.Omega1, eps)

MST_MODELS = ("printed", "centered", "exact")


def _trunc(expr, order):
    """Terms of ``expr`` (a polynomial in eps) up to ``eps**order``, as a list of coefficients."""
    out = [sp.Integer(0)] * (order + 1)
    for (k,), c in _collect(expr, (eps,)).items():
        if k <= order:
            out[k] += c
    return out


def _collect(expr, gens):
    """Expanded polynomial ``expr`` in ``gens`` -> {exponent tuple: coefficient} (no Poly domain work)."""
    out = {}
    for term in sp.Add.make_args(sp.expand(expr)):
        if term == 0:
            continue
        mon = [0] * len(gens)
        rest = []
        for f_ in sp.Mul.make_args(term):
            b, e = f_.as_base_exp()
            if b in gens:
                mon[gens.index(b)] += int(e)
            else:
                rest.append(f_)
        k = tuple(mon)
        out[k] = out.get(k, 0) + sp.Mul(*rest)
    return out


def _is_zero(expr) -> bool:
    """Numerical zero test at two random points (exact simplification is far too slow here)."""
    import random

    expr = sp.sympify(expr)
    if expr == 0:
        return True
    syms = sorted(expr.free_symbols, key=str)
    rng = random.Random(1)
    for _ in range(2):
        # 50-digit Floats put in place: sympy's arithmetic folds them as the tree is rebuilt,
        # many times faster than evalf(subs=...) on the large coefficients of orders 4 and 5
        vals = {s_: sp.Float(rng.uniform(0.5, 2.0), 50) for s_ in syms}
        v = expr.xreplace(vals)
        if abs(complex(v if v.is_Number else v.evalf(50))) > 1e-20:
            return False
    return True


@dataclass
class Expansion:
    """Normalised, scaled equations of one model (see module docstring)."""

    model: str
    w1sq: sp.Expr
    w2sq: sp.Expr
    P: list  # [P1, P2] polynomials in G, dG, X, dX, cW, sW, cW1, sW1 with k symbols
    Q: list
    k_symbols: list = field(default_factory=list)
    k_exprs: list = field(default_factory=list)


@cache
def expand_model(model: str, ordering: tuple = DEFAULT_ORDERING, order: int = 3) -> Expansion:
    """Scaled equations of ``model`` to ``eps^(order-1)``; ``ordering``: eps exponents of (c1, c2, f, a, b)."""
    if model not in MST_MODELS:
        raise ValueError(model)
    N = int(order)
    oc1, oc2, of, oa, ob = ordering
    Rphi, Ru = S.residuals(model)
    acc = (S.ddphi, S.ddu)
    Mm = sp.Matrix([[sp.expand(R).coeff(a_) for a_ in acc] for R in (Rphi, Ru)])
    h = [sp.expand(R - sum(Mm[i, j] * acc[j] for j in range(2))) for i, R in enumerate((Rphi, Ru))]
    t = S.t
    trig = {sp.cos(S.Omega * t): cW, sp.sin(S.Omega * t): sW, sp.cos(S.Omega1 * t): cW1,
            sp.sin(S.Omega1 * t): sW1}
    phys = {S.C1: eps**oc1 * c1h * S.ell**2 * (S.m + S.M), S.C2: eps**oc2 * c2h * S.m,
            S.F: eps**of * fh * S.ell**2 * (S.m + S.M), S.a: eps**oa * ah, S.b: eps**ob * bh}
    ubase = 0 if model == "centered" else us
    state = {S.phi: eps * G, S.dphi: eps * dG, S.u: ubase + eps * X, S.du: eps * dX}
    # sin/cos of phi to the order an N-th order solution needs (phi = O(eps), phi^N/eps = O(eps^(N-1)))
    tay = {sp.sin(S.phi): sum((-1) ** (k // 2) * S.phi**k / sp.factorial(k) for k in range(1, N + 1, 2)),
           sp.cos(S.phi): sum((-1) ** (k // 2) * S.phi**k / sp.factorial(k) for k in range(0, N + 1, 2))}

    def prep(e):
        e = e.subs(trig).subs(tay).subs(phys).subs(state)
        if model != "centered":
            # static equilibrium k1 u_s + k2 u_s^3 = m g: eliminate k1
            e = e.subs(S.k1, (S.m * S.g - S.k2 * us**3) / us)
        return e

    det = Mm.det()
    adj = Mm.adjugate()
    det_s = _trunc(prep(det), N - 1)
    d0 = det_s[0]
    if d0.has(G, dG, X, dX, eps):
        raise ValueError(f"{model}: inertia at equilibrium depends on the state")
    iI = sp.Symbol("iI0", positive=True)  # 1/d0, kept atomic so products stay short
    # 1/det to O(eps^2): (1/d0)(1 - e1 eps + (e1^2 - e2) eps^2), e_k = d_k/d0
    if N == 3:  # spelled out as before, so the committed third-order modules are reproduced
        e1, e2 = det_s[1] * iI, det_s[2] * iI
        inv = [iI, -e1 * iI, (e1**2 - e2) * iI]
    else:  # 1/(d0 + d1 eps + ...) = sum inv_k eps^k, inv_k = -(1/d0) sum_{j=1..k} d_j inv_{k-j}
        inv = [iI]
        for k in range(1, N):
            inv.append(sp.expand(-iI * sum(det_s[j] * inv[k - j] for j in range(1, k + 1))))
    out = []
    for i in range(2):
        num = -(adj[i, 0] * h[0] + adj[i, 1] * h[1])
        ns = _trunc(prep(num), N)
        if not _is_zero(ns[0]):
            raise ValueError(f"{model}: the static equilibrium does not cancel (constant {ns[0]})")
        ser = [sp.expand(sum(ns[j + 1] * inv[k - j] for j in range(k + 1))) for k in range(N)]
        out.append(ser)
    gser, xser = out
    g0, x0 = gser[0], xser[0]
    gens = (G, dG, X, dX, cW, sW, cW1, sW1)
    c0g, c0x = _collect(g0, gens), _collect(x0, gens)
    w1sq = -c0g.pop((1, 0, 0, 0, 0, 0, 0, 0), 0).subs(iI, 1 / d0)
    w2sq = -c0x.pop((0, 0, 1, 0, 0, 0, 0, 0), 0).subs(iI, 1 / d0)
    if any(not _is_zero(c) for c in list(c0g.values()) + list(c0x.values())):
        raise ValueError(f"{model}: the linear part about the equilibrium is not two uncoupled oscillators")
    ksyms, kexprs = [sp.Symbol("k_w1sq", positive=True), sp.Symbol("k_w2sq", positive=True)], [w1sq, w2sq]
    table = {}

    def abstract(poly_expr, tag):
        res = 0
        for mon, c in _collect(poly_expr, gens).items():
            c = c.subs(iI, 1 / d0)
            if _is_zero(c):
                continue
            if c in table:
                ks = table[c]
            else:
                ks = sp.Symbol(f"k_{len(ksyms)}", real=True)
                table[c] = ks
                ksyms.append(ks)
                kexprs.append(c)
            res += ks * sp.Mul(*[gv**e for gv, e in zip(gens, mon)])
        return res

    P = [abstract(g_, f"P{k}") for k, g_ in enumerate(gser[1:], 1)]
    Q = [abstract(x_, f"Q{k}") for k, x_ in enumerate(xser[1:], 1)]
    return Expansion(model, w1sq, w2sq, P, Q, ksyms, kexprs)


# ---------------------------------------------------------------------------------------------
# harmonic series: dict (n, m, mono) -> coefficient
Z4 = (0, 0, 0, 0)


def _add(a, b):
    return tuple(x + y for x, y in zip(a, b))


def s_add(*series):
    out = {}
    for s in series:
        for k, c in s.items():
            out[k] = out.get(k, 0) + c
    return out


def s_scale(s, c):
    return {k: v * c for k, v in s.items()}


def s_mul(a, b):
    out = {}
    for (n1, m1, p1), c1 in a.items():
        for (n2, m2, p2), c2 in b.items():
            k = (_add(n1, n2), _add(m1, m2), _add(p1, p2))
            out[k] = out.get(k, 0) + c1 * c2
    return out


def s_conj(s):
    out = {}
    for (n, m, p), c in s.items():
        k = (tuple(-x for x in n), tuple(-x for x in m), (p[1], p[0], p[3], p[2]))
        out[k] = out.get(k, 0) + sp.conjugate(c)
    return out


def s_clean(s):
    out = {}
    for k, c in s.items():
        c = sp.expand(c)
        if c != 0:
            out[k] = c
    return out


def freq(n):
    return sum(ni * w for ni, w in zip(n, FREQ_SYMBOLS))


class _Engine:
    def __init__(self, exp: Expansion, names, N: int = 3):
        self.exp, self.names, self.N = exp, names, N
        self.orders = sets.detuning_orders(names)
        # D_k A_j series for k = 1 .. N-1; filled as the orders are solved
        self.DA = {k: [{}, {}] for k in range(1, N)}
        self.divisors = []  # (j, n) of every iD symbol
        self.div_sym = {}

    def iD(self, j, n):
        key_ = (j, n)
        if key_ not in self.div_sym:
            s = sp.Symbol(f"iD_{len(self.divisors)}", real=True)
            self.div_sym[key_] = s
            self.divisors.append(key_)
        return self.div_sym[key_]

    def D(self, k, s):
        """D_k of a series (k = 0, 1, 2)."""
        if k == 0:
            return {key_: c * sp.I * freq(sets.reduce(key_[0], ()) [0]) for key_, c in s.items()}
        out = {}
        A = self.DA[k]
        for (n, m, p), c in s.items():
            # slow factor exp(i m.w t): sigma's of scale T_k
            _base, r = sets.reduce(m, self.names)
            sl = sum(rr * SIGMAS[d] for d, rr in r.items() if self.orders[d] == k)
            if sl != 0:
                kk = (n, m, p)
                out[kk] = out.get(kk, 0) + sp.I * sl * c
            for idx, (amp, conj) in enumerate(((0, False), (0, True), (1, False), (1, True))):
                if p[idx] == 0:
                    continue
                d_ser = A[amp] if not conj else s_conj(A[amp])
                pm = list(p)
                pm[idx] -= 1
                one = {(n, m, tuple(pm)): p[idx] * c}
                for kk, cc in s_mul(one, d_ser).items():
                    out[kk] = out.get(kk, 0) + cc
        return out

    def ddt(self, gs, upto=None):
        """Graded total derivative: (d gs)_j = sum_i D_i gs_{j-i}, for grades j <= ``upto`` (default N-1)."""
        top = self.N - 1 if upto is None else upto
        return [s_add(*[self.D(i, gs[j - i]) for i in range(j + 1)]) if j <= top else {} for j in range(self.N)]


def g_mul(a, b, upto=None):
    """Graded product, grades <= ``upto`` only (the others left empty: not needed by the caller)."""
    n = len(a)
    top = n - 1 if upto is None else upto
    return [s_add(*[s_mul(a[i], b[j - i]) for i in range(j + 1)]) if j <= top else {} for j in range(n)]


def _poly_graded(poly, var, N: int = 3, upto=None):
    """Evaluate polynomial ``poly`` (sympy, in the gens) on graded series ``var`` (gen -> graded),
    grades <= ``upto`` (default all N)."""
    gens = (G, dG, X, dX, cW, sW, cW1, sW1)
    top = N - 1 if upto is None else upto
    res = [{} for _ in range(N)]
    if poly == 0:
        return res
    for mon, c in sp.Poly(poly, *gens).terms():
        term = [{(Z4, Z4, Z4): c}] + [{} for _ in range(N - 1)]
        for gv, e in zip(gens, mon):
            for _ in range(e):
                term = g_mul(term, var[gv], top)
        res = [s_add(res[j], term[j]) if j <= top else {} for j in range(N)]
    return res


def _const(n, c, N: int = 3):
    return [{(n, Z4, Z4): c}] + [{} for _ in range(N - 1)]


@dataclass
class Derivation:
    model: str
    resonance: str
    names: tuple
    expansion: Expansion
    DA: dict  # k -> [series A1, series A2]
    gamma: list  # graded series
    dgamma: list
    xi: list
    dxi: list
    divisors: list
    lam: list  # rotating-frame frequencies as sympy in Delta symbols
    deltas: dict  # detuning -> true frequency vector
    ordering: tuple = DEFAULT_ORDERING
    order: int = 3


def derive(model: str, resonance: str, ordering: tuple = DEFAULT_ORDERING, order: int = 3) -> Derivation:
    """Multiple scales of ``model`` under ``resonance`` to ``order`` (corrections to O(eps^(order-1)))."""
    names = sets.parse(resonance)
    N = int(order)
    exp = expand_model(model, tuple(ordering), N)
    E = _Engine(exp, names, N)
    e1, e2 = (1, 0, 0, 0), (0, 1, 0, 0)
    more = [{} for _ in range(N - 1)]
    gam = [{(e1, Z4, (1, 0, 0, 0)): sp.Integer(1), (tuple(-x for x in e1), Z4, (0, 1, 0, 0)): sp.Integer(1)}] + more
    xi = [{(e2, Z4, (0, 0, 1, 0)): sp.Integer(1), (tuple(-x for x in e2), Z4, (0, 0, 0, 1)): sp.Integer(1)}] + more
    half = sp.Rational(1, 2)
    trig = {cW: s_add(_const((0, 0, 1, 0), half)[0], _const((0, 0, -1, 0), half)[0]),
            sW: s_add(_const((0, 0, 1, 0), -sp.I * half)[0], _const((0, 0, -1, 0), sp.I * half)[0]),
            cW1: s_add(_const((0, 0, 0, 1), half)[0], _const((0, 0, 0, -1), half)[0]),
            sW1: s_add(_const((0, 0, 0, 1), -sp.I * half)[0], _const((0, 0, 0, -1), sp.I * half)[0])}
    trig = {k: [v] + [{} for _ in range(N - 1)] for k, v in trig.items()}
    wsq = (w1**2, w2**2)
    for j in range(1, N):
        # grades <= j only: grade j of the left side, grades < j of the right side's arguments
        dgam, dxi = E.ddt(gam, j), E.ddt(xi, j)
        ddgam, ddxi = E.ddt(dgam, j), E.ddt(dxi, j)
        var = {G: gam, dG: dgam, X: xi, dX: dxi, **trig}
        new = []
        for amp, (Pp, sol, dd, own) in enumerate(((exp.P, gam, ddgam, e1), (exp.Q, xi, ddxi, e2))):
            rhs = s_add(*[_poly_graded(Pp[i - 1], var, N, j - i)[j - i] for i in range(1, j + 1)])
            # known part of the left side at order j (gamma_j and D_j A placeholders are zero)
            rhs = s_clean(s_add(rhs, s_scale(dd[j], -1), s_scale(sol[j], -wsq[amp])))
            secular, particular = {}, {}
            for (n, m, p), c in rhs.items():
                diff = tuple(a - b for a, b in zip(n, own))
                base, _r = sets.reduce(diff, names)
                if base == Z4:
                    # secular: 2 i w_j D_j A_j exp(i own T0) balances it
                    kk = (Z4, _add(m, diff), p)
                    secular[kk] = secular.get(kk, 0) + c / (2 * sp.I * FREQ_SYMBOLS[amp])
                else:
                    base_m, _ = sets.reduce(tuple(-x for x in n), names)
                    if sets.reduce(_add(n, own), names)[0] == Z4:
                        continue  # the conjugate secular term
                    nn = n
                    canon = nn if nn >= tuple(-x for x in nn) else tuple(-x for x in nn)
                    particular[(n, m, p)] = c * E.iD(amp, canon)
            new.append((secular, particular))
        for amp in (0, 1):
            E.DA[j][amp] = s_clean(new[amp][0])
        why = nonuniform({k: E.DA[k] for k in range(1, j + 1)}, ordering)
        if why:  # refuse as soon as the order that shows it is solved
            raise NonUniform(why)
        gam = gam[:j] + [s_clean(new[0][1])] + gam[j + 1:]
        xi = xi[:j] + [s_clean(new[1][1])] + xi[j + 1:]
    dgam, dxi = E.ddt(gam), E.ddt(xi)
    # rotating frame A_j = B_j exp(i lam_j t) making the modulation equations autonomous
    deltas = sets.detuning_frequency(names)
    Dsym = {d: sp.Symbol("Delta_" + d[-1], real=True) for d in deltas}
    lam = sp.symbols("lam1 lam2", real=True)
    eqs = set()
    for k in range(1, N):
        for amp in (0, 1):
            for (_n, m, p), _c in E.DA[k][amp].items():
                _b, r = sets.reduce(m, names)
                pq = (p[0] - p[1] - (1 if amp == 0 else 0), p[2] - p[3] - (1 if amp == 1 else 0))
                eqs.add(pq[0] * lam[0] + pq[1] * lam[1] + sum(rr * Dsym[d] for d, rr in r.items()))
    eqs = [e for e in eqs if e != 0]
    sol = sp.linsolve(eqs, lam) if eqs else sp.FiniteSet((sp.Symbol("free1"), sp.Symbol("free2")))
    if not sol:
        raise NotAutonomous(resonance)
    lam_sol = list(list(sol)[0])
    frees = set().union(*[e.free_symbols for e in lam_sol]) - set(Dsym.values())
    lam_sol = [sp.expand(e.subs({f_: 0 for f_ in frees})) for e in lam_sol]
    return Derivation(model, sets.key(names), names, exp, E.DA, gam, dgam, xi, dxi, E.divisors, lam_sol, deltas,
                      tuple(ordering), N)


class NotAutonomous(Exception):
    pass


class NonUniform(Exception):
    """The ordering makes the expansion non-uniform (the message says why)."""


def nonuniform(DA, ordering) -> str:
    """Why the solvability conditions of an ordering make the expansion non-uniform ('' if they do not).

    At the lowest order k where ``D_k A_j`` is not zero it must depend on the amplitudes: a
    condition made of drive terms alone (``D_k A_j = F``, nothing to balance it: damping and
    detuning act later) lets ``A_j`` grow like ``T_k`` without bound -- secular growth the
    expansion was built to remove.
    """
    for amp in (0, 1):
        for k in sorted(DA):
            terms = DA[k][amp]
            if not terms:
                continue
            if all(p == Z4 for (_n, _m, p) in terms):
                order = ", ".join(f"{n} at eps^{o}" for n, o in zip(ORDER_NAMES, ordering))
                return (f"with {order} the drive is the only term of D{k}A{amp + 1}: A{amp + 1} would grow without "
                        f"bound on T{k} = eps^{k} t, with no damping or detuning at that order to balance it; "
                        f"order the damping c{amp + 1} at eps^{k} too, or the drive one order higher")
            break
    return ""


def supported_sets():
    """All consistent resonance sets (as canonical keys), singles first."""
    singles = [r for r in sets.RESONANCES if r != "none"]
    out = ["none"]
    for size in (1, 2, 3):
        for combo in itertools.combinations(singles, size):
            try:
                out.append(sets.key(sets.parse(",".join(combo))))
            except Exception:
                continue
    return out
