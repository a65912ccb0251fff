"""Resonance sets of the multiple-scales engine: parsing, consistency, frequency reduction.

A resonance relation says that one *dependent* frequency is close to an integer combination
of the others (docs/physics.md §5)::

    primary         Omega1 = omega1 + eps^2 sigma1
    pivot-pendulum  Omega  = omega1 + eps^2 sigma2
    pivot-absorber  Omega  = omega2 + eps^2 sigma2
    internal-1to1   omega2 = omega1 + eps^2 sigma3
    internal-2to1   omega2 = 2 omega1 + eps sigma3

Frequencies are integer vectors over ``(omega1, omega2, Omega, Omega1)``.  A set is consistent
when every frequency is the dependent of at most one relation.  This module is pure Python.
"""

from __future__ import annotations

from ..errors import ParameterError

RESONANCES = ("none", "primary", "pivot-pendulum", "pivot-absorber", "internal-1to1", "internal-2to1")
FREQ_NAMES = ("omega1", "omega2", "Omega", "Omega1")

# name -> (dependent slot, base vector, detuning name, eps order of the detuning)
RELATIONS = {
    "primary": (3, (1, 0, 0, 0), "sigma1", 2),
    "pivot-pendulum": (2, (1, 0, 0, 0), "sigma2", 2),
    "pivot-absorber": (2, (0, 1, 0, 0), "sigma2", 2),
    "internal-1to1": (1, (1, 0, 0, 0), "sigma3", 2),
    "internal-2to1": (1, (2, 0, 0, 0), "sigma3", 1),
}
DETUNINGS = ("sigma1", "sigma2", "sigma3")


def parse(resonance: str) -> tuple[str, ...]:
    """Canonical tuple of single relation names of a comma-joined set (``()`` for ``none``).

    Raises
    ------
    ParameterError
        Unknown name, ``none`` combined with others, or two relations fixing one frequency.
    """
    if not isinstance(resonance, str) or not resonance.strip():
        raise ParameterError("resonance", resonance, "a comma-joined set of " + ", ".join(RESONANCES))
    names = [s.strip() for s in resonance.split(",") if s.strip()]
    for n in names:
        if n not in RESONANCES:
            raise ParameterError("resonance", resonance, "a comma-joined set of " + ", ".join(RESONANCES))
    if len(set(names)) != len(names):
        raise ParameterError("resonance", resonance, "each relation at most once")
    if "none" in names:
        if len(names) > 1:
            raise ParameterError("resonance", resonance, "'none' alone (it cannot be combined)")
        return ()
    deps = {}
    for n in names:
        slot = RELATIONS[n][0]
        if slot in deps:
            raise ParameterError("resonance", resonance,
                                 f"a consistent set: {deps[slot]} and {n} both fix {FREQ_NAMES[slot]}")
        deps[slot] = n
    order = [r for r in RESONANCES if r in names]
    return tuple(order)


def key(names: tuple[str, ...]) -> str:
    """Canonical string of a parsed set (``none`` for the empty set)."""
    return ",".join(names) if names else "none"


def reduce(n, names: tuple[str, ...]):
    """Split frequency vector ``n`` into (base vector over independent frequencies, detuning powers).

    The detuning powers ``r`` give the slow part: ``n . omega = base . omega + sum_k r_k Delta_k``
    with ``Delta_k = eps^order_k sigma_k`` (exact, not an approximation).
    """
    v = list(n)
    r = {}
    for _ in range(4):
        changed = False
        for name in names:
            slot, base, det, _o = RELATIONS[name]
            c = v[slot]
            if c:
                v[slot] = 0
                for i in range(4):
                    v[i] += c * base[i]
                r[det] = r.get(det, 0) + c
                changed = True
        if not changed:
            break
    return tuple(v), {k: c for k, c in r.items() if c}


def detuning_orders(names) -> dict:
    return {RELATIONS[n][2]: RELATIONS[n][3] for n in names}


def detuning_frequency(names) -> dict:
    """detuning -> the true frequency vector whose value is ``Delta = eps^o sigma``."""
    out = {}
    for n in names:
        slot, base, det, _o = RELATIONS[n]
        vec = [-b for b in base]
        vec[slot] += 1
        out[det] = tuple(vec)
    return out
