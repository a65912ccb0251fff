"""Validated, immutable parameter sets of the elliptic-pivot pendulum with a sliding absorber.

Three views of one physical system live here, computed in exactly one place:

* :class:`Parameters` -- the physical inputs, named as in the paper (SI units).
* :class:`Reduced` -- the reduced parameters of Eq. (5) (``beta, ellc, W1, c1, c2, f,
  omega2, alpha``) plus the static sag and linear frequencies of each model.
* :class:`Scaled` -- the multiple-scales view of docs/physics.md section 4:
  ``phi = eps*gamma``, ``u = u_s + eps*xi``, ``c_j = eps**2 * c_j_hat``,
  ``f = eps**3 * f_hat``, ``a = eps**3 * a_hat``, ``b = eps**3 * b_hat``.

Initial absorber state convention: ``u0`` is the absorber's initial displacement from
the *static equilibrium of the model in use*, so ``u(0) = u_s + u0``.  This keeps a
parameter set meaningful across models (``u_s = 0`` for ``centered``, about 0.47 m for
``printed``/``exact`` with the default spring) and makes ``xi0 = u0/eps`` model-free.

This module imports numpy and scipy only.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from ..errors import ParameterError
from .preset_data import PRESETS
from .reduced import MODELS, Reduced, Scaled, reduced_of, static_sag

MODEL_NOTES = {
    "printed": "Eqs. (6)-(7) as printed: sin/cos truncated, constant -g kept, so the absorber sags by u_s.",
    "centered": ("Eqs. (6)-(7) with u measured from equilibrium (-g(1-phi^2/2) -> +g phi^2/2): "
                 "linear frequencies are exactly Eq. (5)'s."),
    "exact": ("Lagrange's equations of T and V (Eq. 2) with no truncation; pendulum inertia "
              "M/(m+M)+beta L^2 instead of Eq. (6)'s 1+beta L^2."),
    "linear": "The exact model linearised about its static equilibrium (for comparison with linear theory).",
}

PHYSICAL_NAMES = (
    "M", "m", "ell", "ell0", "g", "k1", "k2", "C1", "C2", "F", "Omega", "Omega1", "a", "b",
    "phi0", "dphi0", "u0", "du0", "eps",
)
SCALED_NAMES = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")

# scaled name -> (physical twin, power of eps).  The physical twin of c1_hat is C1 (through
# c1 = C1/(ell^2 (m+M))), of f_hat is F, of c2_hat is C2 (c2 = C2/m).
SCALED_TWIN = {
    "c1_hat": ("C1", 2), "c2_hat": ("C2", 2), "f_hat": ("F", 3), "a_hat": ("a", 3),
    "b_hat": ("b", 3), "gamma0": ("phi0", 1), "dgamma0": ("dphi0", 1), "xi0": ("u0", 1),
    "dxi0": ("du0", 1),
}

UNITS = {
    "M": "kg", "m": "kg", "ell": "m", "ell0": "m", "g": "m/s^2", "k1": "N/m", "k2": "N/m^3",
    "C1": "N m s", "C2": "N s/m", "F": "N m", "Omega": "rad/s", "Omega1": "rad/s", "a": "m",
    "b": "m", "phi0": "rad", "dphi0": "rad/s", "u0": "m", "du0": "m/s", "eps": "1",
}

DESCRIPTIONS = {
    "M": "pendulum bob mass", "m": "absorber mass", "ell": "pendulum length (pivot to bob)",
    "ell0": "absorber's natural distance beyond the bob", "g": "gravitational acceleration",
    "k1": "absorber spring, linear stiffness", "k2": "absorber spring, cubic stiffness",
    "C1": "pendulum viscous damping", "C2": "absorber viscous damping",
    "F": "torque amplitude F* of F(t) = F* cos(Omega1 t)", "Omega": "pivot angular velocity on the ellipse",
    "Omega1": "torque frequency", "a": "ellipse semi-axis along the vertical (x)",
    "b": "ellipse semi-axis along the horizontal (y)", "phi0": "initial angle",
    "dphi0": "initial angular velocity", "u0": "initial absorber offset from static equilibrium",
    "du0": "initial absorber velocity", "eps": "perturbation bookkeeping parameter",
}

_POSITIVE = ("M", "m", "ell", "g", "k1")
_NONNEGATIVE = ("ell0", "C1", "C2", "F", "Omega", "Omega1", "a", "b")
_BOUND = 1e6  # |value| cap for every input: beyond it nothing is physical here
PHI_MAX = 20.0  # |phi| (rad) beyond which a run is declared divergent


def _check_finite(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ParameterError(name, value, "a finite real number")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond float range (JSON 1e400-style)
        raise ParameterError(name, "<huge number>" if isinstance(value, int) else value,
                             "a finite real number") from None
    if not math.isfinite(v):
        raise ParameterError(name, value, "a finite real number")
    if abs(v) > _BOUND:
        raise ParameterError(name, value, f"|{name}| <= {_BOUND:g}")
    return v


def _f(default: float, doc: str = ""):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class Parameters:
    """Physical parameters and initial state of the system (SI units), validated on creation.

    Immutable and hashable, so it serves as a cache key; change it with
    :func:`dataclasses.replace` (which re-validates) or :meth:`with_values` (which also
    accepts the scaled names of :class:`Scaled`).

    Parameters
    ----------
    M, m : float
        Bob and absorber masses (kg), > 0.
    ell, ell0 : float
        Pendulum length (m), > 0, and absorber's natural extra distance (m), >= 0.
    g : float
        Gravity (m/s^2), > 0.
    k1, k2 : float
        Linear (N/m, > 0) and cubic (N/m^3) spring stiffness; a softening ``k2 < 0`` must
        still admit a static equilibrium.
    C1, C2 : float
        Viscous damping of pendulum (N m s) and absorber (N s/m), >= 0.
    F, Omega1 : float
        Torque amplitude F* (N m) and frequency (rad/s).
    a, b, Omega : float
        Ellipse semi-axes along the vertical and horizontal (m), pivot angular speed (rad/s).
    phi0, dphi0 : float
        Initial angle (rad) and angular velocity (rad/s).
    u0, du0 : float
        Initial absorber offset from the model's static equilibrium (m), and velocity (m/s).
    eps : float
        Bookkeeping parameter of the expansion, in (0, 0.5].
    """

    M: float = _f(2.0)
    m: float = _f(1.0)
    ell: float = _f(1.0)
    ell0: float = _f(0.5)
    g: float = _f(9.81)
    k1: float = _f(20.0)
    k2: float = _f(2.0)
    C1: float = _f(0.0)
    C2: float = _f(0.0)
    F: float = _f(0.0)
    Omega: float = _f(0.0)
    Omega1: float = _f(0.0)
    a: float = _f(0.0)
    b: float = _f(0.0)
    phi0: float = _f(0.1)
    dphi0: float = _f(0.0)
    u0: float = _f(0.0)
    du0: float = _f(0.0)
    eps: float = _f(0.1)

    def __post_init__(self):
        for f_ in fields(self):
            object.__setattr__(self, f_.name, _check_finite(f_.name, getattr(self, f_.name)))
        for n in _POSITIVE:
            v = getattr(self, n)
            if not v > 0:
                raise ParameterError(n, v, f"{n} > 0 {UNITS[n]}")
        for n in _NONNEGATIVE:
            v = getattr(self, n)
            if v < 0:
                raise ParameterError(n, v, f"{n} >= 0 {UNITS[n]}")
        if not (0 < self.eps <= 0.5):
            raise ParameterError("eps", self.eps, "0 < eps <= 0.5")
        if abs(self.phi0) > math.pi:
            raise ParameterError("phi0", self.phi0, "|phi0| <= pi rad")
        us = static_sag(self.k1, self.k2, self.m, self.g)  # raises for impossible k2
        # the absorber must stay beyond the pivot and on the stable side of a softening spring
        if self.ell + self.ell0 + self.u0 + min(us, 0.0) <= 0:
            raise ParameterError("u0", self.u0, f"u0 > {-(self.ell + self.ell0):g} m (absorber beyond the pivot)")
        if self.k2 < 0:
            umax = math.sqrt(self.k1 / (3 * -self.k2))
            if abs(self.u0) >= umax - us:
                raise ParameterError("u0", self.u0, f"|u0| < {umax - us:.6g} m (inside the softening spring's well)")

    # ---- views -------------------------------------------------------------------------
    @functools.cached_property
    def reduced(self) -> Reduced:
        # computed once per (immutable) instance: every kernel pack and MST evaluation reads it
        return reduced_of(self)

    @property
    def scaled(self) -> Scaled:
        e = self.eps
        r = self.reduced
        return Scaled(
            eps=e, c1_hat=r.c1 / e**2, c2_hat=r.c2 / e**2, f_hat=r.f / e**3, a_hat=self.a / e**3,
            b_hat=self.b / e**3, gamma0=self.phi0 / e, dgamma0=self.dphi0 / e, xi0=self.u0 / e,
            dxi0=self.du0 / e)

    def u_s(self, model: str = "centered") -> float:
        """Static sag (m) of ``model``: 0 for ``centered``, else the root of k1 u + k2 u^3 = m g."""
        _check_model(model)
        return 0.0 if model == "centered" else static_sag(self.k1, self.k2, self.m, self.g)

    def omega_linear(self, model: str = "centered") -> tuple[float, float]:
        """Linear frequencies (omega1, omega2) in rad/s about the static equilibrium of ``model``."""
        r = self.reduced
        return r.omega1_lin[model], r.omega2_lin[model]

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_scaled(cls, base: Parameters | None = None, **values) -> Parameters:
        """Build from a mix of physical and scaled names (scaled use ``eps`` of the result)."""
        return apply_overrides(base or cls(), values)

    def with_values(self, **values) -> Parameters:
        """Return a copy with physical and/or scaled values replaced (see :func:`apply_overrides`)."""
        return apply_overrides(self, values)

    @classmethod
    def preset(cls, name: str, model: str = "centered") -> Parameters:
        """A named preset, with its frequencies tuned to ``model``'s linear frequencies."""
        return build_preset(name, model)

    def as_dict(self) -> dict:
        return {f_.name: getattr(self, f_.name) for f_ in fields(self)}

    def to_json(self, model: str | None = None) -> str:
        return json.dumps(export_dict(self, model), indent=2)


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise ParameterError("model", model, "one of " + ", ".join(MODELS))


