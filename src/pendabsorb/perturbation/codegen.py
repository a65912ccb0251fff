"""Write a derived case as a Python module with numba-compiled coefficient code.

The generated module (``_generated/<model>__<resonance>.py``) holds, for one model and one
resonance set: the term tables of the modulation equations and of the reconstructed series
(gamma, dgamma/dt, xi, dxi/dt), the divisor list, LaTeX/text of the equations, and one
``@njit(cache=True)`` function ``evaluate(inp, tol, modc, serc, lam, small, divv)`` that turns
the numeric inputs (:data:`derive.INPUT_NAMES`) into coefficient values.  Regeneration is
deterministic, so a test can check that the committed module is reproduced exactly.

Run ``python -m pendabsorb.perturbation.codegen`` to regenerate every supported case and the
committed higher-order ones (:data:`EXTRA_CASES`; ``--no-extra`` skips those, several minutes).
"""

from __future__ import annotations

import hashlib
import os
import sys
import time

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from . import derive as D
from . import sets
from .keys import ENGINE_VERSION, module_name

GEN_DIR = os.path.join(os.path.dirname(__file__), "_generated")
VAR_INDEX = {"gamma": 0, "dgamma": 1, "xi": 2, "dxi": 3}


class _Printer(PythonCodePrinter):
    def _print_ImaginaryUnit(self, expr):
        return "1j"

    def _print_Pow(self, expr, rational=False):
        b, e = expr.as_base_exp()
        if e.is_Integer and 1 < int(e) <= 4:
            bs = self.parenthesize(b, 60)
            return "*".join([bs] * int(e))
        if e == -1:
            return "(1.0/" + self.parenthesize(b, 60) + ")"
        return super()._print_Pow(expr, rational)


def _p(expr) -> str:
    return _Printer({"fully_qualified_modules": False, "standard": "python3"}).doprint(expr)


def _series_rows(der: D.Derivation):
    rows = []  # (var, grade, freq vector n+m, mono, coefficient)
    for var, gs in (("gamma", der.gamma), ("dgamma", der.dgamma), ("xi", der.xi), ("dxi", der.dxi)):
        for grade, s in enumerate(gs):
            for (n, m, p), c in sorted(s.items(), key=lambda kv: str(kv[0])):
                rows.append((VAR_INDEX[var], grade, D._add(n, m), p, c))
    return rows


def _mod_rows(der: D.Derivation):
    rows = []  # (amp, order k, slow m, mono, coefficient)
    for k in range(1, der.order):
        for amp in (0, 1):
            for (_n, m, p), c in sorted(der.DA[k][amp].items(), key=lambda kv: str(kv[0])):
                rows.append((amp, k, m, p, c))
    return rows


