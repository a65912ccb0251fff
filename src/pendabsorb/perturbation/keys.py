"""Names and keys of a derived case, sympy-free: the models, the ordering of the small
parameters (docs/physics.md §4), the orders, the generated module's file stem, the user cache
dir and the digest of the derivation's sources (docs/engine.md "Why generated modules").

Both :mod:`cases` (which loads a case) and :mod:`codegen` (which writes one) import these, so
neither imports the other at module level.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

from ..errors import ParameterError

MST_MODELS = ("printed", "centered", "exact")


def check_model(model: str) -> None:
    if model not in MST_MODELS:
        raise ParameterError("model", model, "one of " + ", ".join(MST_MODELS) + " for the multiple-scales solution")


ENGINE_VERSION = 1  # bump when derive/codegen change what a generated module holds

ORDER_NAMES = ("c1", "c2", "f", "a", "b")
DEFAULT_ORDERING = (2, 2, 3, 3, 3)
"""eps exponents of the small parameters (c_j = eps^2 c_j_hat, f, a, b = eps^3 ...; docs/physics.md §4)."""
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
              os.path.join(here, "..", "model", "symbolic.py")):
        try:
            with open(f, "rb") as fh:
                h.update(fh.read())
        except OSError:
            pass
    return h.hexdigest()[:16]


