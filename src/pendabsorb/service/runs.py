"""Runs of the dashboard: requests, chunks, jobs, the cache and cancellation (docs/engine.md).

A :class:`RunRequest` (parameters, model, resonance set, time span, tolerances, options) is
turned into a sequence of :class:`Chunk` objects, each holding the next slice of samples of

* the full numerical solution (a resumable :func:`pendabsorb.integrate.stepper`: the chunks take
  the steps of one run over the whole span),
* the third-order multiple-scales (MST) solution (:mod:`pendabsorb.service.mst`),
* optionally the response with the absorber *locked* at its static equilibrium.

Design (why it looks like this):

* **Chunks** -- the first chunk is small so the first samples reach the browser at once; later
  chunks are larger so the per-chunk overhead stays negligible.
* **Cancellation by generation counter** -- every :meth:`SimulationService.submit` increments the
  service's generation; a :class:`Job` whose generation is no longer current yields nothing more
  and its chunks are never applied (the UI checks :meth:`SimulationService.is_current` before
  applying a chunk, too).  No threads are needed: the UI pulls one chunk per event-loop tick, so
  a new control change is processed between two chunks and supersedes the run in flight.
* **Cache per parameter set** -- :class:`~pendabsorb.model.parameters.Parameters` is frozen and
  hashable; a completed run is stored under its request in a small LRU, so returning to an earlier
  value replays it without computing.
* **One budget** -- the operator's compute budget (:mod:`pendabsorb.service.limits`) is checked
  before every chunk; a run that overran it keeps what it computed and is not cached.
* **One service per browser session** -- the service holds mutable state (generation, cache) and
  is created by each session's UI state object; nothing mutable is shared between sessions.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from .. import integrate
from ..errors import ParameterError
from ..model import equations as models
from ..model.parameters import Parameters, _check_model
from . import limits, mst_case
from .locked import locked_response
from .mst import MSTStream


@dataclass(frozen=True)
class RunRequest:
    """Everything that determines a run (hashable: it is the cache key).

    Attributes
    ----------
    params : Parameters
    model : str
    resonance : str
        Resonance set of the perturbation engine (``"none"``, ``"primary"``, ...).
    t_end : float
        Final time (s), > 0; runs start at t = 0.
    points : int
        Number of evenly spaced samples including t = 0 and t_end, in [2, 200000].
    rtol, atol : float
        Integrator tolerances.
    locked : bool
        Also compute the locked-absorber response.
    order : int
        Order of the multiple-scales expansion: 3, 4 or 5.
    ordering : tuple
        Non-default eps exponents of the small parameters as ``(name, exponent)`` pairs, e.g.
        ``(("c2", 1),)`` (a mapping is accepted and stored so); ``()`` is docs/physics.md §4's.
    """

    params: Parameters
    model: str = "centered"
    resonance: str = "none"
    t_end: float = 200.0
    points: int = 5000
    rtol: float = 1e-9
    atol: float = 1e-11
    locked: bool = False
    order: int = 3
    ordering: tuple = ()

    def __post_init__(self):
        _check_model(self.model)
        order, ordering = mst_case.normalize(self.order, self.ordering)  # hashable, one spelling per case
        object.__setattr__(self, "order", order)
        object.__setattr__(self, "ordering", ordering)
        # the operator's caps of a shared server (PENDABSORB_MAX_T_END, ...) come first, so a value
        # beyond both is refused with the bound in force on this server, not the hard one
        caps = limits.current()
        max_t_end = min(1e5, caps.max_t_end)
        max_points = min(200_000, caps.max_points)
        if not (isinstance(self.t_end, (int, float)) and math.isfinite(self.t_end) and 0 < self.t_end):
            raise ParameterError("t_end", self.t_end, f"0 < t_end <= {max_t_end:g} s")
        if not (isinstance(self.points, (int, np.integer)) and 2 <= self.points):
            raise ParameterError("points", self.points, f"an integer in [2, {max_points}]")
        caps.check(t_end=self.t_end, points=self.points)
        if self.t_end > 1e5:
            raise ParameterError("t_end", self.t_end, f"0 < t_end <= {max_t_end:g} s")
        if self.points > 200_000:
            raise ParameterError("points", self.points, f"an integer in [2, {max_points}]")
        if not (0 < self.rtol < 1):
            raise ParameterError("rtol", self.rtol, "0 < rtol < 1")
        if not (0 < self.atol < 1):
            raise ParameterError("atol", self.atol, "0 < atol < 1")

    @property
    def t(self) -> np.ndarray:
        return np.linspace(0.0, float(self.t_end), int(self.points))


@dataclass(frozen=True)
class ServiceOptions:
    """Chunking and caching of the service.

    Attributes
    ----------
    first_chunk : int
        Samples in the first chunk (small: first samples appear at once).
    chunk : int
        Samples in every later chunk.
    cache_size : int
        Completed runs kept (LRU).  Each is ~0.7 MB for the default view (5000 samples: 11
        numerical columns with the mechanism's positions, 6 MST columns, float64), and the cache
        is per session: 24 runs made ~16 MB of a session's ~27 MB on a shared server (bench/load.py),
        and four still ~2.8 MB of a session's ~12 MB live, so keep two -- enough to replay going back
        and forth between two values.
    """

    first_chunk: int = 500
    chunk: int = 2500
    cache_size: int = 2


@dataclass
class Chunk:
    """One slice ``[start, stop)`` of a run's samples.

    ``full`` maps ``t, phi, dphi, u, du`` (and the positions of the mechanism) to arrays;
    ``mst`` the same for the perturbation solution (plus ``a1, a2``) or ``None`` when it is
    not available; ``locked`` ``phi, u`` of the locked-absorber run or ``None``.
    """

    generation: int
    index: int
    start: int
    stop: int
    full: dict
    mst: dict | None
    locked: dict | None
    done: bool
    status: str = "ok"
    message: str = ""
    compute_seconds: float = 0.0


@dataclass
class RunResult:
    """A completed run (what the cache stores); ``status``/``message`` summarise it.

    ``status`` is ``"ok"``, the integrator's (``"diverged"``, ``"step_size_collapse"``,
    ``"max_steps"``) or ``"budget_exceeded"``; ``validity`` the MST solution's warnings in words,
    ``findings`` the same as :class:`pendabsorb.perturbation.validity.Finding` records;
    ``integrator`` the stepper's counts (:class:`pendabsorb.integrate.StepResult`).
    """

    request: RunRequest
    full: dict
    mst: dict | None
    locked: dict | None
    status: str
    message: str
    mst_message: str
    validity: list = field(default_factory=list)
    chunks: int = 0
    compute_seconds: float = 0.0
    integrator: dict = field(default_factory=dict)
    findings: list = field(default_factory=list)

    @property
    def counts(self) -> dict:
        """``chunks``, ``compute_seconds`` and the integrator's step and RHS counts."""
        return {**self.integrator, "chunks": self.chunks, "compute_seconds": self.compute_seconds}

    @property
    def parameters(self) -> dict:
        return self.request.params.as_dict()