def _physical_from_scaled(base: Parameters, name: str, value: float, eps: float) -> tuple[str, float]:
    twin, power = SCALED_TWIN[name]
    small = value * eps**power
    mt = base.m + base.M
    if twin == "C1" or twin == "F":
        small *= base.ell**2 * mt  # c1 -> C1, f -> F*
    elif twin == "C2":
        small *= base.m
    return twin, small


def apply_overrides(base: Parameters, values: Mapping[str, Any]) -> Parameters:
    """Replace physical and/or scaled values of ``base``.

    Physical values are applied first (including ``eps`` and the masses and lengths that
    scaled conversions depend on); each scaled value then sets its physical twin at the new
    ``eps``.  Naming both a physical value and its scaled twin is an error, as is an unknown
    name.

    Raises
    ------
    ParameterError
        For unknown names, a physical/scaled clash, or any invalid resulting value.
    """
    phys, scal = {}, {}
    for k, v in values.items():
        if k in PHYSICAL_NAMES:
            phys[k] = v
        elif k in SCALED_NAMES:
            scal[k] = _check_finite(k, v)
        else:
            raise ParameterError(k, v, "a known parameter name: " + ", ".join(PHYSICAL_NAMES + SCALED_NAMES))
    for k in scal:
        twin = SCALED_TWIN[k][0]
        if twin in phys:
            raise ParameterError(k, scal[k], f"either {k} or its physical twin {twin}, not both")
    p = dataclasses.replace(base, **phys) if phys else base
    if scal:
        conv = dict(_physical_from_scaled(p, k, v, p.eps) for k, v in scal.items())
        p = dataclasses.replace(p, **conv)
    return p

