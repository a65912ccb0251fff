"""The dashboard's control state: param-declared, with units, soft ranges, steps and docs.

:class:`LabState` holds every control of the page (nothing of Bokeh); :meth:`LabState.to_parameters`
is the ONE place where the controls become a :class:`~pendabsorb.parameters.Parameters`, and
:meth:`LabState.values_from` the one place where a parameter set becomes control values.

Numeric parameters carry only *soft* bounds (the slider's range): a typed value outside them is
passed on, and :class:`~pendabsorb.parameters.Parameters` decides -- so a bad value produces the
core's own :class:`~pendabsorb.errors.ParameterError` message in the page.
"""

from __future__ import annotations

import dataclasses

import param

from ..parameters import DESCRIPTIONS, MODEL_NOTES, MODELS, UNITS, Parameters
from ..presets import PRESETS
from ..service import RunRequest, resonance_names

# physical values shared by both entry forms
COMMON = ("eps", "Omega1", "Omega", "M", "m", "ell", "ell0", "k1", "k2")
# the small quantities and the initial state: scaled names and their physical twins, in order
SCALED = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")
PHYSICAL = ("C1", "C2", "F", "a", "b", "phi0", "dphi0", "u0", "du0")
NUMERIC = COMMON + SCALED + PHYSICAL
RUN = ("t_end", "points")
VARY = ("Omega1", "Omega", "F", "a", "b")

# widget labels (Unicode: they render without a math library) and units
LABELS = {
    "eps": "ε", "c1_hat": "ĉ₁", "c2_hat": "ĉ₂", "f_hat": "f̂", "a_hat": "â", "b_hat": "b̂",
    "gamma0": "γ(0)", "dgamma0": "γ′(0)", "xi0": "ξ(0)", "dxi0": "ξ′(0)",
    "C1": "C₁", "C2": "C₂", "F": "F*", "a": "a", "b": "b", "phi0": "φ(0)", "dphi0": "φ′(0)",
    "u0": "u(0) − u_s", "du0": "u′(0)", "Omega1": "Ω₁", "Omega": "Ω", "M": "M", "m": "m",
    "ell": "ℓ", "ell0": "ℓ₀", "k1": "k₁", "k2": "k₂", "t_end": "t_end", "points": "points",
}
SCALED_DOC = {
    "c1_hat": "pendulum damping, scaled: c1 = eps^2 c1_hat",
    "c2_hat": "absorber damping, scaled: c2 = eps^2 c2_hat",
    "f_hat": "torque amplitude, scaled: f = eps^3 f_hat",
    "a_hat": "vertical ellipse semi-axis, scaled: a = eps^3 a_hat",
    "b_hat": "horizontal ellipse semi-axis, scaled: b = eps^3 b_hat",
    "gamma0": "initial angle, scaled: phi(0) = eps gamma(0)",
    "dgamma0": "initial angular velocity, scaled: phi'(0) = eps gamma'(0)",
    "xi0": "initial absorber offset, scaled: u(0) - u_s = eps xi(0)",
    "dxi0": "initial absorber velocity, scaled: u'(0) = eps xi'(0)",
}
UNITS_ALL = dict(UNITS, t_end="s", points="1", **{k: "1" for k in SCALED})


def label(name: str) -> str:
    """Widget label with unit, e.g. ``"Ω₁ (rad/s)"``."""
    u = UNITS_ALL.get(name, "1")
    return LABELS[name] + ("" if u == "1" else f" ({u})")


def doc(name: str) -> str:
    return SCALED_DOC.get(name) or DESCRIPTIONS.get(name, name)


def _num(default, lo, hi, step, name):
    return param.Number(default=default, softbounds=(lo, hi), step=step, doc=doc(name), label=label(name))


_DEF = Parameters.preset("primary", "centered")
_DS = _DEF.scaled


