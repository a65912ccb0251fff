"""Every validity rule of the multiple-scales solution, one threshold each (docs/physics.md §6).

The expansion is asymptotic: it holds while the hatted values, the scaled amplitudes and the
detunings are O(1) at the chosen eps.  Each rule below returns :class:`Finding` records (rule,
parameter, value, threshold, words); the engine attaches them to its results, and the service
and the page show their ``words`` -- once per (rule, parameter), see :func:`unique`.

The thresholds, and why each is the one kept where the engine, the service and the page had
their own (5, 10 and 20 for the same quantities):

``HATTED_MAX = 5``
    A hatted value (c1_hat .. b_hat, gamma0, dgamma0, xi0, dxi0) is the size of its effect in
    units of the ordering's power of eps, so "O(1)" is a factor of a few.  5 is the engine's
    bound of docs/physics.md §6; the service's 10 let c2_hat = 5 .. 10 pass silently, where the
    ordering stress of docs/physics.md §4 (c2_hat = 20: the primary peak +9.66 % off at third
    order) shows the error grows with the hatted value.  Beyond it a damping's finding
    recommends the ordering that brings the value back to O(1) (``ordering={'c2': 1}``:
    c2 = eps c2_hat), with order 4 for c2 (docs/physics.md §4: -0.01 % at order 4 with c2 at
    eps); see :func:`hatted`.
``DETUNING_MAX = 5``
    |sigma| of each relation of the resonance set, scaled as in docs/physics.md §5.  The same
    O(1) bound as the hatted values: sigma = 5 is a frequency gap five times the ordering's
    power of eps.  The page's 20 flagged only gaps the engine had already named.
``AMPLITUDE_RANGE = {"a1": 2.5, "a2": 5}``
    Scaled amplitudes (eps a_j is physical).  a1 is measured: the phi amplitude of steady states
    is off the full equations' periodic orbits by 0.6 % at a1 = 2.5 and 3.4 % at 4.3
    (docs/engine.md "Validity"); a2 is the plain O(1) bound (within 0.35 % at a2 = 3.1 .. 3.9 on
    the 1:1 absorber-active branch).  One range for curves (per point ``valid``), time solutions
    and the numerical swing the page measures -- the solution had its own a1 > 5, the page
    max|phi|/eps > 5: the same quantity, so the measured bound is the rule.
``ANGLE_MAX = 0.5`` rad
    The physical pendulum amplitude eps a1: the third-order equations keep sin phi to phi^3 and
    cos phi to phi^2, which are 0.05 % and 0.3 % off at 0.5 rad but 1 % and 7 % at 1 rad.
``SMALL_DIVISOR_TOL = 0.05``
    A non-resonant frequency within 5 % of omega_j: its term is reported and dropped, never
    divided by (docs/physics.md §6).
``MISMATCH_MAX = 0.2``
    The page compares the perturbation solution with the numerical one over the shown window:
    a gap above 20 % of the amplitude says the expansion does not describe this motion, whatever
    the other rules say.  Only the page has both solutions; the bound is its former one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.parameters import Parameters
from . import sets
from .keys import DEFAULT_ORDERING, ORDER_NAMES, normalize_ordering

HATTED_MAX = 5.0
DETUNING_MAX = 5.0
AMPLITUDE_RANGE = {"a1": 2.5, "a2": 5.0}
ANGLE_MAX = 0.5
SMALL_DIVISOR_TOL = 0.05
MISMATCH_MAX = 0.2

HATTED = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")
MEANING = {"c1_hat": "pendulum damping", "c2_hat": "absorber damping", "f_hat": "torque",
           "a_hat": "vertical pivot motion", "b_hat": "horizontal pivot motion", "gamma0": "initial angle",
           "dgamma0": "initial angular rate", "xi0": "initial absorber offset", "dxi0": "initial absorber rate"}
"""Plain names of the hatted values (the words a finding uses)."""
_DAMPING = {"c1": 3, "c2": 4}  # damping that may be ordered at eps -> the order its remedy needs
_DAMPING_HATS = ("c1_hat", "c2_hat")


@dataclass(frozen=True)
class Finding:
    """One broken validity rule.

    Attributes
    ----------
    rule : str
        ``"hatted"``, ``"detuning"``, ``"amplitude"``, ``"angle"``, ``"small_divisor"``,
        ``"initial_state"``, ``"mismatch"`` or ``"curve_range"``.
    parameter : str
        What broke it: ``"c2_hat"``, ``"sigma1"``, ``"a1"``, ``"omega1"`` (small divisor), ...
    value, threshold : float
        Its value and the rule's threshold (both in the rule's own units: scaled, rad, fraction).
    words : str
        The sentence to show.
    ordering : dict or None
        For ``"hatted"``: the recommended ``ordering=`` (e.g. ``{"c2": 1}``) when one brings the
        value back towards O(1).
    order : int or None
        The recommended ``order=`` with it (4 when the expansion is at order 3), else None.
    """

    rule: str
    parameter: str
    value: float
    threshold: float
    words: str
    ordering: dict | None = field(default=None, compare=False)
    order: int | None = None

    def __str__(self) -> str:
        return self.words

    def as_dict(self) -> dict:
        return {"rule": self.rule, "parameter": self.parameter, "value": self.value, "threshold": self.threshold,
                "words": self.words, "ordering": self.ordering, "order": self.order}


def unique(findings) -> list:
    """The findings with one per (rule, parameter), the first kept (its order is the caller's)."""
    seen, out = set(), []
    for f in findings:
        k = (f.rule, f.parameter)
        if k not in seen:
            seen.add(k)
            out.append(f)
    return out


def words(findings) -> list:
    """The sentences of :func:`unique` findings."""
    return [f.words for f in unique(findings)]


def _exp(k: int) -> str:
    return "eps" if k == 1 else f"eps^{k}"


def hatted_values(params: Parameters, ordering=None) -> dict:
    """Hatted values of ``params`` under ``ordering`` (a mapping or the 5-tuple; default docs/physics.md §4)."""
    o = dict(zip(ORDER_NAMES, normalize_ordering(ordering)))
    r, e = params.reduced, params.eps
    return {"c1_hat": r.c1 / e ** o["c1"], "c2_hat": r.c2 / e ** o["c2"], "f_hat": r.f / e ** o["f"],
            "a_hat": params.a / e ** o["a"], "b_hat": params.b / e ** o["b"], "gamma0": params.phi0 / e,
            "dgamma0": params.dphi0 / e, "xi0": params.u0 / e, "dxi0": params.du0 / e}


def hatted(params: Parameters, ordering=None, order: int = 3) -> list:
    """Rule ``"hatted"``: |value| > :data:`HATTED_MAX`, with the ordering that brings it back.

    For the damping c1, c2 the recommended exponent is the highest one below the current that
    gives |value| <= HATTED_MAX (one power of eps lower makes the value eps times smaller), else
    eps itself.  c2's effect on the pendulum passes through the absorber's response, which
    reaches it at D3 A1 when c2 is at eps: the remedy needs order 4 (docs/physics.md §4, where
    order 3 stays +9.66 % off in either ordering).  Drives (f, a, b) get no ordering: one at a
    lower power can make the expansion non-uniform (docs/physics.md §4, refused orderings), so
    the words say to lower the value or raise eps; initial states have no ordering either.
    """
    cur = dict(zip(ORDER_NAMES, normalize_ordering(ordering)))
    e = params.eps
    out = []
    for name, v in hatted_values(params, ordering).items():
        if not abs(v) > HATTED_MAX:
            continue
        line = (f"{name} = {v:.3g} ({MEANING[name]}) is far from O(1) (|{name}| > {HATTED_MAX:g}): that effect is "
                f"stronger than the expansion assumes at eps = {e:g}; expect the perturbation solution to drift "
                "from the numerics.")
        sym = name[:-4]
        rec, rec_order = None, None
        if sym in _DAMPING and cur[sym] > 1:
            k = cur[sym] - 1
            while k > 1 and abs(v) * e ** (cur[sym] - k) > HATTED_MAX:
                k -= 1
            rec = {sym: k}
            rec_order = _DAMPING[sym] if order < _DAMPING[sym] else None
            line += (f" Order {sym} at {_exp(k)} instead (ordering={rec!r}: {name} = {v * e ** (cur[sym] - k):.3g})"
                     + (f" with order={rec_order}" if rec_order else "") + ".")
        elif name not in _DAMPING_HATS:
            line += " Lower the value or raise eps."
        out.append(Finding("hatted", name, float(v), HATTED_MAX, line, rec, rec_order))
    return out


def detuning(name: str, sigma: float, gap: float | None = None) -> list:
    """Rule ``"detuning"``: |sigma| > :data:`DETUNING_MAX` (``gap``: the frequency gap it scales, rad/s)."""
    if not abs(sigma) > DETUNING_MAX:
        return []
    g = f" (gap {gap:.3g} rad/s)" if gap is not None else ""
    return [Finding("detuning", name, float(sigma), DETUNING_MAX,
                    f"detuning {name} = {sigma:.3g} is large (|{name}| > {DETUNING_MAX:g}): the resonance relation "
                    f"it measures{g} is not close, so the resonant terms lose their meaning; choose a closer "
                    "frequency or another resonance set.")]


def detunings(params: Parameters, model: str, resonance: str) -> list:
    """Rule ``"detuning"`` for every relation of ``resonance`` (scaled as in docs/physics.md §5)."""
    names = sets.parse(resonance)
    w1, w2 = params.omega_linear(model)
    omega = (w1, w2, params.Omega, params.Omega1)
    orders = sets.detuning_orders(names)
    out = []
    for d, vec in sets.detuning_frequency(names).items():
        gap = float(np.dot(vec, omega))
        out += detuning(d, gap / params.eps ** orders[d], gap)
    return out


def amplitudes(eps: float, a1: float, a2: float | None = None) -> list:
    """Rules ``"angle"`` (eps a1 > :data:`ANGLE_MAX` rad) and ``"amplitude"`` (:data:`AMPLITUDE_RANGE`).

    ``a1, a2`` are the largest scaled amplitudes of a solution (or ``max|phi|/eps`` of a
    numerical one for a1).
    """
    out = []
    if eps * a1 > ANGLE_MAX:
        out.append(Finding("angle", "a1", float(eps * a1), ANGLE_MAX,
                           f"the pendulum amplitude eps*a1 = {eps * a1:.3g} rad is large (> {ANGLE_MAX:g} rad): the "
                           "cubic Taylor expansion of the equations is no longer accurate."))
    for name, v in (("a1", a1), ("a2", a2)):
        lim = AMPLITUDE_RANGE[name]
        if v is not None and v > lim:
            out.append(Finding("amplitude", name, float(v), lim,
                               f"{name} = {v:.3g}: amplitude beyond the expansion's range ({name} \u2272 {lim:g}) at "
                               f"eps = {eps:g}; expect the perturbation solution to drift from the numerics."))
    return out


def small_divisors(ev, params: Parameters | None = None) -> list:
    """Rule ``"small_divisor"`` from an evaluated case (``solution.Evaluated``: ``small``, ``divv``, ``omega``).

    With ``params``, a combination that holds the frequency of a drive that is off -- the pivot's
    Omega when a = b = 0, the torque's Omega1 when F = 0 -- is not reported: its term carries that
    drive's amplitude, so it is zero and dropping it changes nothing (with the pivot at rest,
    Omega = 0 and every omega1 +- Omega of the order-4 series would read as a 0 % gap).
    """
    off = set()
    if params is not None:
        if params.a == 0 and params.b == 0:
            off.add(2)  # index of Omega in Evaluated.omega
        if params.F == 0:
            off.add(3)  # index of Omega1
    out = []
    for i, flag in enumerate(ev.small):
        if flag:
            j, n = ev.case.DIVISORS[i]
            if any(n[k] != 0 for k in off):
                continue
            nu = float(np.dot(n, ev.omega))
            out.append(Finding("small_divisor", f"omega{j + 1}", float(ev.divv[i]), SMALL_DIVISOR_TOL,
                               f"small divisor: a non-resonant frequency {nu:.4g} rad/s lies within "
                               f"{100 * ev.divv[i]:.1f} % of omega{j + 1} = {ev.omega[j]:.4g}; that term was dropped, "
                               "not divided by -- add the matching resonance to the set."))
    return out


def initial_state(converged: bool) -> list:
    """Rule ``"initial_state"``: the initial amplitudes could not be solved to meet the initial state."""
    if converged:
        return []
    return [Finding("initial_state", "A(0)", 0.0, 0.0,
                    "the initial amplitudes could not be solved to meet the initial state exactly")]


def mismatch(error: float, amplitude: float) -> list:
    """Rule ``"mismatch"``: max |phi_numerical - phi_perturbation| > :data:`MISMATCH_MAX` of the amplitude."""
    if not (math.isfinite(error) and math.isfinite(amplitude) and amplitude > 0):
        return []
    rel = error / amplitude
    if not rel > MISMATCH_MAX:
        return []
    return [Finding("mismatch", "phi", float(rel), MISMATCH_MAX,
                    f"Numerical and perturbation solutions differ by {100 * rel:.0f}% of the amplitude in this window "
                    f"(more than {100 * MISMATCH_MAX:.0f}%).")]


def of_case(params: Parameters, ev, amps=None) -> list:
    """Every rule the engine checks for one evaluated case (``solution.Evaluated``).

    ``amps = (a1, a2)``: the largest scaled amplitudes of a time solution, if there is one.
    """
    case = ev.case
    ordering = getattr(case, "ordering", DEFAULT_ORDERING)
    out = hatted(params, ordering, getattr(case, "order", 3))
    if amps is not None:
        out += amplitudes(params.eps, *amps)
    for d, o in case.DETUNING_ORDER.items():
        gap = float(np.dot(case.DELTAS[d], ev.omega))
        out += detuning(d, gap / params.eps**o, gap)
    return out + small_divisors(ev, params)


def curve_points(a1: np.ndarray, a2: np.ndarray):
    """Per point of a branch: inside :data:`AMPLITUDE_RANGE`; and each stretch outside with its reason.

    Returns ``(valid, notes)``: a bool array and ``[{"from", "to", "reason"}]`` (indices inclusive).
    """
    r1, r2 = AMPLITUDE_RANGE["a1"], AMPLITUDE_RANGE["a2"]
    valid = (a1 <= r1) & (a2 <= r2)
    notes = []
    if valid.all():
        return valid, notes
    bad = np.flatnonzero(~valid)
    cuts = np.flatnonzero(np.diff(bad) > 1)
    for i0, i1 in zip(np.r_[bad[0], bad[cuts + 1]], np.r_[bad[cuts], bad[-1]]):
        name, val, lim = _worst(float(np.max(a1[i0:i1 + 1])), float(np.max(a2[i0:i1 + 1])))
        notes.append({"from": int(i0), "to": int(i1),
                      "reason": f"{name} = {val:.2g}: amplitude beyond the expansion's range ({name} \u2272 {lim:g})"})
    return valid, notes


def _worst(m1: float, m2: float):
    r1, r2 = AMPLITUDE_RANGE["a1"], AMPLITUDE_RANGE["a2"]
    return ("a1", m1, r1) if m1 / r1 >= m2 / r2 else ("a2", m2, r2)


def curve_range(vary: str, branches) -> list:
    """Rule ``"curve_range"``: one finding for the stretches of a curve outside :data:`AMPLITUDE_RANGE`."""
    bad = [(b, ~b.valid) for b in branches if b.valid is not None and not b.valid.all()]
    if not bad:
        return []
    name, val, lim = _worst(max(float(np.max(b.a1[m])) for b, m in bad), max(float(np.max(b.a2[m])) for b, m in bad))
    vals = np.concatenate([b.values[m] for b, m in bad])
    which = ", ".join(str(b.index) for b, _ in bad)
    return [Finding("curve_range", name, val, lim,
                    f"{name} = {val:.2g}: amplitude beyond the expansion's range ({name} \u2272 {lim:g}) on branch "
                    f"{which} for {vary} in [{vals.min():.6g}, {vals.max():.6g}]; the perturbation solution is not "
                    "reliable there.")]