class _Outcome:
    """What a job's chunk generator reports back: the finished result, and whether it was cached."""

    __slots__ = ("result", "cached")

    def __init__(self):
        self.result: RunResult | None = None
        self.cached = False


class Job:
    """An iterator of :class:`Chunk` for one request; stops early once superseded.

    The chunk generator is handed the request and an :class:`_Outcome`, never the job itself: a
    generator whose frame referenced its job would make every job a reference cycle, and a cycle
    (with the run's arrays, ~1 MB, in the suspended frame) waits for a full garbage collection --
    bench/load.py (N = 20) saw ~7 MB per session of such jobs at the peak.  Without the cycle a
    job, superseded or finished, is freed as soon as the page drops it.
    """

    def __init__(self, service: SimulationService, request: RunRequest, generation: int):
        self.service = service
        self.request = request
        self.generation = generation
        self._outcome = _Outcome()
        self._it = service._chunks_impl(request, generation, self._outcome)

    @property
    def result(self) -> RunResult | None:
        """The completed run (``None`` until the last chunk was produced)."""
        return self._outcome.result

    @property
    def cached(self) -> bool:
        """Whether the result came from the service's cache."""
        return self._outcome.cached

    def __iter__(self):
        return self

    def __next__(self) -> Chunk:
        if not self.service.is_current(self.generation):
            raise StopIteration
        return next(self._it)

    @property
    def current(self) -> bool:
        return self.service.is_current(self.generation)


_FULL_KEYS = ("t", "phi", "dphi", "u", "du")


