"""A generated case's ``evaluate`` run as a compiled op tape (docs/engine.md "Pipeline").

The generated ``evaluate(inp, tol)`` is straight-line numpy code (common subexpressions
already shared by the code generator).  Run by numpy it pays an interpreter dispatch per
operation and per call: the fifth-order primary case holds about 20 000 operations, ~60 ms for
one parameter set, whatever the number of columns.  Here the same statements are translated
once per case into a tape of register operations, and one compiled kernel (numba, cached
on disk, the same for every case) runs the tape column by column.  The arithmetic is the
module's, statement by statement, so the results agree with ``module.evaluate`` to rounding
(every register is complex; real quantities keep a zero imaginary part).

The translation accepts exactly the statements :func:`codegen.generate` writes; anything else
makes :func:`tape_of` return None and the caller falls back to the module's own evaluate.
"""

from __future__ import annotations

import ast
import hashlib
import os
from functools import cache

import numpy as np
from numba import njit

from .keys import cache_dir

TAPE_VERSION = "1"  # bump when the translation changes what a tape holds (cached tapes are then rebuilt)

# opcodes: (op, dst, a, b, c)
COPY, ADD, SUB, MUL, DIV, NEG, POWI, SQRT, ABS, LT, SELECT = range(11)
_BIN = {ast.Add: ADD, ast.Sub: SUB, ast.Mult: MUL, ast.Div: DIV}
_SKIP = {"inp", "shape", "small", "divv", "modc", "serc", "lam"}  # set-up statements (allocation)
_OUT = ("modc", "serc", "lam", "small", "divv")


class Unsupported(Exception):
    """A statement the tape does not translate (the module's evaluate is then used)."""


class _Builder:
    def __init__(self, n_inputs: int):
        self.ops: list = []
        self.regs = 0
        self.names: dict = {}
        self.consts: dict = {}  # value -> register
        self.n_inputs = n_inputs
        for i in range(n_inputs):
            self.names[("inp", i)] = self._new()
        self.names["tol"] = self._new()
        self.outs = {k: {} for k in _OUT}

    def _new(self) -> int:
        self.regs += 1
        return self.regs - 1

    def const(self, v: complex) -> int:
        v = complex(v)
        if v not in self.consts:
            self.consts[v] = self._new()
        return self.consts[v]

    def emit(self, op, a=0, b=0, c=0) -> int:
        d = self._new()
        self.ops.append((op, d, a, b, c))
        return d

    # expressions -> register (or a Python number when constant)
    def value(self, node):
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, complex)):
            return _C(node.value)
        if isinstance(node, ast.Name):
            if node.id not in self.names:
                raise Unsupported(node.id)
            return self.names[node.id]
        if isinstance(node, ast.Subscript):
            base, idx = node.value, node.slice
            if not (isinstance(base, ast.Name) and isinstance(idx, ast.Constant)):
                raise Unsupported(ast.dump(node))
            key = (base.id, idx.value)
            if base.id in self.outs and idx.value in self.outs[base.id]:
                return self.outs[base.id][idx.value]
            if key not in self.names:
                raise Unsupported(ast.dump(node))
            return self.names[key]
        if isinstance(node, ast.UnaryOp):
            v = self.value(node.operand)
            if isinstance(node.op, ast.UAdd):
                return v
            if isinstance(node.op, ast.USub):
                return _C(-v.v) if isinstance(v, _C) else self.emit(NEG, v)
        if isinstance(node, ast.BinOp):
            a, b = self.value(node.left), self.value(node.right)
            if isinstance(node.op, ast.Pow):
                if not (isinstance(b, _C) and isinstance(b.v, (int, float)) and float(b.v).is_integer()):
                    raise Unsupported("non-integer power")
                if isinstance(a, _C):
                    return _C(a.v ** int(b.v))
                return self.emit(POWI, a, int(b.v))
            op = _BIN.get(type(node.op))
            if op is None:
                raise Unsupported(ast.dump(node.op))
            if isinstance(a, _C) and isinstance(b, _C):
                x, y = a.v, b.v
                return _C({ADD: lambda: x + y, SUB: lambda: x - y, MUL: lambda: x * y, DIV: lambda: x / y}[op]())
            return self.emit(op, self.reg(a), self.reg(b))
        if isinstance(node, ast.Compare) and len(node.ops) == 1 and isinstance(node.ops[0], ast.Lt):
            return self.emit(LT, self.reg(self.value(node.left)), self.reg(self.value(node.comparators[0])))
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            args = [self.reg(self.value(a)) for a in node.args]
            if name == "sqrt" and len(args) == 1:
                return self.emit(SQRT, args[0])
            if name == "abs" and len(args) == 1:
                return self.emit(ABS, args[0])
            if name == "where" and len(args) == 3:
                return self.emit(SELECT, args[1], args[2], args[0])
        raise Unsupported(ast.dump(node)[:80])

    def reg(self, v) -> int:
        return self.const(v.v) if isinstance(v, _C) else v

    def assign(self, target, value):
        if isinstance(target, ast.Name):
            if target.id in _SKIP:
                return
            self.names[target.id] = self.reg(self.value(value))
        elif isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) and len(target.elts) == len(value.elts):
            if all(isinstance(t, ast.Name) for t in target.elts):
                regs = [self.reg(self.value(v)) for v in value.elts]
                for t, r in zip(target.elts, regs):
                    self.names[t.id] = r
            else:
                raise Unsupported("tuple target")
        elif (isinstance(target, ast.Subscript) and isinstance(target.value, ast.Name)
              and target.value.id in self.outs and isinstance(target.slice, ast.Constant)):
            self.outs[target.value.id][target.slice.value] = self.reg(self.value(value))
        else:
            raise Unsupported(ast.dump(target)[:80])

    def tuple_names(self, target, value):
        """``W = (omega1, ...)``: names ``W[i]`` for the elements."""
        regs = [self.reg(self.value(v)) for v in value.elts]
        for i, r in enumerate(regs):
            self.names[(target.id, i)] = r


