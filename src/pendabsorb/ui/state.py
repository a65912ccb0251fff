"""The dashboard's control state: param-declared, with units, soft ranges, steps and docs.

:class:`LabState` holds every control of the page (nothing of Bokeh); :meth:`LabState.to_parameters`
is the ONE place where the controls become a :class:`~pendabsorb.model.parameters.Parameters`, and
:meth:`LabState.values_from` the one place where a parameter set becomes control values.

Numeric parameters carry only *soft* bounds (the slider's range): a typed value outside them is
passed on, and :class:`~pendabsorb.model.parameters.Parameters` decides -- so a bad value produces the
core's own :class:`~pendabsorb.errors.ParameterError` message in the page.
"""

from __future__ import annotations

import dataclasses
import math
import re
from urllib.parse import parse_qsl, urlencode

import param

from ..model.parameters import DESCRIPTIONS, MODEL_NOTES, MODELS, UNITS, Parameters
from ..model.presets import PRESETS
from ..service import RunRequest, resonance_names
from ..service.curves import CURVE_VARY

# physical values shared by both entry forms
COMMON = ("eps", "Omega1", "Omega", "M", "m", "ell", "ell0", "k1", "k2")
# the small quantities and the initial state: scaled names and their physical twins, in order
SCALED = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")
PHYSICAL = ("C1", "C2", "F", "a", "b", "phi0", "dphi0", "u0", "du0")
NUMERIC = COMMON + SCALED + PHYSICAL
RUN = ("t_end", "points")
VARY = CURVE_VARY  # what a resonance curve can vary: the service's list, not a copy of it
ORDERS = (3, 4, 5)  # orders of the multiple-scales expansion the engine offers (docs/engine.md)
DAMPING = ("c1", "c2")  # the small parameters whose ordering the page offers (ε² or ε)
EXPONENTS = {"ε² (default)": 2, "ε": 1}  # the damping's eps exponent, as the buttons name it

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


# The page's range of each numeric control: the slider's ends, what its number box accepts and
# what a page address may set -- one range, shown next to the slider.  Inside what Parameters
# accepts (eps in (0, 0.5], |phi0| <= pi, ...), wide enough for every preset on every model.
LIMITS = {
    "eps": (0.01, 0.5), "Omega1": (0.0, 20.0), "Omega": (0.0, 20.0), "M": (0.05, 20.0), "m": (0.05, 20.0),
    "ell": (0.05, 5.0), "ell0": (0.0, 2.0), "k1": (0.5, 500.0), "k2": (-10.0, 100.0),
    "c1_hat": (0.0, 10.0), "c2_hat": (0.0, 10.0), "f_hat": (0.0, 10.0), "a_hat": (0.0, 10.0), "b_hat": (0.0, 10.0),
    "gamma0": (-5.0, 5.0), "dgamma0": (-5.0, 5.0), "xi0": (-5.0, 5.0), "dxi0": (-5.0, 5.0),
    "C1": (0.0, 1.0), "C2": (0.0, 1.0), "F": (0.0, 0.5), "a": (0.0, 0.1), "b": (0.0, 0.1),
    "phi0": (-3.0, 3.0), "dphi0": (-5.0, 5.0), "u0": (-0.5, 0.5), "du0": (-2.0, 2.0),
    "t_end": (1.0, 5000.0), "points": (100, 50000),
}


def page_range(name: str) -> tuple[float, float]:
    """``(lo, hi)`` a control accepts; ``t_end`` and ``points`` within this server's caps too."""
    lo, hi = LIMITS[name]
    if name in ("t_end", "points"):
        from ..service import limits

        cap = limits.current().max_t_end if name == "t_end" else limits.current().max_points
        hi = type(hi)(min(hi, cap))
    return lo, hi


def short(x: float) -> str:
    """``x`` as a user should read it: at most 12 significant digits, the shortest text that
    reads back as that rounded value (``26.159999999999997`` -> ``26.16``, ``2.0`` -> ``2``).

    For display and links only; computations keep the full float."""
    x = float(x)
    if not math.isfinite(x):
        return repr(x)
    r = float(f"{x:.12g}")
    if r == 0.0:
        return "0"
    if r.is_integer() and abs(r) < 1e15:
        return str(int(r))
    return repr(r)