def latex_and_text(der: D.Derivation):
    """Complex and polar modulation equations plus Routh-Hurwitz conditions (display only)."""
    A = [sp.Symbol("A_1"), sp.Symbol("A_2")]
    Ab = [sp.Symbol(r"\bar{A}_1"), sp.Symbol(r"\bar{A}_2")]
    a = sp.symbols("a_1 a_2", positive=True)
    psi = sp.symbols("psi_1 psi_2", real=True)
    t = sp.Symbol("t", real=True)
    cplx, polar_a, polar_p = [0, 0], [0, 0], [0, 0]
    for amp, k, m, p, c in _mod_rows(der):
        mono = A[0] ** p[0] * Ab[0] ** p[1] * A[1] ** p[2] * Ab[1] ** p[3]
        slow = D.freq(m)
        cplx[amp] += D.eps**k * c * mono * (sp.exp(sp.I * slow * t) if slow != 0 else 1)
        ph = (p[0] - p[1]) * psi[0] + (p[2] - p[3]) * psi[1] - psi[amp]
        mag = (a[0] / 2) ** (p[0] + p[1]) * (a[1] / 2) ** (p[2] + p[3]) * 2
        z = sp.expand_complex(D.eps**k * c * mag * (sp.cos(ph) + sp.I * sp.sin(ph)))
        polar_a[amp] += sp.re(z)
        polar_p[amp] += sp.im(z)
    lines_tex, lines_txt = [], []
    for j in (0, 1):
        lhs = sp.Symbol(rf"\dot A_{j + 1}")
        lines_tex.append(sp.latex(lhs) + " = " + sp.latex(cplx[j]))
        lines_txt.append(f"dA{j + 1}/dt = {sp.sstr(cplx[j])}")
    for j in (0, 1):
        lam = der.lam[j]
        lines_tex.append(rf"\dot a_{j + 1} = " + sp.latex(polar_a[j]))
        lines_tex.append(rf"a_{j + 1}\,\dot\psi_{j + 1} = " + sp.latex(polar_p[j] - a[j] * lam))
        lines_txt.append(f"da{j + 1}/dt = {sp.sstr(polar_a[j])}")
        lines_txt.append(f"a{j + 1} dpsi{j + 1}/dt = {sp.sstr(polar_p[j] - a[j] * lam)}")
    defs_tex = [r"A_j = \tfrac12 a_j e^{i\theta_j},\quad \theta_j = \psi_j + \lambda_j t,\quad "
                + r"\lambda_1 = " + sp.latex(der.lam[0]) + r",\ \lambda_2 = " + sp.latex(der.lam[1])]
    for d, vec in der.deltas.items():
        o = sets.RELATIONS[[n for n in der.names if sets.RELATIONS[n][2] == d][0]][3]
        defs_tex.append(rf"\Delta_{d[-1]} = " + sp.latex(D.freq(vec)) + " = " + sp.latex(D.eps**o * D.SIGMAS[d]))
    for i, (j, n) in enumerate(der.divisors):
        defs_tex.append(rf"iD_{{{i}}} = 1/(\omega_{j + 1}^2 - (" + sp.latex(D.freq(n)) + ")^2)")
    ex = der.expansion

    def rhs(polys):
        return " + ".join(rf"\epsilon{'' if k == 1 else '^' + str(k)}(" + sp.latex(q) + ")"
                          for k, q in enumerate(polys, 1))

    eqs_tex = [r"\ddot G + \omega_1^2 G = " + rhs(ex.P), r"\ddot X + \omega_2^2 X = " + rhs(ex.Q)]
    rh = [r"\text{stability of a fixed point } (x_1, y_1, x_2, y_2),\ B_j = x_j + i y_j:\ "
          r"\det(\lambda I - J) = \lambda^n + c_1\lambda^{n-1} + \dots + c_n",
          r"\text{Routh--Hurwitz } (n = 4):\ c_1 > 0,\ c_1 c_2 - c_3 > 0,\ "
          r"c_3(c_1 c_2 - c_3) - c_1^2 c_4 > 0,\ c_4 > 0",
          r"\text{semi-trivial states: the same conditions on each } 2\times2 \text{ block: } "
          r"-\operatorname{tr} J_j > 0,\ \det J_j > 0"]
    tex = {"expansion": eqs_tex, "modulation": lines_tex, "definitions": defs_tex, "routh_hurwitz": rh}
    txt = lines_txt + [f"lambda1 = {der.lam[0]}, lambda2 = {der.lam[1]}",
                       "Routh-Hurwitz (n=4): c1>0, c1 c2 - c3>0, c3(c1 c2 - c3) - c1^2 c4>0, c4>0"]
    return tex, txt


