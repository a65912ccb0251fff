"""Which multiple-scales case a request asks for: the expansion's order and the ordering of the
small parameters (docs/physics.md §4), checked, hashable, and whether it is precomputed.

A case is precomputed when its generated module is committed (``perturbation/_generated``) or was
derived before into the user cache (docs/engine.md "Why generated modules"); any other case is
derived on first use, which takes minutes at order 4 or 5 -- the dashboard never waits on that, so
its requests refuse such a case in words (:func:`not_precomputed`).

The engine is imported on first use only, never with the service (the default case needs no check).
"""

from __future__ import annotations

import importlib.util
import os
from functools import cache

from ..errors import ParameterError

DEFAULT_ORDER = 3
EXPONENT_WORDS = {1: "ε", 2: "ε²", 3: "ε³"}


def normalize(order, ordering) -> tuple[int, tuple]:
    """``(order, ordering)`` checked: the order (3, 4 or 5) and the non-default eps exponents as
    sorted ``(name, exponent)`` pairs (``()`` for docs/physics.md §4's default), hashable.

    ``ordering`` is a mapping (``{"c2": 1}``), such pairs, or None.  Raises ParameterError
    (``"order"``, ``"ordering"``) with the engine's words."""
    if order == DEFAULT_ORDER and not ordering:
        return DEFAULT_ORDER, ()
    from ..perturbation import keys

    n = keys.check_order(order)
    if ordering and not isinstance(ordering, dict):
        try:
            ordering = dict(ordering)
        except (TypeError, ValueError):
            raise ParameterError("ordering", ordering, "a mapping like {'c2': 1}: eps exponents of "
                                 + ", ".join(keys.ORDER_NAMES)) from None
    full = keys.normalize_ordering(ordering or None)
    return n, tuple((k, v) for k, v, d in zip(keys.ORDER_NAMES, full, keys.DEFAULT_ORDERING) if v != d)


def describe(order: int, ordering: tuple) -> str:
    """The case in words: ``"order 5 with c2 at ε"``, ``"order 3"``."""
    text = f"order {order}"
    if ordering:
        text += " with " + " and ".join(f"{k} at {EXPONENT_WORDS.get(v, v)}" for k, v in ordering)
    return text


def availability(model: str, resonance: str, order: int = DEFAULT_ORDER, ordering: tuple = ()) -> str:
    """``"committed"``, ``"cached"`` (derived before, in the user cache) or ``"derive"`` (minutes).

    The default case of every model and set is committed; ``model``/``resonance`` the engine does
    not know raise its ParameterError."""
    order, ordering = normalize(order, ordering)
    if order == DEFAULT_ORDER and not ordering:
        return "committed"
    return _availability(model, resonance, order, ordering)


def _availability(model, resonance, order, ordering) -> str:
    from ..perturbation import keys, sets

    keys.check_model(model)
    key = sets.key(sets.parse(resonance))
    full = keys.normalize_ordering(dict(ordering) or None)
    name = keys.module_name(model, key, full, order)
    if importlib.util.find_spec(f"pendabsorb.perturbation._generated.{name}") is not None:
        return "committed"
    if os.path.exists(os.path.join(keys.cache_dir(), f"{name}__{_digest()}.py")):
        return "cached"
    return "derive"


@cache
def _digest() -> str:
    from ..perturbation import keys

    return keys._engine_digest()


def not_precomputed(model: str, resonance: str, order: int = DEFAULT_ORDER, ordering: tuple = ()) -> str:
    """Why this case is not offered at once (``""`` when it is precomputed), in words."""
    if order == DEFAULT_ORDER and not ordering:
        return ""
    if availability(model, resonance, order, ordering) != "derive":
        return ""
    return (f"{describe(order, ordering)} is not precomputed for the {model} model with resonance set {resonance}: "
            "deriving it takes seconds to minutes, so the page does not (pendabsorb resonance --order N "
            "--ordering c2=1 derives it once, and the page then uses it)")


def refusal(model: str, resonance: str, order: int = DEFAULT_ORDER, ordering: tuple = ()) -> ParameterError | None:
    """The ParameterError refusing a case that is not precomputed, or None."""
    if not not_precomputed(model, resonance, order, ordering):
        return None
    return ParameterError("order", describe(order, ordering),
                          f"a precomputed case for the {model} model with resonance set {resonance}",
                          "deriving this one takes seconds to minutes, which the page does not do")