def _tune_k1(base: Parameters, model: str, ratio: float) -> Parameters:
    """k1 such that omega2_lin = ratio * omega1_lin for ``model`` (both move with k1 via u_s)."""

    def gap(k1):
        p = dataclasses.replace(base, k1=k1)
        w1, w2 = p.omega_linear(model)
        return w2 - ratio * w1

    from scipy.optimize import brentq  # lazy: keeps scipy.optimize off the CLI's start-up path

    lo, hi = 0.05, 1e4
    return dataclasses.replace(base, k1=brentq(gap, lo, hi, xtol=1e-14, rtol=1e-14))


def build_preset(name: str, model: str = "centered", eps: float | None = None) -> Parameters:
    """The preset ``name`` of :data:`pendabsorb.model.preset_data.PRESETS`, tuned to ``model``;
    ``eps`` (default 0.1) is set before its scaled values are applied (docs/physics.md section 4)."""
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


def export_dict(p: Parameters, model: str | None = None) -> dict:
    """The JSON-able description written by ``pendabsorb info --json`` and read by ``--params``."""
    out = {"format": "pendabsorb-parameters", "version": 1, "parameters": p.as_dict(),
           "scaled": p.scaled.as_dict(), "reduced": p.reduced.as_dict()}
    if model is not None:
        out["model"] = model
    return out