def _num(default, name, step):
    lo, hi = LIMITS[name]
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

    eps = _num(_DEF.eps, "eps", 0.005)
    Omega1 = _num(_DEF.Omega1, "Omega1", 0.005)
    Omega = _num(_DEF.Omega, "Omega", 0.005)
    M = _num(_DEF.M, "M", 0.1)
    m = _num(_DEF.m, "m", 0.1)
    ell = _num(_DEF.ell, "ell", 0.05)
    ell0 = _num(_DEF.ell0, "ell0", 0.05)
    k1 = _num(_DEF.k1, "k1", 0.5)
    k2 = _num(_DEF.k2, "k2", 0.5)

    c1_hat = _num(_DS.c1_hat, "c1_hat", 0.05)
    c2_hat = _num(_DS.c2_hat, "c2_hat", 0.05)
    f_hat = _num(_DS.f_hat, "f_hat", 0.05)
    a_hat = _num(_DS.a_hat, "a_hat", 0.05)
    b_hat = _num(_DS.b_hat, "b_hat", 0.05)
    gamma0 = _num(_DS.gamma0, "gamma0", 0.05)
    dgamma0 = _num(_DS.dgamma0, "dgamma0", 0.05)
    xi0 = _num(_DS.xi0, "xi0", 0.05)
    dxi0 = _num(_DS.dxi0, "dxi0", 0.05)

    C1 = _num(_DEF.C1, "C1", 0.001)
    C2 = _num(_DEF.C2, "C2", 0.001)
    F = _num(_DEF.F, "F", 0.0005)
    a = _num(_DEF.a, "a", 0.0005)
    b = _num(_DEF.b, "b", 0.0005)
    phi0 = _num(_DEF.phi0, "phi0", 0.005)
    dphi0 = _num(_DEF.dphi0, "dphi0", 0.005)
    u0 = _num(_DEF.u0, "u0", 0.005)
    du0 = _num(_DEF.du0, "du0", 0.005)

    # the multiple-scales case (docs/physics.md §4): the expansion's order and the eps exponent of
    # each damping (2: the default c_j = eps^2 c_j_hat; 1: c_j = eps c_j_hat)
    order = param.Selector(default=3, objects=list(ORDERS), label="order of the expansion", doc=(
        "order N of the multiple-scales solution: corrections to O(eps^(N-1))"))
    c1_order = param.Selector(default=2, objects=EXPONENTS, label="ordering of c1", doc=(
        "eps exponent of the pendulum damping: c1 = eps^2 c1_hat (default) or eps c1_hat"))
    c2_order = param.Selector(default=2, objects=EXPONENTS, label="ordering of c2", doc=(
        "eps exponent of the absorber damping: c2 = eps^2 c2_hat (default) or eps c2_hat"))

    t_end = param.Number(default=200.0, softbounds=LIMITS["t_end"], step=10.0, label=label("t_end"),
                         doc="end of the time window (s); runs start at t = 0")
    points = param.Integer(default=5000, softbounds=LIMITS["points"], step=100, label=label("points"),
                           doc="number of evenly spaced samples")

    # ---- the one mapping between controls and Parameters ----------------------------------
    def to_parameters(self) -> Parameters:
        """The :class:`Parameters` these controls describe (raises ``ParameterError``).

        In the *scaled* form the common values and ``eps`` are applied first and each hatted
        value then sets its physical twin at that ``eps`` (docs/physics.md §4); in the
        *physical* form the SI values are used as they are.
        """
        base = Parameters(**{k: getattr(self, k) for k in COMMON})
        if self.entry == "scaled":
            return base.with_values(**{k: getattr(self, k) for k in SCALED})
        return dataclasses.replace(base, **{k: getattr(self, k) for k in PHYSICAL})

    def request(self) -> RunRequest:
        """The run these controls ask for (raises ``ParameterError``)."""
        return RunRequest(self.to_parameters(), model=self.model, resonance=self.resonance, t_end=float(self.t_end),
                          points=int(self.points), locked=bool(self.locked), order=int(self.order),
                          ordering=self.ordering())

    def ordering(self) -> tuple:
        """The non-default eps exponents of the damping, as the service's ``(name, exponent)`` pairs."""
        return tuple((k, int(getattr(self, f"{k}_order"))) for k in DAMPING if getattr(self, f"{k}_order") != 2)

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


# ------------------------------------------------------------------------------------------
# the page address: what it holds, and reading it back (validated, every refusal named)
# ------------------------------------------------------------------------------------------
URL_MAX_CHARS = 64  # a longer value is refused unread (Python's int() of 5000 digits raises)
# choices of the full-equation card (ui.fullcurves.FullOptions.method) as short words in the address
FULL_METHODS = {"orbits": "periodic orbits + Floquet stability", "sweep": "settled up/down sweep"}
# address key -> (FullOptions parameter, page range) of the full-equation card's numbers
FULL_NUMBERS = {"full_points": ("points", (10, 400)), "periods": ("periods", (1, 2000)),
                "skip": ("skip", (0, 2000))}
CHOICE_KEYS = ("preset", "model", "resonance", "entry", "vary")
URL_ORDER = (("preset", "model", "resonance", "entry", "locked", "vary") + COMMON + SCALED + PHYSICAL + RUN
             + ("order", "ordering", "full_method") + tuple(FULL_NUMBERS))
# "ordering" in the address: the damping ordered at eps, as the CLI's --ordering spells it ("c2=1", "c1=1,c2=1")
ORDERING_TEXT = "c1=1, c2=1 or c1=1,c2=1 (the damping ordered at ε; left out: both at ε²)"
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d{1,3})?", re.ASCII)  # ASCII digits only: no ∞, no full-width
_WHOLE = re.compile(r"[+-]?\d{1,9}", re.ASCII)


def _choices(name: str) -> list[str]:
    return list(LabState.param[name].objects)


