"""Named parameter sets, each tuned to the linear frequencies of the model it is asked for.

Presets are written in the scaled variables of physics.md section 4 (O(1) hatted values at
a given ``eps``), so every small effect is ordered as the third-order expansion assumes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import ParameterError
from .parameters import Parameters, _check_model, apply_overrides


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
        Preset("internal-1to1",
               "1:1 'tuned' absorber, omega2 = omega1, forced at Omega1 = omega1. The u-equation has "
               "only even powers of phi, so at first order the absorber does nothing: it wakes only "
               "by parametric excitation once the pendulum amplitude passes a threshold.",
               "primary,internal-1to1", dict(gamma0=0.5, xi0=0.2, c1_hat=0.5, c2_hat=0.5, f_hat=1.0),
               "internal-1to1", dict(k2=0.0)),
        Preset("internal-2to1",
               "2:1 autoparametric tuning, omega2 = 2 omega1, forced at Omega1 = omega1: this "
               "mechanism's natural tuning. Energy flows between pendulum and absorber at O(eps); "
               "forced responses bend both ways with hysteresis.",
               "primary,internal-2to1", dict(gamma0=0.5, xi0=0.2, c1_hat=0.5, c2_hat=0.5, f_hat=1.0),
               "internal-2to1", dict(k2=0.0)),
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


def _tune_k1(base: Parameters, model: str, ratio: float) -> Parameters:
    """k1 such that omega2_lin = ratio * omega1_lin for ``model`` (both move with k1 via u_s)."""

    def gap(k1):
        p = dataclasses.replace(base, k1=k1)
        w1, w2 = p.omega_linear(model)
        return w2 - ratio * w1

    from scipy.optimize import brentq  # lazy: keeps scipy.optimize off the CLI's start-up path

    lo, hi = 0.05, 1e4
    return dataclasses.replace(base, k1=brentq(gap, lo, hi, xtol=1e-14, rtol=1e-14))


def preset(name: str, model: str = "centered", eps: float | None = None) -> Parameters:
    """The preset ``name``, tuned to ``model``; ``eps`` (default 0.1) is set before scaling."""
    _check_model(model)
    if name not in PRESETS:
        raise ParameterError("preset", name, "one of " + ", ".join(PRESETS))
    pr = PRESETS[name]
    base = Parameters(eps=0.1 if eps is None else eps, **pr.physical)
    tune = pr.tune
    if "internal-1to1" in tune:
        base = _tune_k1(base, model, 1.0)
    elif "internal-2to1" in tune:
        base = _tune_k1(base, model, 2.0)
    w1, w2 = base.omega_linear(model)
    if tune in ("primary", "internal-1to1", "internal-2to1"):
        base = dataclasses.replace(base, Omega1=w1)
    if tune == "pivot-pendulum":
        base = dataclasses.replace(base, Omega=w1)
    if tune.startswith("pivot-absorber"):
        base = dataclasses.replace(base, Omega=w2)
    return apply_overrides(base, pr.scaled)


def describe() -> list[tuple[str, str]]:
    return [(p.name, p.description) for p in PRESETS.values()]

