"""Watch the perturbation series converge: the MST error against the full equations at orders
3, 4, 5 on one run, as a job of the service (:func:`pendabsorb.perturbation.convergence`, the
table ``pendabsorb convergence`` prints; docs/physics.md §4, docs/engine.md).

Same path as the curves (:mod:`pendabsorb.service.curves`): a hashable request, computed in the
shared helper processes, cached per session, a newer request supersedes the one in flight, every
failure a result in words with ``status``/``message``/``counts``/``parameters``.  Only orders whose
case is precomputed run (:mod:`~pendabsorb.service.mst_case`); the others are left out and
``message`` names them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ParameterError
from ..model.parameters import MODELS, Parameters
from . import limits, mst_case
from .curves import JobResult, _failure, _Jobs

__all__ = ["ConvergenceRequest", "ConvergenceResult", "ConvergenceService", "convergence_job"]


@dataclass(frozen=True)
class ConvergenceRequest:
    """The errors of orders ``orders`` for one parameter set (hashable).

    Attributes
    ----------
    params : Parameters
    model, resonance : str
    ordering : tuple
        Non-default eps exponents, as for :class:`pendabsorb.service.RunRequest`.
    orders : tuple of int
        Orders of the expansion (each 3, 4 or 5).
    t_end : float or None
        Time window (s); None: ten periods of omega1 (the CLI's default).
    points : int
        Samples of the window (the CLI's default 1501).
    steady : bool
        Also settle the full equations and compare steady amplitudes.
    """

    params: Parameters
    model: str = "centered"
    resonance: str = "primary"
    ordering: tuple = ()
    orders: tuple = (3, 4, 5)
    t_end: float | None = None
    points: int = 1501
    steady: bool = True

    def __post_init__(self):
        if not isinstance(self.params, Parameters):
            raise ParameterError("params", type(self.params).__name__, "a pendabsorb.Parameters instance")
        if self.model not in MODELS:
            raise ParameterError("model", self.model, "one of " + ", ".join(MODELS))
        orders = tuple(self.orders)
        if not orders:
            raise ParameterError("orders", orders, "one or more of 3, 4, 5")
        for n in orders:
            mst_case.normalize(n, None)
        object.__setattr__(self, "orders", orders)
        object.__setattr__(self, "ordering", mst_case.normalize(orders[0], self.ordering)[1])

    def left_out(self) -> tuple:
        """The orders of this request whose case is not precomputed (they would be derived for minutes)."""
        return tuple(n for n in self.orders
                     if mst_case.not_precomputed(self.model, self.resonance, n, self.ordering))


@dataclass
class ConvergenceResult(JobResult):
    """The table (a :class:`pendabsorb.perturbation.Convergence`, None unless ``status`` is
    ``"ok"``); ``counts`` has ``compute_seconds``, ``orders`` run, ``left_out`` and ``over_budget``."""

    table: object = None


def convergence_job(request: ConvergenceRequest) -> ConvergenceResult:
    """The convergence table of ``request`` (run in a helper process; never raises)."""
    t0 = time.perf_counter()
    deadline = limits.current().deadline()
    try:
        left = request.left_out()
        run = tuple(n for n in request.orders if n not in left)
        counts = {"orders": run, "left_out": left}
        message = ("; ".join(mst_case.not_precomputed(request.model, request.resonance, n, request.ordering)
                             for n in left) + " -- left out of the table") if left else ""
        if not run:
            exc = ParameterError("orders", ",".join(map(str, request.orders)), "orders whose case is precomputed",
                                 message)
            return ConvergenceResult(request, "refused", str(exc), exc, dict(counts, compute_seconds=0.0))
        from .. import perturbation

        table = perturbation.convergence(request.params, request.model, request.resonance, run,
                                         ordering=dict(request.ordering) or None, t_end=request.t_end,
                                         points=request.points, steady=request.steady)
    except Exception as exc:  # every failure is the result's, in words; the page must not go down
        status, text = _failure(exc)
        return ConvergenceResult(request, status, text, exc, {"compute_seconds": time.perf_counter() - t0})
    counts["compute_seconds"] = time.perf_counter() - t0
    # as for the curves: the engine's table has no stop hook, so the budget is measured, not enforced
    counts["over_budget"] = bool(deadline.expired)
    return ConvergenceResult(request, "ok", message, None, counts, table)


def _as_result(request, out) -> ConvergenceResult:
    """The pool's own failure (wrapped by curves' job runner as another kind) as a ConvergenceResult."""
    if isinstance(out, ConvergenceResult):
        return out
    return ConvergenceResult(request, out.status, out.message, out.error, out.counts)


class ConvergenceService:
    """Per-session convergence tables: cached, superseded by a newer request, in helpers.

    ``sync``: compute in the calling thread (tests, scripts).  ``computed`` and ``cache_hits``
    in :attr:`counts`.
    """

    def __init__(self, kept: int = 4, sync: bool = False):
        self.sync = sync
        self._jobs = _Jobs(convergence_job, kept)

    def submit(self, request: ConvergenceRequest,
               on_done: Callable[[ConvergenceResult], None]) -> ConvergenceResult | None:
        """The table of ``request`` now (cached or ``sync``), else None and ``on_done(result)``
        later from a helper's callback thread -- unless superseded meanwhile."""
        if not isinstance(request, ConvergenceRequest):
            raise ParameterError("request", type(request).__name__, "a ConvergenceRequest")
        now = self._jobs.submit(request, lambda out: on_done(_as_result(request, out)), self.sync)
        return None if now is None else _as_result(request, now)

    def cancel(self) -> None:
        """Drop the job in flight (superseded by nothing: the session closed, or the values changed)."""
        self._jobs.cancel()

    @property
    def counts(self) -> dict:
        return {"computed": self._jobs.computed, "cache_hits": self._jobs.cache_hits}
