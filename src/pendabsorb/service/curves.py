"""The MST resonance curve and the LaTeX of the modulation equations, as jobs of the service.

The page asks for both whenever the parameters (curve) or the model and resonance set (LaTeX)
change.  Both are pure functions of a hashable request, computed in the shared helper processes
(:mod:`pendabsorb.service.workers`: a curve is seconds of Python at worst and must not hold the
GIL against the event loop) and kept per session, as runs are (docs/engine.md):

* **one cache** -- a small LRU per kind, keyed by the request; a repeated request is answered at
  once, without a helper;
* **one cancellation** -- each :meth:`CurveService.curve` (or :meth:`~CurveService.latex`)
  supersedes the one before: a job not started yet is dropped, and a stale job's result is
  cached but never reported;
* **one budget** -- the job runs under the request's compute budget
  (:func:`pendabsorb.service.limits.current`); the engine's curve cannot be stopped part way yet,
  so the budget is measured (``counts["over_budget"]``), not enforced;
* **one error path** -- a refused value (:class:`~pendabsorb.errors.ParameterError`) is
  ``status="refused"``, any other failure ``status="failed"``; the exception travels in
  ``error`` (picklable, so it survives the helper process) and the page shows it in words.

Every result has the shape of a run's: ``status``, ``message``, ``counts``, ``parameters``.

This module imports numpy and the pendabsorb core only -- never panel or bokeh.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

from ..dynamics import choices
from ..errors import ParameterError
from ..model.parameters import MODELS, Parameters
from . import limits, mst_case, workers

__all__ = ["CURVE_POINTS", "CURVE_VARY", "CurveRequest", "CurveResult", "CurveService", "JobResult", "LatexRequest",
           "LatexResult", "curve_job", "katex_blocks", "latex_job", "routh_hurwitz_latex"]

CURVE_POINTS = 120  # points per branch of the page's curve (a few milliseconds each)
# the parameters the page's curves may vary: those of the orbit continuation except eps (a curve is
# along a forcing parameter at a fixed expansion)
CURVE_VARY = tuple(v for v in choices.VARY if v != "eps")


@dataclass(frozen=True)
class CurveRequest:
    """A resonance curve of the MST steady states: ``vary`` from ``start`` to ``stop`` (hashable).

    Attributes
    ----------
    params : Parameters
    model : str
        One of :data:`pendabsorb.model.parameters.MODELS`.
    resonance : str
        Resonance set of the perturbation engine (docs/physics.md).
    vary : str
        The forcing parameter along the curve, one of ``Omega1, Omega, F, a, b``.
    start, stop : float
        Its range (rad/s, N m or m).
    points : int
        Points per branch.
    order, ordering
        The multiple-scales case, as for :class:`pendabsorb.service.RunRequest`.
    """

    params: Parameters
    model: str
    resonance: str
    vary: str
    start: float
    stop: float
    points: int = CURVE_POINTS
    order: int = 3
    ordering: tuple = ()

    def __post_init__(self):
        _case_fields(self)
        if self.model not in MODELS:
            raise ParameterError("model", self.model, "one of " + ", ".join(MODELS))
        if self.vary not in CURVE_VARY:
            raise ParameterError("vary", self.vary, "one of " + ", ".join(CURVE_VARY))

    def not_applicable(self) -> str:
        """Why no curve exists for this request (``"linear"``, ``"unforced"``), or ``""``.

        The linear model has no modulation equations; with no resonance set, or nothing driven
        (no torque and no pivot motion), there is no steady state to follow.
        """
        if self.model == "linear":
            return "linear"
        p = self.params
        if self.resonance == "none" or p.F == p.a == p.b == 0.0:
            return "unforced"
        return ""


@dataclass(frozen=True)
class LatexRequest:
    """The modulation equations of ``model`` under ``resonance``, as KaTeX blocks (hashable)."""

    model: str
    resonance: str
    order: int = 3
    ordering: tuple = ()

    def __post_init__(self):
        _case_fields(self)


def _case_fields(req) -> None:
    """Check and store ``req.order``/``req.ordering`` in their one hashable spelling (mst_case)."""
    order, ordering = mst_case.normalize(req.order, req.ordering)
    object.__setattr__(req, "order", order)
    object.__setattr__(req, "ordering", ordering)


def _mst_options(req) -> dict:
    """The engine's keywords of ``req``'s case; raises the refusal of a case not precomputed."""
    refused = mst_case.refusal(req.model, req.resonance, req.order, req.ordering)
    if refused is not None:  # never a derivation of minutes in a page's helper
        raise refused
    return {"ordering": dict(req.ordering) or None, "order": req.order}


@dataclass
class JobResult:
    """What every job of the service reports (a run's shape).

    Attributes
    ----------
    request : CurveRequest or LatexRequest
    status : str
        ``"ok"``; ``"cut_short"`` (a curve's branch stopped early: ``message`` says where);
        ``"not_applicable"`` (``message`` is :meth:`CurveRequest.not_applicable`'s reason);
        ``"refused"`` (a ParameterError), ``"failed"`` (any other failure), ``"budget_exceeded"``
        (a job that raised :class:`~pendabsorb.service.limits.BudgetExceeded`).
    message : str
    error : Exception or None
        The exception of a refused or failed job.
    counts : dict
        ``compute_seconds`` and the job's own counts.
    """

    request: object
    status: str
    message: str = ""
    error: Exception | None = None
    counts: dict = field(default_factory=dict)

    @property
    def parameters(self) -> dict:
        req = self.request
        return req.params.as_dict() if hasattr(req, "params") else {"model": req.model, "resonance": req.resonance}


@dataclass
class CurveResult(JobResult):
    """A computed (or refused) resonance curve; ``curve`` is a
    :class:`pendabsorb.perturbation.ResonanceCurve`, None unless ``status`` is ``"ok"``,
    or ``"cut_short"``; ``counts`` has its branches, points, steps and branch points, the compute
    time and ``over_budget``."""

    curve: object = None


@dataclass
class LatexResult(JobResult):
    """The modulation equations as KaTeX ``$$...$$`` blocks; ``status`` ``"ok"`` or ``"failed"``
    (then ``blocks`` is empty and ``error`` says why)."""

    blocks: list = field(default_factory=list)


def _failure(exc: Exception) -> tuple[str, str]:
    if isinstance(exc, limits.BudgetExceeded):
        return "budget_exceeded", str(exc)
    if isinstance(exc, ParameterError):
        return "refused", str(exc)
    return "failed", f"{type(exc).__name__}: {str(exc)[:500]}"


def curve_job(request: CurveRequest) -> CurveResult:
    """The resonance curve of ``request`` (run in a helper process; never raises)."""
    reason = request.not_applicable()
    if reason:
        return CurveResult(request, "not_applicable", reason)
    from .. import perturbation

    deadline = limits.current().deadline()
    t0 = time.perf_counter()
    try:
        curve = perturbation.resonance_curve(request.params, model=request.model, resonance=request.resonance,
                                             vary=request.vary, start=request.start, stop=request.stop,
                                             points=request.points, **_mst_options(request))
    except Exception as exc:  # every failure is the result's, in words; the page must not go down
        status, message = _failure(exc)
        return CurveResult(request, status, message, exc, {"compute_seconds": time.perf_counter() - t0})
    counts = dict(curve.counts)
    counts["compute_seconds"] = time.perf_counter() - t0
    # the engine's continuation has no stop hook yet, so the budget is measured, not enforced: a
    # curve that took longer is shown and kept as before (its first call may include a compile)
    counts["over_budget"] = bool(deadline.expired)
    status = "ok" if curve.status == "ok" else "cut_short"
    message = "" if status == "ok" else str(curve.message or "")
    return CurveResult(request, status, message, None, counts, curve)


def katex_blocks(tex: str) -> list[str]:
    """The engine's LaTeX (``% comment`` lines, ``\\[...\\]`` displays) as ``$$...$$`` blocks for KaTeX."""
    out = []
    for line in tex.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("%"):  # a heading of the engine's output (the LaTeX pane shows plain text)
            out.append(line.lstrip("% ").strip() + ":")
            continue
        if line.startswith("\\[") and line.endswith("\\]"):
            line = line[2:-2]
        out.append(f"$${line}$$")
    return out


def latex_job(request: LatexRequest) -> LatexResult:
    """KaTeX blocks of the modulation equations of ``request`` (run in a helper process; never raises)."""
    from .. import perturbation

    t0 = time.perf_counter()
    try:
        blocks = katex_blocks(perturbation.modulation_equations(request.model, request.resonance,
                                                                **_mst_options(request)).latex())
    except Exception as exc:  # shown in words, never a failed page
        status, message = _failure(exc)
        return LatexResult(request, "failed", message, exc, {"compute_seconds": time.perf_counter() - t0})
    return LatexResult(request, "ok", "", None, {"compute_seconds": time.perf_counter() - t0}, blocks)


def routh_hurwitz_latex(n: int = 4) -> str:
    r"""Routh--Hurwitz conditions for ``lambda^n + c_1 lambda^{n-1} + ... + c_n`` (n = 2 or 4)."""
    if n == 2:
        return r"\lambda^2 + c_1\lambda + c_2 = 0:\quad c_1 > 0,\; c_2 > 0"
    if n == 4:
        return (r"\lambda^4 + c_1\lambda^3 + c_2\lambda^2 + c_3\lambda + c_4 = 0:\quad "
                r"c_1 > 0,\; c_1c_2 - c_3 > 0,\; c_3(c_1c_2 - c_3) - c_1^2c_4 > 0,\; c_4 > 0")
    raise ParameterError("n", n, "2 or 4")


class _Jobs:
    """One kind of job of a session: its LRU cache, its generation and its job in flight."""

    def __init__(self, job: Callable, cache_size: int):
        self.job = job
        self.cache_size = cache_size
        self.cache: OrderedDict = OrderedDict()
        self.generation = 0
        self.task: workers.HelperTask | None = None
        self.lock = threading.Lock()
        self.computed = 0
        self.cache_hits = 0

    def get(self, request):
        with self.lock:
            hit = self.cache.get(request)
            if hit is not None:
                self.cache.move_to_end(request)
                self.cache_hits += 1
            return hit

    def store(self, result) -> None:
        with self.lock:
            self.computed += 1
            if result.status not in ("ok", "cut_short", "not_applicable"):
                return  # a refused, failed or cut-short-by-budget job must not answer the next request
            self.cache[result.request] = result
            self.cache.move_to_end(result.request)
            while len(self.cache) > self.cache_size:
                self.cache.popitem(last=False)

    def cancel(self) -> None:
        self.generation += 1
        if self.task is not None:
            self.task.cancel()  # not started yet: dropped; running: its result is never reported
            self.task = None

    def submit(self, request, on_done, sync: bool):
        hit = self.get(request)
        if hit is not None:
            self.cancel()  # the job in flight (if any) is for an older request
            return hit
        self.cancel()
        generation = self.generation
        if sync:
            result = self.job(request)
            self.store(result)
            return result

        def done(out):
            if isinstance(out, Exception):  # the helper pool itself failed (the job never raises)
                status, message = _failure(out)
                out = _failed_result(request, status, message, out)
            self.store(out)
            if generation == self.generation:
                on_done(out)

        try:
            self.task = workers.submit(self.job, request, done)
        except Exception as exc:  # no helper process could be started: said in words
            status, message = _failure(exc)
            return _failed_result(request, status, message, exc)
        return None


def _failed_result(request, status: str, message: str, exc: Exception):
    if isinstance(request, CurveRequest):
        return CurveResult(request, status, message, exc)
    return LatexResult(request, "failed", message, exc)


class CurveService:
    """Per-session resonance curves and modulation equations: cached, cancellable, in helpers.

    Parameters
    ----------
    curves_kept : int
        Curves remembered (LRU): going back and forth between values replays them.
    sync : bool
        Compute in the calling thread instead of the helper processes (tests, scripts).

    Counters ``computed`` and ``cache_hits`` (per kind, in :attr:`counts`) make it testable.
    """

    def __init__(self, curves_kept: int = 6, sync: bool = False):
        self.sync = sync
        self._curves = _Jobs(curve_job, curves_kept)
        self._latex = _Jobs(latex_job, 32)

    def curve(self, request: CurveRequest, on_done: Callable[[CurveResult], None]) -> CurveResult | None:
        """The curve of ``request`` now (cached, not applicable, or ``sync``), else None and
        ``on_done(result)`` later from a helper's callback thread -- unless superseded meanwhile."""
        if not isinstance(request, CurveRequest):
            raise ParameterError("request", type(request).__name__, "a CurveRequest")
        reason = request.not_applicable()
        if reason:
            self._curves.cancel()
            return CurveResult(request, "not_applicable", reason)
        return self._curves.submit(request, on_done, self.sync)

    def latex(self, request: LatexRequest, on_done: Callable[[LatexResult], None]) -> LatexResult | None:
        """The modulation equations of ``request`` now (cached or ``sync``), else None and
        ``on_done(result)`` later -- unless superseded meanwhile."""
        if not isinstance(request, LatexRequest):
            raise ParameterError("request", type(request).__name__, "a LatexRequest")
        return self._latex.submit(request, on_done, self.sync)

    def cached_curve(self, request: CurveRequest) -> CurveResult | None:
        return self._curves.get(request)

    def cancel(self) -> None:
        """Drop the jobs in flight (session closed); cached results stay."""
        self._curves.cancel()
        self._latex.cancel()

    @property
    def counts(self) -> dict:
        return {"curves_computed": self._curves.computed, "curve_cache_hits": self._curves.cache_hits,
                "latex_computed": self._latex.computed, "latex_cache_hits": self._latex.cache_hits}
