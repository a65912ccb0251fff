"""The named parameter sets as data: what each one is, its scaled values and its tuning.

Presets are written in the scaled variables of docs/physics.md section 4 (O(1) hatted values at
a given ``eps``), so every small effect is ordered as the third-order expansion assumes.  They
are built (tuned to a model's linear frequencies) by :func:`pendabsorb.model.presets.preset`.
This module imports nothing from the rest of the package, so :mod:`.parameters` can read it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    resonance: str  # the resonance set of the perturbation engine that matches it
    scaled: dict
    tune: str  # which frequency relation is enforced for the chosen model
    physical: dict = dataclasses.field(default_factory=dict)
    # the resonance curve that shows this preset's physics: the parameter on its axis, and its
    # range as multiples (start, stop) of that parameter's value (None: the page's span around a
    # frequency, or 0 to 3 times an amplitude)
    curve_vary: str = "Omega1"
    curve_range: tuple | None = None


def _internal(tuning: str, description: str) -> Preset:
    """A torque-forced preset at the internal resonance ``tuning`` (its k1 tuned, a linear spring)."""
    return Preset(tuning, description, f"primary,{tuning}", dict(gamma0=0.5, xi0=0.2, c1_hat=0.5, c2_hat=0.5,
                                                                   f_hat=1.0), tuning, dict(k2=0.0))


PRESETS = {
    p.name: p
    for p in (
        Preset("free",
               "Free conservative motion (no damping, no forcing, fixed pivot): nothing decays -- the "
               "numerical envelopes in the amplitude plot keep their level -- and the pendulum's frequency "
               "depends on its amplitude. Nothing is driven, so there is no resonance curve.",
               "none", dict(gamma0=1.0, xi0=0.5, c1_hat=0.0, c2_hat=0.0, f_hat=0.0), "none"),
        Preset("primary",
               "Primary external resonance, Omega1 = omega1: the torque drives the pendulum at its own "
               "frequency. With the centered and exact models the resonance curve leans to the right "
               "(hardening: its peak and folds lie just above omega1); with the printed model it leans "
               "slightly left. The peak's height is set by damping.",
               "primary", dict(gamma0=0.5, xi0=0.0, c1_hat=0.5, c2_hat=0.5, f_hat=1.0), "primary"),
        _internal("internal-1to1",
                  "1:1 'tuned' absorber, omega2 = omega1, forced at Omega1 = omega1. The u-equation has "
                  "only even powers of phi, so at first order the absorber does nothing: it wakes only "
                  "by parametric excitation once the pendulum amplitude passes a threshold."),
        _internal("internal-2to1",
                  "2:1 autoparametric tuning, omega2 = 2 omega1, forced at Omega1 = omega1: this "
                  "mechanism's natural tuning. Energy flows between pendulum and absorber at O(eps); "
                  "forced responses bend both ways with hysteresis."),
        Preset("pivot",
               "Pivot-driven pendulum: the pivot runs on an ellipse at Omega = omega1, and the horizontal "
               "semi-axis b drives the pendulum like a torque; the vertical axis a adds a parametric "
               "term beyond third order.",
               "pivot-pendulum", dict(gamma0=0.2, xi0=0.0, c1_hat=0.5, c2_hat=0.5, f_hat=0.0, a_hat=0.5,
                                      b_hat=1.0), "pivot-pendulum", curve_vary="Omega"),
        Preset("saturation",
               "Saturation: 2:1 tuning with the pivot's vertical motion a driving the absorber at "
               "Omega = omega2. Past a threshold the absorber amplitude is capped and the pendulum "
               "answers at Omega/2 (period 2T).",
               "pivot-absorber,internal-2to1", dict(gamma0=0.3, xi0=0.1, c1_hat=0.5, c2_hat=0.5,
                                                    a_hat=2.0, f_hat=0.0), "pivot-absorber,internal-2to1",
               dict(k2=0.0), curve_vary="a", curve_range=(0.0, 3.0)),
    )
}


def describe() -> list[tuple[str, str]]:
    """(name, description) of every preset."""
    return [(p.name, p.description) for p in PRESETS.values()]

