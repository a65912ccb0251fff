"""Derived cases: the committed generated modules, or (for a case not generated: another
ordering of the small parameters, an order above 3) a derivation run once in-process and kept
in the user cache dir (``$PENDABSORB_CACHE``, else ``$XDG_CACHE_HOME/pendabsorb/mst`` or
``~/.cache/pendabsorb/mst``; in memory only when not writable).  A cached file's name carries a
digest of the derivation's sources, so an engine change never reads a stale one.
"""

from __future__ import annotations

import importlib
import os
import types
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from . import sets, tape
from .keys import (  # noqa: F401 - the names of a case, re-exported (their home is keys)
    DEFAULT_ORDERING,
    ENGINE_VERSION,
    MST_MODELS,
    ORDER_NAMES,
    ORDERS,
    _engine_digest,
    cache_dir,
    check_model,
    check_order,
    module_name,
    normalize_ordering,
    ordering_label,
)


@dataclass(frozen=True)
class Case:
    """One model x resonance set: term tables, evaluator and display strings."""

    model: str
    resonance: str
    module: types.ModuleType
    source: str  # "generated", "derived" or "cached" (derived earlier, read from the user cache)
    ordering: tuple = (2, 2, 3, 3, 3)  # eps exponents of (c1, c2, f, a, b)
    order: int = 3  # of the expansion: corrections to O(eps^(order-1))

    def __getattr__(self, name):  # tables straight from the module
        return getattr(self.module, name)

    def evaluate(self, inp, tol: float):
        """The module's ``evaluate(inp, tol)`` -> ``(modc, serc, lam, small, divv)``, run as a
        compiled tape (:mod:`tape`: the same values to rounding, without numpy's per-operation
        dispatch; columns that vary in few inputs re-run only what depends on them)."""
        tp = tape.tape_of(self.module)
        return self.module.evaluate(inp, tol) if tp is None else tape.run(tp, inp, tol)

    def inputs(self, params: Parameters, reduced=None) -> np.ndarray:
        # one Reduced per call: each property access re-solves the static sag
        r = reduced if reduced is not None else params.reduced
        e = params.eps
        o1, o2, of, oa, ob = self.ordering
        return np.array([params.M, params.m, params.ell, params.ell0, params.g, params.k1, params.k2,
                         r.u_s[self.model], r.c1 / e**o1, r.c2 / e**o2, r.f / e**of, params.a / e**oa,
                         params.b / e**ob, params.Omega, params.Omega1, e])

    def exponent(self, name: str) -> int:
        """eps exponent of the small parameter ``name`` (c1, c2, f, a or b) in this case's ordering."""
        return self.ordering[ORDER_NAMES.index(name)]


def _load_source(name: str, src: str, origin: str) -> types.ModuleType:
    mod = types.ModuleType(name)
    exec(compile(src, origin, "exec"), mod.__dict__)
    mod.SOURCE = src  # no file to read it back from (the tape translates it)
    return mod


def _derived(model: str, key: str, resonance: str, ordering: tuple, order: int = 3):
    """(module, source) of a case derived now, or read from the user cache when derived before."""
    name = module_name(model, key, ordering, order)
    path = os.path.join(cache_dir(), f"{name}__{_engine_digest()}.py")
    try:
        with open(path, encoding="utf-8") as fh:
            return _load_source(name, fh.read(), path), "cached"
    except OSError:
        pass
    from . import codegen, derive  # sympy: seconds, never on the dashboard's default path

    try:
        src = codegen.generate(model, key, ordering, order)
    except derive.NotAutonomous:
        raise ParameterError("resonance", resonance,
                             "a set whose modulation equations can be made autonomous "
                             "(two independent detunings act on one amplitude here)") from None
    except derive.NonUniform as exc:
        raise ParameterError("ordering", ordering_label(ordering) or "default", f"a uniform expansion: {exc}") from None
    try:  # keep it for the next process; a read-only home keeps it in memory only
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(src)
        os.replace(tmp, path)
    except OSError:
        pass
    return _load_source(name, src, f"<derived {name}>"), "derived"


def get_case(model: str, resonance: str, ordering=None, order: int = 3) -> Case:
    """The derived case of ``model``, the resonance set (any spelling/order of the names), the
    ordering (``{"c2": 1}``: eps exponents; default docs/physics.md §4's) and the expansion's order."""
    return _get_case(model, resonance, normalize_ordering(ordering), check_order(order))


@cache
def _get_case(model: str, resonance: str, ordering: tuple, order: int = 3) -> Case:
    check_model(model)
    key = sets.key(sets.parse(resonance))
    # no codegen import here: it pulls in sympy (~0.7 s)
    try:
        from ._generated import CASES
    except ImportError:  # pragma: no cover - before the first generation
        CASES = None
    if CASES is not None and (model, key) not in CASES:
        raise ParameterError("resonance", resonance,
                             "a set whose modulation equations can be made autonomous: with two external "
                             "detunings acting on the pendulum (e.g. primary with pivot-pendulum) no rotating "
                             "frame removes the explicit time; supported: "
                             + "; ".join(sorted({k for m, k in CASES if m == model})))
    # committed: every default case, and a few others (e.g. the fourth-order primary set)
    full = module_name(model, key, ordering, order)
    try:
        mod = importlib.import_module(f"{__package__}._generated.{full}")
        if (getattr(mod, "ENGINE_VERSION", None) == ENGINE_VERSION and getattr(mod, "ORDER", 3) == order
                and tuple(getattr(mod, "ORDERING", DEFAULT_ORDERING)) == ordering):
            return Case(model, key, mod, "generated", ordering, order)
    except ModuleNotFoundError:
        pass
    # not generated (or stale, or another ordering): derive now or read the user cache
    mod, source = _derived(model, key, resonance, ordering, order)
    return Case(model, key, mod, source, ordering, order)