def generate(model: str, resonance: str, ordering: tuple = D.DEFAULT_ORDERING, order: int = 3) -> str:
    """Source text of the generated module of one case (``ordering``: eps exponents of c1, c2, f, a, b;
    ``order``: of the multiple-scales expansion, 3 for docs/physics.md §5's)."""
    ordering = tuple(ordering)
    der = D.derive(model, resonance, ordering, order)
    ex = der.expansion
    srows, mrows = _series_rows(der), _mod_rows(der)
    # two cse passes: k's from the inputs, then every coefficient from k's, omegas, sigmas, iD's
    krepl, kred = sp.cse(list(ex.k_exprs), symbols=sp.numbered_symbols("y_"), order="canonical")
    exprs = [c for *_, c in mrows] + [c for *_, c in srows] + list(der.lam)
    repl, red = sp.cse(exprs, symbols=sp.numbered_symbols("x_"), order="canonical")
    mod_e, rest = red[: len(mrows)], red[len(mrows):]
    ser_e, lam_e = rest[: len(srows)], rest[len(srows):]
    names_in = ", ".join(str(s) for s in D.INPUT_SYMBOLS)
    L = []
    w = L.append
    w("# Generated by pendabsorb.perturbation.codegen -- do not edit; regenerate with")
    w("#   python -m pendabsorb.perturbation.codegen")
    w("# ruff: noqa")
    w("import numpy as np")
    w("from numpy import sqrt")
    w("")
    w(f"ENGINE_VERSION = {ENGINE_VERSION}")
    w(f"MODEL = {model!r}")
    w(f"RESONANCE = {der.resonance!r}")
    if ordering != D.DEFAULT_ORDERING:  # the committed (default) modules stay byte-identical
        w(f"ORDERING = {ordering!r}")
    if der.order != 3:
        w(f"ORDER = {der.order!r}")
    w(f"K_NAMES = {[str(s) for s in ex.k_symbols]!r}")
    w(f"K_EXPRS = {[sp.sstr(e) for e in ex.k_exprs]!r}")
    w(f"MOD_AMP = np.array({[r[0] for r in mrows]!r}, dtype=np.int64)")
    w(f"MOD_ORDER = np.array({[r[1] for r in mrows]!r}, dtype=np.int64)")
    w(f"MOD_SLOW = np.array({[list(r[2]) for r in mrows]!r}, dtype=np.int64).reshape(-1, 4)")
    w(f"MOD_MONO = np.array({[list(r[3]) for r in mrows]!r}, dtype=np.int64).reshape(-1, 4)")
    w(f"SER_VAR = np.array({[r[0] for r in srows]!r}, dtype=np.int64)")
    w(f"SER_GRADE = np.array({[r[1] for r in srows]!r}, dtype=np.int64)")
    w(f"SER_FREQ = np.array({[list(r[2]) for r in srows]!r}, dtype=np.int64).reshape(-1, 4)")
    w(f"SER_MONO = np.array({[list(r[3]) for r in srows]!r}, dtype=np.int64).reshape(-1, 4)")
    w(f"DIVISORS = {[(j, list(n)) for j, n in der.divisors]!r}")
    dets = {d: list(v) for d, v in der.deltas.items()}
    w(f"DELTAS = {dets!r}")
    w(f"DETUNING_ORDER = {sets.detuning_orders(der.names)!r}")
    tex, txt = latex_and_text(der)
    w(f"LATEX = {tex!r}")
    w(f"TEXT = {txt!r}")
    w(f"N_MOD = {len(mrows)}")
    w(f"N_SER = {len(srows)}")
    w("")
    w("")
    w("def evaluate(inp, tol):")
    w('    """Coefficients at the inputs ``inp`` (rows as derive.INPUT_NAMES; columns vectorise).')
    w("")
    w("    Returns (modc, serc, lam, small, divv); a small divisor (relative gap < tol) gives iD = 0.")
    w('    """')
    w("    inp = np.asarray(inp, dtype=float)")
    w("    shape = inp.shape[1:]")
    w(f"    {names_in} = " + ", ".join(f"inp[{i}]" for i in range(len(D.INPUT_SYMBOLS))))
    for s, e in krepl:
        w(f"    {s} = {_p(e)}")
    for ks, e in zip(ex.k_symbols, kred):
        w(f"    {ks} = {_p(e)}")
    w("    omega1 = np.sqrt(k_w1sq)")
    w("    omega2 = np.sqrt(k_w2sq)")
    w("    W = (omega1, omega2, Omega, Omega1)")
    for d, vec in der.deltas.items():
        o = sets.detuning_orders(der.names)[d]
        w(f"    Delta_{d[-1]} = {' + '.join(f'({c})*W[{i}]' for i, c in enumerate(vec) if c) or '0.0'}")
        w(f"    {d} = Delta_{d[-1]} / epsilon**{o}")
    nd = len(der.divisors)
    w(f"    small = np.zeros(({nd},) + shape, dtype=bool)")
    w(f"    divv = np.zeros(({nd},) + shape)")
    for i, (j, n) in enumerate(der.divisors):
        nu = " + ".join(f"({c})*W[{q}]" for q, c in enumerate(n) if c) or "0.0*omega1"
        w(f"    nu = {nu}")
        w(f"    wj = omega{j + 1}")
        w(f"    divv[{i}] = np.abs(np.abs(nu) - wj) / wj")
        w(f"    small[{i}] = divv[{i}] < tol")
        w(f"    iD_{i} = np.where(small[{i}], 0.0, 1.0 / np.where(small[{i}], 1.0, wj * wj - nu * nu))")
    for s, e in repl:
        w(f"    {s} = {_p(e)}")
    w(f"    modc = np.zeros(({len(mrows)},) + shape, dtype=complex)")
    w(f"    serc = np.zeros(({len(srows)},) + shape, dtype=complex)")
    w("    lam = np.zeros((2,) + shape)")
    for i, (row, e) in enumerate(zip(mrows, mod_e)):
        w(f"    modc[{i}] = epsilon**{row[1]} * ({_p(e)})")
    for i, (row, e) in enumerate(zip(srows, ser_e)):
        w(f"    serc[{i}] = epsilon**{row[1]} * ({_p(e)})")
    for i, e in enumerate(lam_e):
        w(f"    lam[{i}] = {_p(e)}")
    w("    return modc, serc, lam, small, divv")
    w("")
    return "\n".join(L) + "\n"


