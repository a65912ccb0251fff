"""Derived cases: the committed generated modules, or (for a case not generated: another
ordering of the small parameters, an order above 3) a derivation run once in-process and kept
in the user cache dir (``$PENDABSORB_CACHE``, else ``$XDG_CACHE_HOME/pendabsorb/mst`` or
``~/.cache/pendabsorb/mst``; in memory only when not writable).  A cached file's name carries a
digest of the derivation's sources, so an engine change never reads a stale one.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import types
from dataclasses import dataclass
from functools import cache

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from . import sets

MST_MODELS = ("printed", "centered", "exact")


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


def check_model(model: str) -> None:
    if model not in MST_MODELS:
        raise ParameterError("model", model, "one of " + ", ".join(MST_MODELS) + " for the multiple-scales solution")


ENGINE_VERSION = 1  # bump when derive/codegen change what a generated module holds

ORDER_NAMES = ("c1", "c2", "f", "a", "b")
DEFAULT_ORDERING = (2, 2, 3, 3, 3)
"""eps exponents of the small parameters (c_j = eps^2 c_j_hat, f, a, b = eps^3 ...; physics.md section 4)."""
_DRIVES = {"f": "the torque F", "a": "the pivot's vertical motion a", "b": "the pivot's horizontal motion b"}


def normalize_ordering(ordering) -> tuple:
    """``{"c2": 1, ...}`` (eps exponents, others at their default) -> the tuple for (c1, c2, f, a, b).

    Raises
    ------
    ParameterError("ordering")
        An unknown name, an exponent outside {1, 2, 3}, or a drive ordered at eps (it would act
        at zeroth order on the scaled variables gamma = phi/eps, xi = (u - u_s)/eps: a hard
        excitation the expansion about free oscillations cannot follow).
    """
    if ordering is None:
        return DEFAULT_ORDERING
    if isinstance(ordering, tuple) and len(ordering) == 5 and all(isinstance(v, int) for v in ordering):
        ordering = dict(zip(ORDER_NAMES, ordering))
    if not isinstance(ordering, dict):
        raise ParameterError("ordering", ordering, "a mapping like {'c2': 1}: eps exponents 1, 2 or 3 of "
                             + ", ".join(ORDER_NAMES))
    out = dict(zip(ORDER_NAMES, DEFAULT_ORDERING))
    for k, v in ordering.items():
        if k not in ORDER_NAMES:
            raise ParameterError("ordering", f"{k}={v}", "names among " + ", ".join(ORDER_NAMES))
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= int(v) <= 3:
            raise ParameterError("ordering", f"{k}={v}", "an eps exponent 1, 2 or 3")
        if k in _DRIVES and int(v) == 1:
            raise ParameterError("ordering", f"{k}={v}",
                                 f"an exponent 2 or 3 for {k}: {_DRIVES[k]} ordered at eps acts at zeroth order on "
                                 "the scaled motion (gamma = phi/eps, xi = (u - u_s)/eps), a hard excitation that "
                                 "makes the expansion about free oscillations non-uniform")
        out[k] = int(v)
    return tuple(out[k] for k in ORDER_NAMES)


def ordering_label(ordering: tuple) -> str:
    """``c2=1`` style text of the non-default exponents ('' for the default)."""
    return ",".join(f"{n}={o}" for n, o, d in zip(ORDER_NAMES, ordering, DEFAULT_ORDERING) if o != d)


ORDERS = (3, 4, 5)


def check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or int(order) not in ORDERS:
        raise ParameterError("order", order, "3, 4 or 5 (order of the multiple-scales expansion)")
    return int(order)


def module_name(model: str, resonance: str, ordering: tuple = DEFAULT_ORDERING, order: int = 3) -> str:
    """File stem of the generated module of ``model``, a canonical resonance key, an ordering and order."""
    stem = f"{model}__{resonance.replace(',', '__').replace('-', '_')}"
    lab = ordering_label(tuple(ordering))
    stem += "__ord_" + lab.replace("=", "").replace(",", "_") if lab else ""
    return stem + (f"__n{order}" if order != 3 else "")


def cache_dir() -> str:
    """Where derived (not committed) modules are kept: ``$PENDABSORB_CACHE`` or the user cache dir."""
    base = os.environ.get("PENDABSORB_CACHE")
    if not base:
        base = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
                            "pendabsorb", "mst")
    return base


def _engine_digest() -> str:
    """Digest of the derivation's sources: a cached module from other sources is stale."""
    h = hashlib.sha256(str(ENGINE_VERSION).encode())
    here = os.path.dirname(__file__)
    for f in (os.path.join(here, "derive.py"), os.path.join(here, "codegen.py"), os.path.join(here, "sets.py"),
              os.path.join(here, "..", "symbolic.py")):
        try:
            with open(f, "rb") as fh:
                h.update(fh.read())
        except OSError:
            pass
    return h.hexdigest()[:16]


def _load_source(name: str, src: str, origin: str) -> types.ModuleType:
    mod = types.ModuleType(name)
    exec(compile(src, origin, "exec"), mod.__dict__)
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
    ordering (``{"c2": 1}``: eps exponents; default physics.md section 4's) and the expansion's order."""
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