class SimulationService:
    """Per-session simulation service: submit requests, pull chunks, cache completed runs.

    Counters ``computed`` (runs computed to completion), ``cache_hits``, ``cancelled``
    (runs superseded before completing) and ``chunks`` (chunks produced) make its behaviour
    testable.
    """

    def __init__(self, options: ServiceOptions | None = None):
        self.options = options or ServiceOptions()
        self.generation = 0
        self._cache: OrderedDict[RunRequest, RunResult] = OrderedDict()
        self.computed = 0
        self.cache_hits = 0
        self.cancelled = 0
        self.chunks = 0
        self._active: Job | None = None
        # the UI computes later chunks in a worker thread while the event loop may start a new
        # job (a cache lookup): the cache is only touched under this lock
        self._lock = threading.Lock()

    # ---- public ------------------------------------------------------------------------
    def submit(self, request: RunRequest) -> Job:
        """Start ``request``; every earlier job becomes stale and yields nothing more."""
        if not isinstance(request, RunRequest):
            raise ParameterError("request", type(request).__name__, "a RunRequest")
        if self._active is not None and self._active.result is None:
            self.cancelled += 1
        self.generation += 1
        job = Job(self, request, self.generation)
        self._active = job
        return job

    def is_current(self, generation: int) -> bool:
        return generation == self.generation

    def cancel(self) -> None:
        """Make the job in flight stale without starting another."""
        if self._active is not None and self._active.result is None:
            self.cancelled += 1
        self.generation += 1
        self._active = None

    def run(self, request: RunRequest) -> RunResult:
        """Compute (or fetch) ``request`` to completion, synchronously."""
        job = self.submit(request)
        for _ in job:
            pass
        assert job.result is not None
        return job.result

    def cached(self, request: RunRequest) -> RunResult | None:
        with self._lock:
            return self._cache.get(request)

    # ---- implementation ----------------------------------------------------------------
    def _store(self, res: RunResult) -> None:
        with self._lock:
            self._cache[res.request] = res
            self._cache.move_to_end(res.request)
            while len(self._cache) > self.options.cache_size:
                self._cache.popitem(last=False)

    def _chunks_impl(self, req: RunRequest, generation: int, outcome: _Outcome):
        with self._lock:
            hit = self._cache.get(req)
            if hit is not None:
                self._cache.move_to_end(req)
        if hit is not None:
            self.cache_hits += 1
            outcome.cached = True
            outcome.result = hit
            self.chunks += 1
            yield Chunk(generation, 0, 0, len(hit.full["t"]), hit.full, hit.mst, hit.locked, True,
                        hit.status, hit.message)
            return
        t_all = req.t
        n = t_all.shape[0]
        bounds = [0, min(n, self.options.first_chunk)]
        while bounds[-1] < n:
            bounds.append(min(n, bounds[-1] + self.options.chunk))
        full = {k: np.full(n, np.nan) for k in _FULL_KEYS}
        full["t"] = t_all
        pos_all = None  # the mechanism's positions, filled chunk by chunk (pointwise in the samples)
        mst = None
        locked_all = None
        status, message = "ok", ""
        run = None  # the numerical solution's stepper
        ylock = None
        total = 0.0
        stopped = False
        deadline = limits.current().deadline()  # the request's compute budget, checked per chunk
        for idx in range(len(bounds) - 1):
            i0, i1 = bounds[idx], bounds[idx + 1]
            t0 = time.perf_counter()
            if not stopped:
                try:
                    deadline.check("this simulation")
                except limits.BudgetExceeded as exc:  # keep what was computed, say why it stops
                    stopped, status, message = True, "budget_exceeded", str(exc)
            # the numerical solution on samples [i0, i1): the stepper continues where the last chunk
            # stopped (its step size and last interpolant kept), as one run over the whole span
            if not stopped:
                if run is None:
                    run = integrate.stepper(req.params, req.model, 0.0, float(t_all[-1]), rtol=req.rtol,
                                            atol=req.atol)
                step = run.step(t_all[i0:i1])
                for c, k in enumerate(_FULL_KEYS[1:]):
                    full[k][i0:i0 + step.y.shape[0]] = step.y[:, c]
                if not step.success:  # divergence or failure: stop integrating, keep what we have
                    stopped, status, message = True, step.status, step.message
            # the MST solution: its modulation equations are solved once (first chunk, whole grid),
            # its series evaluated on this chunk's samples only -- the first update stays quick
            if mst is None:
                mst = MSTStream(req, t_all)
            mchunk = mst.chunk(i0, i1)
            if req.locked:
                if ylock is None:
                    locked_all = {"phi": np.full(n, np.nan), "u": np.full(n, np.nan)}
                j0 = max(i0 - 1, 0)
                rows = locked_response(req.params, req.model, t_all[j0:i1], ylock)
                locked_all["phi"][j0:i1] = rows[:, 0]
                locked_all["u"][j0:i1] = rows[:, 2]
                ylock = rows[-1].copy()
            dt = time.perf_counter() - t0
            total += dt
            sl = slice(i0, i1)
            fchunk = {k: full[k][sl] for k in _FULL_KEYS}
            pos = models.positions(fchunk["t"], np.nan_to_num(fchunk["phi"]), np.nan_to_num(fchunk["u"]), req.params,
                                   req.model)
            if pos_all is None:
                pos_all = {k: np.empty(n) for k in pos}
            for k, v in pos.items():
                pos_all[k][sl] = v
            fchunk.update({k: pos_all[k][sl] for k in pos})
            lchunk = {k: v[sl] for k, v in locked_all.items()} if locked_all is not None else None
            done = idx == len(bounds) - 2
            self.chunks += 1
            if done:
                mst_all, mst_msg, validity, findings = mst.finish()
                full_pos = dict(full)
                full_pos.update(pos_all)
                res = RunResult(req, full_pos, mst_all, locked_all, status, message, mst_msg, validity,
                                len(bounds) - 1, total, run.counts if run is not None else {}, findings)
                outcome.result = res
                self.computed += 1
                if status != "budget_exceeded":  # a cut-short run must not answer the next request
                    self._store(res)
            yield Chunk(generation, idx, i0, i1, fchunk, mchunk, lchunk, done, status,
                        message or mst.message, dt)
