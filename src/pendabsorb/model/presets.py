"""Named parameter sets, each tuned to the linear frequencies of the model it is asked for.

Presets are written in the scaled variables of docs/physics.md section 4 (O(1) hatted values at
a given ``eps``), so every small effect is ordered as the third-order expansion assumes.  The
table is :mod:`.preset_data`; the tuning is :func:`pendabsorb.model.parameters.build_preset`.
"""

from __future__ import annotations

from .parameters import Parameters, build_preset
from .preset_data import PRESETS, Preset, describe

__all__ = ["PRESETS", "Preset", "preset", "describe"]


def preset(name: str, model: str = "centered", eps: float | None = None) -> Parameters:
    """The preset ``name``, tuned to ``model``; ``eps`` (default 0.1) is set before scaling."""
    return build_preset(name, model, eps)