EXTRA_CASES = (("centered", "primary", (2, 2, 3, 3, 3), 4), ("centered", "primary", (2, 1, 3, 3, 3), 4),
               ("centered", "primary", (2, 2, 3, 3, 3), 5), ("centered", "primary,internal-2to1", (2, 2, 3, 3, 3), 4))
"""Committed beyond the default order and ordering (model, set, ordering, order): the fourth- and
fifth-order primary set, the fourth-order 2:1 set and the c2-at-eps stress case
(tests/perturbation/test_mst_higher_order.py); every
other one is derived on demand and cached (``cases``)."""


def write_case(model: str, resonance: str, directory: str = GEN_DIR, ordering: tuple = D.DEFAULT_ORDERING,
               order: int = 3) -> str:
    src = generate(model, resonance, ordering, order)
    path = os.path.join(directory, module_name(model, resonance, ordering, order) + ".py")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(src)
    return path


def supported_cases():
    for model in D.MST_MODELS:
        for res in D.supported_sets():
            yield model, res


def main(argv=None):  # pragma: no cover - maintenance entry point
    index = {}
    os.makedirs(GEN_DIR, exist_ok=True)
    for model, res in supported_cases():
        t0 = time.perf_counter()
        try:
            path = write_case(model, res)
        except D.NotAutonomous:
            print(f"skip {model} {res}: modulation equations cannot be made autonomous", file=sys.stderr)
            continue
        with open(path, "rb") as fh:
            index[(model, res)] = hashlib.sha256(fh.read()).hexdigest()[:16]
        print(f"{model:9s} {res:40s} {time.perf_counter() - t0:6.1f} s", file=sys.stderr)
    if "--no-extra" not in (argv or ()):  # the higher orders take minutes (order 5: several)
        for model, res, ordering, order in EXTRA_CASES:
            t0 = time.perf_counter()
            write_case(model, res, ordering=ordering, order=order)
            print(f"{model:9s} {res:40s} order {order} ordering {ordering} {time.perf_counter() - t0:6.1f} s",
                  file=sys.stderr)
    with open(os.path.join(GEN_DIR, "__init__.py"), "w", encoding="utf-8") as fh:
        fh.write("# Generated by pendabsorb.perturbation.codegen -- do not edit\n# ruff: noqa\n")
        fh.write(f"ENGINE_VERSION = {ENGINE_VERSION}\n")
        fh.write("CASES = {\n")
        for (model, res), h in sorted(index.items()):
            fh.write(f"    ({model!r}, {res!r}): ({module_name(model, res)!r}, {h!r}),\n")
        fh.write("}\n")


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1:])