class _C:
    """A constant folded at translation (registers are plain ints)."""

    __slots__ = ("v",)

    def __init__(self, v):
        self.v = v


def _source(module) -> str:
    src = getattr(module, "SOURCE", None)  # a derived module keeps its text (cases._load_source)
    if src is None:
        with open(module.__file__, encoding="utf-8") as fh:
            src = fh.read()
    return src


_ARRAYS = ("ops", "const_regs", "const_vals", "inputs", "rows") + _OUT


@cache
def tape_of(module):
    """The tape of ``module.evaluate``, or None when it does not translate.

    Cached per module in memory and, keyed by a digest of the module's text, in the user cache
    dir (:func:`keys.cache_dir`): translating the fifth-order primary case takes ~2 s, loading
    it milliseconds.  Returns a dict: ``ops`` (n, 5) int64, ``regs``, ``const_regs`` /
    ``const_vals``, ``inputs`` (the register of each ``inp`` row), ``tol``, ``rows`` and per
    output name the registers of its rows; ``dynamic`` is filled by :func:`run`.
    """
    try:
        src = _source(module)
    except (OSError, AttributeError, TypeError):
        return None
    key = hashlib.sha256((TAPE_VERSION + src).encode()).hexdigest()[:16]
    path = os.path.join(cache_dir(), f"tape__{module.__name__.rsplit('.', 1)[-1]}__{key}.npz")
    try:
        with np.load(path) as z:
            tp = {k: z[k] for k in _ARRAYS}
            tp["regs"], tp["tol"] = int(z["regs"]), int(z["tol"])
    except Exception:  # missing, or unreadable (a torn write, a zip error): translate again
        tp = _build(src, module)
        if tp is None:
            return None
        try:  # keep it for the next process; a read-only home keeps it in memory only
            os.makedirs(os.path.dirname(path), exist_ok=True)
            tmp = f"{path}.{os.getpid()}.tmp.npz"
            np.savez(tmp, regs=tp["regs"], tol=tp["tol"], **{k: tp[k] for k in _ARRAYS})
            os.replace(tmp, path)
        except OSError:
            pass
    tp["dynamic"] = {}
    return tp


def _build(src: str, module):
    try:
        tree = ast.parse(src)
        fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "evaluate")
        b = _Builder(len(_input_names(fn)))
        for i, name in enumerate(_input_names(fn)):
            b.names[name] = b.names[("inp", i)]
        for st in fn.body:
            if isinstance(st, ast.Expr):  # the docstring
                continue
            if isinstance(st, ast.Return):
                break
            if not (isinstance(st, ast.Assign) and len(st.targets) == 1):
                raise Unsupported(ast.dump(st)[:80])
            t, v = st.targets[0], st.value
            if isinstance(t, ast.Name) and isinstance(v, ast.Tuple):
                b.tuple_names(t, v)
            elif _binds_inputs(st):
                continue  # the inputs' names, bound above
            else:
                b.assign(t, v)
    except (Unsupported, StopIteration, TypeError, AttributeError, SyntaxError):
        return None
    n_out = {"modc": module.N_MOD, "serc": module.N_SER, "lam": 2, "small": len(module.DIVISORS),
             "divv": len(module.DIVISORS)}
    zero = b.const(0.0)
    out = {k: np.array([b.outs[k].get(i, zero) for i in range(n_out[k])], dtype=np.int64) for k in _OUT}
    ops = np.array(b.ops, dtype=np.int64).reshape(-1, 5)
    cr = np.array(list(b.consts.values()), dtype=np.int64)
    cv = np.array(list(b.consts.keys()), dtype=np.complex128)
    return {"ops": ops, "regs": b.regs, "const_regs": cr, "const_vals": cv,
            "inputs": np.array([b.names[("inp", i)] for i in range(b.n_inputs)], dtype=np.int64),
            "tol": b.names["tol"], "rows": np.concatenate([out[k] for k in _OUT]), **out}


