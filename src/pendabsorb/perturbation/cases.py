"""Derived cases: the committed generated modules, or (for a case not generated) a derivation
run once in-process.  The dashboard and CLI only ever import generated code.
"""

from __future__ import annotations

import importlib
import types
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..errors import ParameterError
from ..parameters import Parameters
from . import sets

MST_MODELS = ("printed", "centered", "exact")


@dataclass(frozen=True)
class Case:
    """One model x resonance set: term tables, evaluator and display strings."""

    model: str
    resonance: str
    module: types.ModuleType
    source: str  # "generated" or "derived"

    def __getattr__(self, name):  # tables straight from the module
        return getattr(self.module, name)

    def inputs(self, params: Parameters, reduced=None) -> np.ndarray:
        # one Reduced per call: each property access re-solves the static sag
        r = reduced if reduced is not None else params.reduced
        e = params.eps
        return np.array([params.M, params.m, params.ell, params.ell0, params.g, params.k1, params.k2,
                         r.u_s[self.model], r.c1 / e**2, r.c2 / e**2, r.f / e**3, params.a / e**3, params.b / e**3,
                         params.Omega, params.Omega1, e])


def check_model(model: str) -> None:
    if model not in MST_MODELS:
        raise ParameterError("model", model, "one of " + ", ".join(MST_MODELS) + " for the multiple-scales solution")


ENGINE_VERSION = 1  # bump when derive/codegen change what a generated module holds


def module_name(model: str, resonance: str) -> str:
    """File stem of the generated module of ``model`` and a canonical resonance key."""
    return f"{model}__{resonance.replace(',', '__').replace('-', '_')}"


@cache
def get_case(model: str, resonance: str) -> Case:
    """The derived case of ``model`` and the resonance set (any spelling/order of the names)."""
    check_model(model)
    key = sets.key(sets.parse(resonance))
    name = module_name(model, key)  # no codegen import here: it pulls in sympy (~0.7 s)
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
    try:
        mod = importlib.import_module(f"{__package__}._generated.{name}")
        if getattr(mod, "ENGINE_VERSION", None) == ENGINE_VERSION:
            return Case(model, key, mod, "generated")
    except ModuleNotFoundError:
        pass
    # not generated (or stale): derive now -- slow (seconds), never on the dashboard's path
    from . import codegen, derive

    try:
        src = codegen.generate(model, key)
    except derive.NotAutonomous:
        raise ParameterError("resonance", resonance,
                             "a set whose modulation equations can be made autonomous "
                             "(two independent detunings act on one amplitude here)") from None
    mod = types.ModuleType(name)
    exec(compile(src, f"<derived {name}>", "exec"), mod.__dict__)
    return Case(model, key, mod, "derived")
