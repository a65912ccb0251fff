"""Validated, immutable parameter sets of the elliptic-pivot pendulum with a sliding absorber.

Three views of one physical system live here, computed in exactly one place:

* :class:`Parameters` -- the physical inputs, named as in the paper (SI units).
* :class:`Reduced` -- the reduced parameters of Eq. (5) (``beta, ellc, W1, c1, c2, f,
  omega2, alpha``) plus the static sag and linear frequencies of each model.
* :class:`Scaled` -- the multiple-scales view of physics.md section 4:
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

MODELS = ("printed", "centered", "exact", "linear")
"""Equation sets: Eqs. (6)-(7) as printed; the paper's centred reading; Lagrange exact;
the exact model linearised about its static equilibrium."""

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
SAG_MAX = 1e3  # m: a static sag beyond this means a spring too soft to hold the absorber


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


def static_sag(k1: float, k2: float, m: float, g: float) -> float:
    """Static absorber stretch u_s (m) solving ``k1 u + k2 u**3 = m g`` on the stable branch.

    Raises
    ------
    ParameterError
        When the softening cubic (``k2 < 0``) is too strong for any stable equilibrium.
    """
    w2, al = k1 / m, k2 / m
    if m * g / k1 > SAG_MAX and (k2 <= 0 or (m * g / k2) ** (1 / 3) > SAG_MAX):
        raise ParameterError("k1", k1, f"k1 >= {m * g / SAG_MAX:.6g} N/m for these m, g, k2",
                             f"the spring is too soft: the static sag would exceed {SAG_MAX:g} m")
    if al == 0.0:
        return g / w2
    if al < 0:
        # k1 u + k2 u^3 peaks at u* = sqrt(k1/(3|k2|)); the stable root lies below it.
        ustar = math.sqrt(w2 / (3 * -al))
        peak = 2.0 / 3.0 * w2 * ustar  # = w2 u* + al u*^3, without overflowing u*^3
        if peak <= g * (1 + 1e-9):
            kmin = -(4 * k1**3) / (27 * (m * g) ** 2)
            raise ParameterError(
                "k2", k2, f"k2 > {kmin:.6g} N/m^3 for these k1, m, g",
                "no static equilibrium of the absorber exists: the softening spring cannot carry m g")
        # on [0, u*] the force is >= 2/3 of the linear one, so the root is below 1.5 g/w2
        lo, hi = g / w2, min(ustar, 1.5 * g / w2)
    else:  # the root lies below both the linear and the pure-cubic sag
        lo, hi = 0.0, min(g / w2, (g / al) ** (1.0 / 3.0))
    # Newton from the linear guess, safeguarded by bisection on [lo, hi].
    u = min(g / w2, hi)
    for _ in range(200):
        r = w2 * u + al * u**3 - g
        if r > 0:
            hi = u
        else:
            lo = u
        d = w2 + 3 * al * u * u
        un = u - r / d if d > 0 else 0.5 * (lo + hi)
        if not (lo < un < hi):
            un = 0.5 * (lo + hi)
        if abs(un - u) <= 1e-15 * max(1.0, abs(u)):
            u = un
            break
        u = un
    return u


@dataclass(frozen=True)
class Reduced:
    """Reduced parameters of Eq. (5) and linear data of every model (read-only).

    Attributes
    ----------
    beta : float
        ``m/(ell^2 (m+M))`` (1/m^2).
    ellc : float
        Equivalent length ``ell^2 (m+M)/(ell (m+M) + m ell0)`` (m).
    W1 : float
        ``sqrt(g/ellc)`` (rad/s).
    c1, c2 : float
        ``C1/(ell^2 (m+M))`` and ``C2/m`` (1/s).
    f : float
        ``F*/(ell^2 (m+M))`` (1/s^2).
    omega1_eq5, omega2 : float
        Eq. (5)'s ``W1/sqrt(1+beta (ell+ell0)^2)`` and ``sqrt(k1/m)`` (rad/s).
    alpha : float
        ``k2/m`` (1/(m^2 s^2)).
    u_s : dict
        Static sag (m) per model.
    omega1_lin, omega2_lin : dict
        Linear frequencies (rad/s) about the static equilibrium, per model (physics.md section 3).
    """

    beta: float
    ellc: float
    W1: float
    c1: float
    c2: float
    f: float
    omega1_eq5: float
    omega2: float
    alpha: float
    u_s: dict
    omega1_lin: dict
    omega2_lin: dict
    inertia0: dict

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Scaled:
    """The multiple-scales view (physics.md section 4): O(1) quantities at given ``eps``."""

    eps: float
    c1_hat: float
    c2_hat: float
    f_hat: float
    a_hat: float
    b_hat: float
    gamma0: float
    dgamma0: float
    xi0: float
    dxi0: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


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
        return _reduced(self)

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
        from .presets import preset

        return preset(name, model)

    def as_dict(self) -> dict:
        return {f_.name: getattr(self, f_.name) for f_ in fields(self)}

    def to_json(self, model: str | None = None) -> str:
        return json.dumps(export_dict(self, model), indent=2)


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise ParameterError("model", model, "one of " + ", ".join(MODELS))


def _reduced(p: Parameters) -> Reduced:
    mt = p.m + p.M
    beta = p.m / (p.ell**2 * mt)
    ellc = p.ell**2 * mt / (p.ell * mt + p.m * p.ell0)
    W1sq = p.g / ellc
    L0 = p.ell + p.ell0
    us_sag = static_sag(p.k1, p.k2, p.m, p.g)
    w2sq, al = p.k1 / p.m, p.k2 / p.m
    u_s, om1, om2, inert = {}, {}, {}, {}
    for model in MODELS:
        us = 0.0 if model == "centered" else us_sag
        L = L0 + us
        # inertia of the phi equation divided by ell^2 (m+M): exact counts the bob as M/(m+M)
        I0 = (p.M / mt if model in ("exact", "linear") else 1.0) + beta * L * L
        # restoring torque coefficient g (1/ellc + beta u_s) (physics.md section 3)
        om1[model] = math.sqrt((W1sq + beta * p.g * us) / I0)
        om2[model] = math.sqrt(w2sq + 3 * al * us * us) if model != "centered" else math.sqrt(w2sq)
        u_s[model] = us
        inert[model] = I0
    return Reduced(
        beta=beta, ellc=ellc, W1=math.sqrt(W1sq), c1=p.C1 / (p.ell**2 * mt), c2=p.C2 / p.m,
        f=p.F / (p.ell**2 * mt), omega1_eq5=math.sqrt(W1sq / (1 + beta * L0 * L0)),
        omega2=math.sqrt(w2sq), alpha=al, u_s=u_s, omega1_lin=om1, omega2_lin=om2, inertia0=inert)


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