def _binds_inputs(st) -> bool:
    """``M, m, ... = inp[0], inp[1], ...``"""
    return (isinstance(st, ast.Assign) and isinstance(st.targets[0], ast.Tuple) and isinstance(st.value, ast.Tuple)
            and all(isinstance(v, ast.Subscript) and getattr(v.value, "id", None) == "inp" for v in st.value.elts))


def _input_names(fn) -> list:
    for st in fn.body:
        if _binds_inputs(st):
            return [t.id for t in st.targets[0].elts]
    raise Unsupported("no input names")


@njit(cache=True, inline="always", error_model="numpy")
def _step(ops, k, R):
    op, d, a, b = ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3]
    if op == MUL:
        R[d] = R[a] * R[b]
    elif op == ADD:
        R[d] = R[a] + R[b]
    elif op == SUB:
        R[d] = R[a] - R[b]
    elif op == DIV:
        R[d] = R[a] / R[b]
    elif op == POWI:
        z = R[a]
        n = b
        if n < 0:
            z = 1.0 / z
            n = -n
        r = 1.0 + 0.0j
        while n > 0:  # binary powering: z**2 is z*z, as numpy's
            if n & 1:
                r = r * z
            z = z * z
            n >>= 1
        R[d] = r
    elif op == NEG:
        R[d] = -R[a]
    elif op == COPY:
        R[d] = R[a]
    elif op == SQRT:
        R[d] = np.sqrt(R[a].real)
    elif op == ABS:
        R[d] = abs(R[a])
    elif op == LT:
        R[d] = 1.0 if R[a].real < R[b].real else 0.0
    else:  # SELECT: c ? a : b
        R[d] = R[a] if R[ops[k, 4]].real != 0.0 else R[b]


@njit(cache=True)
def _dynamic(ops, regs, seeds):
    """Indices of the ops whose result depends on the registers ``seeds`` (the varying inputs)."""
    dyn = np.zeros(regs, dtype=np.bool_)
    for s in seeds:
        dyn[s] = True
    out = np.empty(ops.shape[0], dtype=np.int64)
    n = 0
    for k in range(ops.shape[0]):
        op = ops[k, 0]
        v = dyn[ops[k, 2]]
        if op in (ADD, SUB, MUL, DIV, LT, SELECT):
            v = v or dyn[ops[k, 3]]
        if op == SELECT:
            v = v or dyn[ops[k, 4]]
        if v:
            dyn[ops[k, 1]] = True
            out[n] = k
            n += 1
    return out[:n]


@njit(cache=True, error_model="numpy")
def _run(ops, dyn, regs, const_regs, const_vals, inputs, tol_reg, tol, inp, outs, out_rows):
    """Run the tape on every column of ``inp``: every op on the first, then only the ops ``dyn``
    that depend on the inputs varying across columns; ``outs[k, col]`` = register ``out_rows[k]``."""
    R = np.zeros(regs, dtype=np.complex128)
    for i in range(const_regs.shape[0]):
        R[const_regs[i]] = const_vals[i]
    R[tol_reg] = tol
    for col in range(inp.shape[1]):
        for i in range(inputs.shape[0]):
            R[inputs[i]] = inp[i, col]
        if col == 0:
            for k in range(ops.shape[0]):
                _step(ops, k, R)
        else:
            for j in range(dyn.shape[0]):
                _step(ops, dyn[j], R)
        for k in range(out_rows.shape[0]):
            outs[k, col] = R[out_rows[k]]


def run(tp: dict, inp, tol: float):
    """``(modc, serc, lam, small, divv)`` as ``module.evaluate(inp, tol)`` returns them."""
    inp = np.asarray(inp, dtype=float)
    shape = inp.shape[1:]
    cols = np.ascontiguousarray(inp.reshape(inp.shape[0], -1))
    varying = tuple(int(i) for i in np.flatnonzero(np.any(cols != cols[:, :1], axis=1))) if cols.shape[1] > 1 else ()
    dyn = tp["dynamic"].get(varying)
    if dyn is None:
        dyn = tp["dynamic"][varying] = _dynamic(tp["ops"], tp["regs"], tp["inputs"][list(varying)])
    rows = tp["rows"]
    outs = np.empty((rows.shape[0], cols.shape[1]), dtype=np.complex128)
    _run(tp["ops"], dyn, tp["regs"], tp["const_regs"], tp["const_vals"], tp["inputs"], tp["tol"], float(tol), cols,
         outs, rows)
    res, i = [], 0
    for k in _OUT:
        n = tp[k].shape[0]
        v = outs[i:i + n].reshape((n,) + shape)
        i += n
        res.append(v if k in ("modc", "serc") else (v.real != 0.0 if k == "small" else np.ascontiguousarray(v.real)))
    return tuple(res)
