"""Per-request caps for a shared server: the operator's limits on what one request may compute.

A classroom server is shared by students who may (by accident or on purpose) ask for a run
of ``t_end = 1e6`` s with ten million samples.  :class:`Limits` holds the caps, read from the
environment by :meth:`Limits.from_env` so the operator configures them without code:

===============================  =========================  =========
environment variable             field                      default
===============================  =========================  =========
``PENDABSORB_MAX_T_END``         ``max_t_end`` (s)          5000
``PENDABSORB_MAX_POINTS``        ``max_points``             200000
``PENDABSORB_MAX_SWEEP_POINTS``  ``max_sweep_points``       400
``PENDABSORB_MAX_CONTINUATION_POINTS``  ``max_continuation_points``  5000
``PENDABSORB_COMPUTE_BUDGET_S``  ``compute_budget_s`` (s)   30
===============================  =========================  =========

:meth:`Limits.check` raises :class:`~pendabsorb.errors.ParameterError` naming the cap (and
the variable that raises it) so the dashboard can show the message verbatim;
:meth:`Limits.clip` returns the clipped values and one message per clipped value, for a UI
that prefers to compute less rather than refuse.  :class:`Deadline` enforces the compute
budget cooperatively: long work (chunked integrations, sweeps, continuation) calls
:meth:`Deadline.check` between chunks, which raises :class:`BudgetExceeded` once the budget
is spent.

This module imports the standard library only, so every layer may use it.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields

from ..errors import ParameterError

ENV_PREFIX = "PENDABSORB_"

# field -> (environment variable, kind, lower bound, upper bound) -- bounds of what an operator
# may configure: beyond them a typo (an extra zero or three) is more likely than intent.
_SPEC = {
    "max_t_end": ("PENDABSORB_MAX_T_END", float, 1e-3, 1e7),
    "max_points": ("PENDABSORB_MAX_POINTS", int, 2, 100_000_000),
    "max_sweep_points": ("PENDABSORB_MAX_SWEEP_POINTS", int, 1, 1_000_000),
    "max_continuation_points": ("PENDABSORB_MAX_CONTINUATION_POINTS", int, 1, 10_000_000),
    "compute_budget_s": ("PENDABSORB_COMPUTE_BUDGET_S", float, 0.01, 86_400.0),
}

# request argument name (as the API spells it) -> Limits field that caps it
_REQUEST = {
    "t_end": "max_t_end",
    "points": "max_points",
    "sweep_points": "max_sweep_points",
    "continuation_points": "max_continuation_points",
}


class BudgetExceeded(ParameterError):
    """A request used up its compute budget and was cancelled.

    A :class:`ParameterError` (hence a ``ValueError``) so every handler that already shows
    parameter errors shows this one too; its message names the budget and the variable that
    raises it.
    """

    def __init__(self, budget_s: float, elapsed_s: float, what: str = "the computation"):
        self.elapsed_s = elapsed_s
        super().__init__(
            "compute_budget_s", budget_s,
            f"{what} was cancelled after {elapsed_s:.3g} s, over this server's budget of {budget_s:g} s per request",
            "ask for a shorter time span or fewer points; the operator may raise PENDABSORB_COMPUTE_BUDGET_S")


def _parse(name: str, raw, kind, lo, hi, source: str):
    """Parse and range-check one cap; ``source`` names where the value came from."""
    if isinstance(raw, bool):
        raise ParameterError(source, raw, f"a number in [{lo:g}, {hi:g}]")
    try:
        if kind is int:
            if isinstance(raw, str):
                text = raw.strip().replace("_", "")
                v = float(text)
            else:
                v = float(raw)
            if not math.isfinite(v) or v != int(v):
                raise ValueError
            v = int(v)
        else:
            v = float(raw.strip() if isinstance(raw, str) else raw)
            if not math.isfinite(v):
                raise ValueError
    except (TypeError, ValueError, OverflowError):
        allowed = "an integer" if kind is int else "a finite number"
        raise ParameterError(source, raw, f"{allowed} in [{lo:g}, {hi:g}]") from None
    if not (lo <= v <= hi):
        raise ParameterError(source, raw, f"{name} in [{lo:g}, {hi:g}]")
    return v


@dataclass(frozen=True)
class Limits:
    """Caps on one request (frozen; build from the environment with :meth:`from_env`).

    Parameters
    ----------
    max_t_end : float
        Longest integration span t_end (s).
    max_points : int
        Most output samples of one trajectory.
    max_sweep_points : int
        Most parameter values in one sweep (frequency/amplitude response by brute force).
    max_continuation_points : int
        Most steps of one continuation run (MST branches, periodic-orbit branches).
    compute_budget_s : float
        Wall-clock budget (s) of one request, after which the work is cancelled.
    """

    max_t_end: float = 5000.0
    max_points: int = 200_000
    max_sweep_points: int = 400
    max_continuation_points: int = 5000
    compute_budget_s: float = 30.0

    def __post_init__(self):
        for f_ in fields(self):
            env, kind, lo, hi = _SPEC[f_.name]
            object.__setattr__(self, f_.name, _parse(f_.name, getattr(self, f_.name), kind, lo, hi, f_.name))

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Limits:
        """Caps from ``PENDABSORB_MAX_*`` / ``PENDABSORB_COMPUTE_BUDGET_S`` (defaults otherwise).

        Raises
        ------
        ParameterError
            Naming the environment variable when its value is not a number in range.
        """
        env = os.environ if environ is None else environ
        values = {}
        for name, (var, kind, lo, hi) in _SPEC.items():
            raw = env.get(var)
            if raw is not None and str(raw).strip() != "":
                values[name] = _parse(name, raw, kind, lo, hi, var)
        return cls(**values)

    def as_dict(self) -> dict:
        return {f_.name: getattr(self, f_.name) for f_ in fields(self)}

    def describe(self) -> str:
        """One line for the page footer: what this server allows per request."""
        return (f"t_end <= {self.max_t_end:g} s, points <= {self.max_points:,}, sweep <= "
                f"{self.max_sweep_points:,} values, continuation <= {self.max_continuation_points:,} steps, "
                f"{self.compute_budget_s:g} s of computing per request")

    # ---- checks --------------------------------------------------------------------------
    def _cap_message(self, arg: str) -> tuple[str, str]:
        cap = _REQUEST[arg]
        var = _SPEC[cap][0]
        value = getattr(self, cap)
        shown = f"{value:g}" if isinstance(value, float) else f"{value:,}"
        unit = " s" if arg == "t_end" else ""
        return f"{arg} <= {shown}{unit} ({cap} of this server)", f"the operator sets it with {var}"

    def check(self, **request) -> None:
        """Raise if any requested size exceeds its cap.

        Parameters
        ----------
        **request
            Any of ``t_end`` (s), ``points``, ``sweep_points``, ``continuation_points``;
            ``None`` values are skipped.

        Raises
        ------
        ParameterError
            Naming the request argument, the cap and its environment variable; also for a
            value that is not a positive finite number, or an unknown argument name.
        """
        for arg, value in request.items():
            if arg not in _REQUEST:
                raise ParameterError(arg, value, "one of " + ", ".join(_REQUEST))
            if value is None:
                continue
            v = self._positive(arg, value)
            cap = getattr(self, _REQUEST[arg])
            if v > cap:
                allowed, hint = self._cap_message(arg)
                raise ParameterError(arg, value, allowed, hint)

    def clip(self, **request) -> tuple[dict, list[str]]:
        """Clip requested sizes to their caps instead of refusing.

        Returns
        -------
        (values, messages)
            ``values`` maps each argument to its (possibly clipped) value; ``messages`` holds one
            plain-language line per clipped value, for the page to show.  Invalid values (not
            positive and finite) still raise :class:`ParameterError`.
        """
        out, notes = {}, []
        for arg, value in request.items():
            if arg not in _REQUEST:
                raise ParameterError(arg, value, "one of " + ", ".join(_REQUEST))
            if value is None:
                out[arg] = None
                continue
            v = self._positive(arg, value)
            cap = getattr(self, _REQUEST[arg])
            if v > cap:
                allowed, _ = self._cap_message(arg)
                notes.append(f"{arg} = {value!r} was reduced to {cap:g}: this server allows {allowed}")
                v = cap
            out[arg] = v
        return out, notes

    @staticmethod
    def _positive(arg: str, value):
        integer = arg != "t_end"
        if isinstance(value, bool):
            raise ParameterError(arg, value, "a positive integer" if integer else "a positive finite number")
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            v = math.nan
        if not (math.isfinite(v) and v > 0) or (integer and v != int(v)):
            raise ParameterError(arg, value, "a positive integer" if integer else "a positive finite number")
        return int(v) if integer else v

    def deadline(self, clock=time.monotonic) -> Deadline:
        """A :class:`Deadline` of ``compute_budget_s`` starting now."""
        return Deadline(self.compute_budget_s, clock)


class Deadline:
    """Cooperative compute budget of one request.

    Long work calls :meth:`check` between chunks; once ``budget_s`` seconds (of ``clock``) have
    passed since creation it raises :class:`BudgetExceeded`.

    Parameters
    ----------
    budget_s : float
        Budget (s), > 0.
    clock : callable
        Monotonic clock returning seconds (injectable for tests).
    """

    __slots__ = ("budget_s", "_clock", "_start")

    def __init__(self, budget_s: float, clock=time.monotonic):
        if isinstance(budget_s, bool) or not (isinstance(budget_s, (int, float)) and math.isfinite(budget_s)
                                              and budget_s > 0):
            raise ParameterError("compute_budget_s", budget_s, "a positive finite number of seconds")
        self.budget_s = float(budget_s)
        self._clock = clock
        self._start = clock()

    @property
    def elapsed(self) -> float:
        return self._clock() - self._start

    @property
    def remaining(self) -> float:
        return max(0.0, self.budget_s - self.elapsed)

    @property
    def expired(self) -> bool:
        return self.elapsed >= self.budget_s

    def check(self, what: str = "the computation") -> None:
        """Raise :class:`BudgetExceeded` when the budget is spent."""
        e = self.elapsed
        if e >= self.budget_s:
            raise BudgetExceeded(self.budget_s, e, what)


def current() -> Limits:
    """The caps configured in this process's environment (read afresh on each call)."""
    return Limits.from_env()


__all__ = ["BudgetExceeded", "Deadline", "Limits", "current"]