class LabState(param.Parameterized):
    """Every control of the dashboard (per session).  Defaults: the ``primary`` preset."""

    entry = param.Selector(default="scaled", objects=["scaled", "physical"], label="entry form", doc=(
        "scaled: set eps and the O(1) hatted values (physical values follow); physical: set the SI "
        "values directly (eps only orders the expansion)"))
    model = param.Selector(default="centered", objects=list(MODELS), doc="equation set")
    resonance = param.Selector(default="primary", objects=list(resonance_names()), doc=(
        "resonance relations the multiple-scales solution is built for"))
    preset = param.Selector(default="primary", objects=list(PRESETS) + ["custom"], doc="named parameter set")
    locked = param.Boolean(default=False, label="show response with absorber locked (u ≡ u_s)", doc=(
        "overlay the pendulum's response with the absorber clamped at its static equilibrium"))
    vary = param.Selector(default="Omega1", objects=list(VARY), label="resonance curve: vary", doc=(
        "parameter on the horizontal axis of the resonance curve"))

    eps = _num(_DEF.eps, 0.01, 0.3, 0.005, "eps")
    Omega1 = _num(_DEF.Omega1, 0.0, 10.0, 0.005, "Omega1")
    Omega = _num(_DEF.Omega, 0.0, 10.0, 0.005, "Omega")
    M = _num(_DEF.M, 0.1, 10.0, 0.1, "M")
    m = _num(_DEF.m, 0.1, 10.0, 0.1, "m")
    ell = _num(_DEF.ell, 0.1, 5.0, 0.05, "ell")
    ell0 = _num(_DEF.ell0, 0.0, 2.0, 0.05, "ell0")
    k1 = _num(_DEF.k1, 1.0, 200.0, 0.5, "k1")
    k2 = _num(_DEF.k2, -5.0, 50.0, 0.5, "k2")

    c1_hat = _num(_DS.c1_hat, 0.0, 5.0, 0.05, "c1_hat")
    c2_hat = _num(_DS.c2_hat, 0.0, 5.0, 0.05, "c2_hat")
    f_hat = _num(_DS.f_hat, 0.0, 5.0, 0.05, "f_hat")
    a_hat = _num(_DS.a_hat, 0.0, 5.0, 0.05, "a_hat")
    b_hat = _num(_DS.b_hat, 0.0, 5.0, 0.05, "b_hat")
    gamma0 = _num(_DS.gamma0, -3.0, 3.0, 0.05, "gamma0")
    dgamma0 = _num(_DS.dgamma0, -3.0, 3.0, 0.05, "dgamma0")
    xi0 = _num(_DS.xi0, -3.0, 3.0, 0.05, "xi0")
    dxi0 = _num(_DS.dxi0, -3.0, 3.0, 0.05, "dxi0")

    C1 = _num(_DEF.C1, 0.0, 0.5, 0.001, "C1")
    C2 = _num(_DEF.C2, 0.0, 0.5, 0.001, "C2")
    F = _num(_DEF.F, 0.0, 0.1, 0.0005, "F")
    a = _num(_DEF.a, 0.0, 0.05, 0.0005, "a")
    b = _num(_DEF.b, 0.0, 0.05, 0.0005, "b")
    phi0 = _num(_DEF.phi0, -1.0, 1.0, 0.005, "phi0")
    dphi0 = _num(_DEF.dphi0, -1.0, 1.0, 0.005, "dphi0")
    u0 = _num(_DEF.u0, -0.3, 0.3, 0.005, "u0")
    du0 = _num(_DEF.du0, -1.0, 1.0, 0.005, "du0")

    t_end = param.Number(default=200.0, softbounds=(10.0, 1000.0), step=10.0, label=label("t_end"),
                         doc="end of the time window (s); runs start at t = 0")
    points = param.Integer(default=5000, softbounds=(200, 20000), step=100, label=label("points"),
                           doc="number of evenly spaced samples")

    # ---- the one mapping between controls and Parameters ----------------------------------
    def to_parameters(self) -> Parameters:
        """The :class:`Parameters` these controls describe (raises ``ParameterError``).

        In the *scaled* form the common values and ``eps`` are applied first and each hatted
        value then sets its physical twin at that ``eps`` (physics.md section 4); in the
        *physical* form the SI values are used as they are.
        """
        base = Parameters(**{k: getattr(self, k) for k in COMMON})
        if self.entry == "scaled":
            return base.with_values(**{k: getattr(self, k) for k in SCALED})
        return dataclasses.replace(base, **{k: getattr(self, k) for k in PHYSICAL})

    def request(self) -> RunRequest:
        """The run these controls ask for (raises ``ParameterError``)."""
        return RunRequest(self.to_parameters(), model=self.model, resonance=self.resonance, t_end=float(self.t_end),
                          points=int(self.points), locked=bool(self.locked))

    @staticmethod
    def values_from(p: Parameters) -> dict:
        """Control values (both entry forms) describing ``p``."""
        out = {k: getattr(p, k) for k in COMMON + PHYSICAL}
        out.update(p.scaled.as_dict())
        return out

    def model_note(self) -> str:
        return MODEL_NOTES[self.model]

    def preset_note(self) -> str:
        pr = PRESETS.get(self.preset)
        return pr.description if pr else "Custom values (no preset): edit any control."