MAX_PARAMS_BYTES = 1 << 20  # a parameter file is ~2 kB; beyond 1 MiB it is not one


def _clip(text: str, n: int = 200) -> str:
    text = str(text)
    return text if len(text) <= n else text[:n] + f"... ({len(text)} characters)"


def _read_params_file(path: str) -> str:
    """The text of a parameter file: a regular UTF-8 file of at most :data:`MAX_PARAMS_BYTES`.

    ``/dev/zero`` was read until memory ran out, a name with a NUL byte raised a bare ValueError.
    """
    import stat

    shown = _clip(path)
    try:
        st = os.stat(path)
    except (OSError, ValueError) as exc:  # ValueError: an embedded NUL byte, a lone surrogate
        raise ParameterError("--params", shown, "a readable JSON file", getattr(exc, "strerror", None) or str(exc)) \
            from None
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError("--params", shown, "a regular JSON file (not a directory, device or pipe)")
    if st.st_size > MAX_PARAMS_BYTES:
        raise ParameterError("--params", shown, f"a JSON file of at most {MAX_PARAMS_BYTES // 1024} KiB")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_PARAMS_BYTES + 1)
    except OSError as exc:
        raise ParameterError("--params", shown, "a readable JSON file", exc.strerror or str(exc)) from None
    if len(raw) > MAX_PARAMS_BYTES:  # it grew (or /proc-like sizes lie)
        raise ParameterError("--params", shown, f"a JSON file of at most {MAX_PARAMS_BYTES // 1024} KiB")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:  # a binary or latin-1 file: say so instead of a traceback
        raise ParameterError("--params", shown, "a UTF-8 text file of JSON") from None


def load_parameters(source: str | Mapping) -> tuple[Parameters, str | None]:
    """Read a parameter set in the format of :func:`export_dict` (a JSON string, path or dict).

    Only the ``parameters`` block is authoritative; ``scaled`` and ``reduced`` are derived and
    ignored.  A bare ``{name: value}`` mapping of physical names is accepted too.

    Returns
    -------
    (Parameters, model or None)
    """
    if isinstance(source, Mapping):
        data = source
    elif not isinstance(source, str):
        raise ParameterError("--params", type(source).__name__, "a JSON text, a file path or a mapping")
    else:
        text = source if source.lstrip().startswith("{") else _read_params_file(source)
        try:
            data = json.loads(text)
        except RecursionError:  # a nesting bomb such as "[[[[..." must not crash the CLI
            raise ParameterError("--params", "<file>", "valid JSON nested at most a few levels deep") from None
        except ValueError as exc:  # JSONDecodeError, and an integer of more than 4300 digits
            allowed = "valid JSON" if isinstance(exc, json.JSONDecodeError) else \
                "valid JSON whose numbers have at most 4300 digits"
            raise ParameterError("--params", "<file>", allowed, _clip(str(exc))) from None
    if not isinstance(data, Mapping):
        raise ParameterError("--params", type(data).__name__, "a JSON object")
    block = data.get("parameters", data) if "format" in data or "parameters" in data else data
    if not isinstance(block, Mapping):
        raise ParameterError("parameters", type(block).__name__, "a JSON object of name: number")
    for k, v in block.items():
        if k not in PHYSICAL_NAMES:
            raise ParameterError(k, v, "a physical parameter name: " + ", ".join(PHYSICAL_NAMES))
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ParameterError(k, v if isinstance(v, (type(None), bool)) else _clip(repr(v)), "a number")
    model = data.get("model")
    if model is not None:
        _check_model(model)
    return Parameters(**block), model


def tidy(obj, digits: int = 12):
    """``obj`` with every float rounded to ``digits`` significant digits (nested dicts and lists).

    For the parameter values written beside results: a preset's ``C1`` computed as
    ``0.015000000000000003`` is written ``0.015`` (JSON writes the shortest repr of the rounded
    value).  Data columns are never passed through this: they keep full precision.
    """
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}") if math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: tidy(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [tidy(v, digits) for v in obj]
    return obj