def allowed_text(name: str) -> str:
    """The allowed values of address key ``name``, in words (for messages)."""
    if name in CHOICE_KEYS:
        return "one of " + ", ".join(_choices(name))
    if name == "locked":
        return "true or false"
    if name == "full_method":
        return "one of " + ", ".join(FULL_METHODS)
    if name == "order":
        return "3, 4 or 5"
    if name == "ordering":
        return ORDERING_TEXT
    if name in FULL_NUMBERS:
        lo, hi = FULL_NUMBERS[name][1]
        return f"a whole number from {lo} to {hi}"
    lo, hi = page_range(name)
    if name == "points":
        return f"a whole number from {lo} to {hi}"
    u = UNITS_ALL.get(name, "1")
    return f"a number from {short(lo)} to {short(hi)}" + ("" if u == "1" else f" {u}")


def url_query(st: LabState, full: dict | None = None) -> str:
    """The address query (no ``?``) that restores ``st``: every control of the active entry form,
    numbers rounded for reading (:func:`short`); ``full``: the full-equation card's values
    (``full_method``, ``full_points``, ``periods``, ``skip``) when it has any."""
    out = []
    active = SCALED if st.entry == "scaled" else PHYSICAL
    for k in URL_ORDER:
        if k in SCALED + PHYSICAL and k not in active:
            continue
        if k in ("order", "ordering"):  # only when not the default (3, both damping at eps^2)
            v = st.order if k == "order" else ",".join(f"{n}={e}" for n, e in st.ordering())
            if v not in (3, ""):
                out.append((k, str(v)))
            continue
        if k == "full_method" or k in FULL_NUMBERS:
            if full and k in full:
                v = full[k]
                out.append((k, str(int(v)) if k in FULL_NUMBERS else str(v)))
            continue
        v = getattr(st, k)
        if isinstance(v, bool):
            out.append((k, "true" if v else "false"))
        elif k == "points":
            out.append((k, str(int(v))))
        elif isinstance(v, (int, float)):
            out.append((k, short(v)))
        else:
            out.append((k, str(v)))
    return urlencode(out)


def _shown(v: str) -> str:
    return repr(v) if len(v) <= 24 else repr(v[:20] + "…")


def parse_url(search: str) -> tuple[dict, list[str]]:
    """Read a page address's query into control values, validating every key.

    Parameters
    ----------
    search : str
        ``window.location.search`` (with or without the leading ``?``).

    Returns
    -------
    values : dict
        ``name -> value`` of every valid key (typed: str, bool, float, int); the full-equation
        card's keys keep their address names (``full_method``, ``full_points``, ``periods``, ``skip``).
    problems : list of str
        One phrase per refused key, naming the key as typed and what it allows.  A key given twice
        is refused (which one was meant?); a value longer than :data:`URL_MAX_CHARS` is refused unread.
    """
    q = search[1:] if search.startswith("?") else search
    pairs = parse_qsl(q, keep_blank_values=True, max_num_fields=200) if q else []
    seen: dict[str, list[str]] = {}
    for k, v in pairs:
        seen.setdefault(k, []).append(v)
    values, problems = {}, []
    for k, vs in seen.items():
        shown_k = k if len(k) <= 24 and k.isprintable() else repr(k[:20] + ("…" if len(k) > 20 else ""))
        if k not in URL_ORDER:
            problems.append(f"{shown_k} (not a setting of this page)")
            continue
        if len(vs) > 1:
            problems.append(f"{k} (given {len(vs)} times: give it once)")
            continue
        v = vs[0].strip()
        if len(v) > URL_MAX_CHARS:
            problems.append(f"{k} (a value of {len(v)} characters; {allowed_text(k)})")
            continue
        ok, val = _read_value(k, v)
        if ok:
            values[k] = val
        else:
            problems.append(f"{k} = {_shown(v)} ({allowed_text(k)})")
    return values, problems


def _read_value(k: str, v: str):
    if k in CHOICE_KEYS:
        return (v in _choices(k)), v
    if k == "locked":
        return (v.lower() in ("true", "false")), v.lower() == "true"
    if k == "full_method":
        return (v in FULL_METHODS), v
    if k == "order":
        return (v in ("3", "4", "5")), (int(v) if v in ("3", "4", "5") else None)
    if k == "ordering":
        return _read_ordering(v)
    if k in FULL_NUMBERS or k == "points":
        lo, hi = FULL_NUMBERS[k][1] if k in FULL_NUMBERS else page_range(k)
        if not _WHOLE.fullmatch(v):
            return False, None
        n = int(v)
        return lo <= n <= hi, n
    if not _NUMBER.fullmatch(v):
        return False, None
    x = float(v)
    lo, hi = page_range(k)
    return (math.isfinite(x) and lo <= x <= hi), x


def _read_ordering(v: str):
    """``"c2=1"``, ``"c1=1,c2=1"`` -> ``{"c1_order": 1, "c2_order": 1}`` (each damping named once, at ε or ε²)."""
    out = {}
    for item in v.split(","):
        name, sep, exp = item.strip().partition("=")
        if not sep or name not in DAMPING or exp.strip() not in ("1", "2") or f"{name}_order" in out:
            return False, None
        out[f"{name}_order"] = int(exp)
    return True, out
