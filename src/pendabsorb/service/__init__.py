"""Simulation service for the dashboard: caching, chunked streaming and cancellation.

The dashboard asks this module for *runs*: a :class:`RunRequest` (parameters, model, resonance
set, time span, tolerances, options) is turned into a sequence of :class:`Chunk` objects, each
holding the next slice of samples of

* the full numerical solution (``pendabsorb.simulate`` when available),
* the third-order multiple-scales (MST) solution (``pendabsorb.perturbation.solve``),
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
* **One service per browser session** -- the service holds mutable state (generation, cache) and
  is created by each session's UI state object; nothing mutable is shared between sessions.

This module imports numpy/scipy/numba and the pendabsorb core only -- never panel or bokeh.
"""

from __future__ import annotations

import importlib
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..errors import ParameterError
from ..model import equations as models
from ..model.parameters import MODELS, Parameters
from . import limits

# ------------------------------------------------------------------------------------------
# optional engines (written by other engineers; guarded so the page says what is missing)
# ------------------------------------------------------------------------------------------


def _load(name: str):
    try:
        return importlib.import_module(name)
    except Exception:  # ImportError, or an engine that fails at import: report, don't crash
        return None


def integrate_engine():
    """``pendabsorb.integrate`` if importable and exposing ``simulate``, else ``None``."""
    mod = _load("pendabsorb.integrate")
    return mod if mod is not None and hasattr(mod, "simulate") else None


def perturbation_engine():
    """``pendabsorb.perturbation`` if importable and exposing ``solve``, else ``None``."""
    mod = _load("pendabsorb.perturbation")
    return mod if mod is not None and hasattr(mod, "solve") else None


MST_UNAVAILABLE = "perturbation engine not available (pendabsorb.perturbation is not installed yet)"

# Resonance sets offered when the perturbation engine does not list its own.
FALLBACK_RESONANCES = ("none", "primary", "pivot-pendulum", "pivot-absorber", "internal-1to1",
                       "internal-2to1", "primary,internal-1to1", "primary,internal-2to1",
                       "pivot-absorber,internal-2to1")


def resonance_names() -> tuple[str, ...]:
    """The resonance sets of the perturbation engine (or the documented fallback list)."""
    mod = perturbation_engine()
    names = getattr(mod, "RESONANCES", None) if mod is not None else None
    if names:
        names = tuple(names)
        extra = tuple(n for n in FALLBACK_RESONANCES if "," in n and n not in names)
        return names + extra
    return FALLBACK_RESONANCES


# ------------------------------------------------------------------------------------------
# the locked-absorber kernel (u == u_s, du == 0) and the fixed-step fallback integrator
# ------------------------------------------------------------------------------------------


@njit(cache=True)
def _rk4_grid(mid, p, y0, t, substeps, locked, out):
    """Classical RK4 on the sample grid ``t`` with ``substeps`` equal steps between samples.

    ``locked`` freezes the absorber: after every right-hand-side call ``du/dt`` and
    ``d(du)/dt`` are set to 0, so ``u`` stays at its initial value (the static equilibrium
    ``u_s`` when started there) and ``du`` at 0 -- the pendulum then moves with the absorber
    clamped at ``L = ell + ell0 + u_s``.  Writes ``out[i, :]`` = state at ``t[i]``; returns the
    number of samples written before the state left ``|phi| <= 20`` (divergence) or went NaN.
    """
    n = t.shape[0]
    y = y0.copy()
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    out[0, :] = y
    for i in range(1, n):
        h = (t[i] - t[i - 1]) / substeps
        tt = t[i - 1]
        for _ in range(substeps):
            models.rhs(mid, tt, y, p, k1)
            if locked:
                k1[2] = 0.0
                k1[3] = 0.0
            for j in range(4):
                tmp[j] = y[j] + 0.5 * h * k1[j]
            models.rhs(mid, tt + 0.5 * h, tmp, p, k2)
            if locked:
                k2[2] = 0.0
                k2[3] = 0.0
            for j in range(4):
                tmp[j] = y[j] + 0.5 * h * k2[j]
            models.rhs(mid, tt + 0.5 * h, tmp, p, k3)
            if locked:
                k3[2] = 0.0
                k3[3] = 0.0
            for j in range(4):
                tmp[j] = y[j] + h * k3[j]
            models.rhs(mid, tt + h, tmp, p, k4)
            if locked:
                k4[2] = 0.0
                k4[3] = 0.0
            for j in range(4):
                y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            tt += h
        out[i, :] = y
        if not (abs(y[0]) <= 20.0) or not (abs(y[2]) <= 1e6):
            return i + 1
    return n


def _substeps(params: Parameters, model: str, dt: float, per_period: int = 200) -> int:
    """RK4 substeps per sample so the fastest relevant period gets >= ``per_period`` steps."""
    w1, w2 = params.omega_linear(model)
    wmax = max(w1, w2, params.Omega, params.Omega1, 1e-9)
    h_max = 2 * math.pi / wmax / per_period
    return max(1, int(math.ceil(dt / h_max)))


def locked_response(params: Parameters, model: str, t: np.ndarray, y0: np.ndarray | None = None) -> np.ndarray:
    """Response with the absorber locked at its static equilibrium (u == u_s, du == 0).

    The model's own right-hand side is integrated with the absorber's equation frozen
    (``du/dt = d(du)/dt = 0``) from ``[phi0, dphi0, u_s, 0]``, by fixed-step RK4 with at least
    200 steps per period of the fastest linear or forcing frequency (global error about
    ``(omega h)^4``, about 1e-7 relative, far below plotting resolution).  This is what the absorber "buys": compare
    it with the free-absorber response.

    Parameters
    ----------
    params : Parameters
    model : str
        One of :data:`pendabsorb.model.parameters.MODELS`.
    t : ndarray
        Increasing sample times (s), ``t[0]`` the start.
    y0 : ndarray, optional
        Start state ``[phi, dphi, u, du]`` (model coordinates); default the locked start.

    Returns
    -------
    ndarray, shape (len(t), 4)
        ``[phi, dphi, u, du]`` at ``t``; rows after a divergence are NaN.
    """
    _check_model(model)
    t = np.ascontiguousarray(t, dtype=float)
    if y0 is None:
        y0 = np.array([params.phi0, params.dphi0, params.u_s(model), 0.0])
    return _grid_impl(params, model, t, np.asarray(y0, dtype=float), True)


def rk4_response(params: Parameters, model: str, t: np.ndarray, y0: np.ndarray | None = None) -> np.ndarray:
    """Free (unlocked) response by the same fixed-step RK4: fallback while ``integrate`` is absent."""
    _check_model(model)
    t = np.ascontiguousarray(t, dtype=float)
    if y0 is None:
        y0 = models.initial_state(params, model)
    return _grid_impl(params, model, t, np.asarray(y0, dtype=float), False)


def _grid_impl(params, model, t, y0, locked):
    out = np.full((t.shape[0], 4), np.nan)
    if t.shape[0] == 0:
        return out
    dt = float(np.max(np.diff(t))) if t.shape[0] > 1 else 0.0
    sub = _substeps(params, model, dt) if dt > 0 else 1
    _rk4_grid(models.model_id(model), models.pack(params, model), y0, t, sub, locked, out)
    return out


def _check_model(model):
    if model not in MODELS:
        raise ParameterError("model", model, "one of " + ", ".join(MODELS))


# ------------------------------------------------------------------------------------------
# requests, chunks, jobs
# ------------------------------------------------------------------------------------------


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
    """

    params: Parameters
    model: str = "centered"
    resonance: str = "none"
    t_end: float = 200.0
    points: int = 5000
    rtol: float = 1e-9
    atol: float = 1e-11
    locked: bool = False

    def __post_init__(self):
        _check_model(self.model)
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
    """A completed run (what the cache stores); ``status``/``message`` summarise it."""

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
        y = None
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
            # the numerical solution on samples [i0, i1): integrate from the previous sample
            if not stopped:
                j0 = max(i0 - 1, 0)
                seg = t_all[j0:i1]
                y, st, msg = _integrate(req, seg, y)
                if y is None:  # divergence or failure: stop integrating, keep what we have
                    stopped = True
                    status, message = st, msg
                else:
                    rows = y
                    for c, k in enumerate(_FULL_KEYS[1:]):
                        full[k][j0:j0 + rows.shape[0]] = rows[:, c]
                    if st != "ok":
                        stopped, status, message = True, st, msg
                    y = _state_at(full, i1 - 1)
                    if not np.all(np.isfinite(y)):
                        stopped = True
            # the MST solution: its modulation equations are solved once (first chunk, whole grid),
            # its series evaluated on this chunk's samples only -- the first update stays quick
            if mst is None:
                mst = _MSTStream(req, t_all)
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
                mst_all, mst_msg, validity = mst.finish()
                full_pos = dict(full)
                full_pos.update(pos_all)
                res = RunResult(req, full_pos, mst_all, locked_all, status, message, mst_msg, validity,
                                len(bounds) - 1, total)
                outcome.result = res
                self.computed += 1
                if status != "budget_exceeded":  # a cut-short run must not answer the next request
                    self._store(res)
            yield Chunk(generation, idx, i0, i1, fchunk, mchunk, lchunk, done, status,
                        message or mst.message, dt)


def _state_at(full: dict, i: int) -> np.ndarray:
    """The state ``[phi, dphi, u, du]`` at sample ``i`` of the run's columns (the next chunk's start)."""
    return np.array([full[k][i] for k in _FULL_KEYS[1:]])


def _integrate(req: RunRequest, seg: np.ndarray, y_prev):
    """Integrate the full equations over the sample times ``seg``; rows = [phi, dphi, u, du].

    Returns ``(rows or None, status, message)``; rows stop early (fewer than ``len(seg)``) when
    the run did.  Uses ``pendabsorb.integrate`` (adaptive DOP853 with dense output) when it
    exists -- its lean ``samples`` entry point, on the run's own sample times -- else the
    service's fixed-step RK4 (stated in the message).
    """
    eng = integrate_engine()
    p = req.params
    if eng is not None:
        if seg.shape[0] < 2:
            return np.asarray([y_prev if y_prev is not None else models.initial_state(p, req.model)]), "ok", ""
        lean = getattr(eng, "samples", None)
        if lean is not None:
            rows, status, msg = lean(p, req.model, seg, y_prev, rtol=req.rtol, atol=req.atol)
            ok = status == "success"
        else:  # an engine without it: the public simulate on the same grid
            kw = dict(model=req.model, t_end=float(seg[-1]), points=int(seg.shape[0]), rtol=req.rtol, atol=req.atol)
            if y_prev is not None:
                kw.update(y0=np.asarray(y_prev, dtype=float), t_start=float(seg[0]))
            tr = eng.simulate(p, **kw)
            rows = np.column_stack([np.asarray(tr.phi), np.asarray(tr.dphi), np.asarray(tr.u), np.asarray(tr.du)])
            status = str(getattr(tr, "status", "ok"))
            ok = bool(getattr(tr, "success", True))
            msg = str(getattr(tr, "message", ""))
        return rows, ("ok" if ok else (status if status != "ok" else "failed")), ("" if ok else msg)
    y0 = None if y_prev is None else np.asarray(y_prev, dtype=float)
    rows = rk4_response(p, req.model, seg, y0)
    if not np.all(np.isfinite(rows)):
        return rows, "diverged", "the numerical solution diverged (|phi| > 20 rad)"
    return rows, "ok", ""


_MST_KEYS = ("phi", "dphi", "u", "du", "a1", "a2")


def _mst(req: RunRequest, t: np.ndarray):
    """The MST solution on ``t`` (dict of arrays), a message, and its validity warnings."""
    eng = perturbation_engine()
    if eng is None:
        return None, MST_UNAVAILABLE, []
    try:
        sol = eng.solve(req.params, model=req.model, resonance=req.resonance, t=t)
    except ParameterError as exc:
        return None, f"perturbation: {exc}", []
    except Exception as exc:  # the engine's own failure must not take the page down
        return None, f"perturbation engine failed: {type(exc).__name__}: {exc}", []
    out = {}
    for k in _MST_KEYS:
        v = getattr(sol, k, None)
        if v is not None:
            out[k] = np.asarray(v, dtype=float)
    validity = list(getattr(sol, "validity", []) or [])
    msg = str(getattr(sol, "message", "") or "")
    failed = getattr(sol, "status", "ok") == "failed"
    return out, (f"perturbation solution failed: {msg}" if failed else ""), validity


class _MSTStream:
    """The MST columns of one run, chunk by chunk, paying for the solution once.

    With the engine's ``modulate`` the modulation equations are solved once on the whole grid
    and each chunk evaluates the series on its own samples (pointwise in t: the assembled
    columns are those of one ``solve`` on the whole grid); status, message and validity come
    from the assembled columns in :meth:`finish`.  An engine without ``modulate`` is solved
    once on the whole grid up front.
    """

    def __init__(self, req: RunRequest, t: np.ndarray):
        self.all, self.message, self.validity = None, "", []
        self._mod = None
        eng = perturbation_engine()
        modulate = getattr(eng, "modulate", None) if eng is not None else None
        if modulate is None:
            self.all, self.message, self.validity = _mst(req, t)
            return
        try:
            self._mod = modulate(req.params, model=req.model, resonance=req.resonance, t=t)
        except ParameterError as exc:
            self.message = f"perturbation: {exc}"
            return
        except Exception as exc:  # the engine's own failure must not take the page down
            self.message = f"perturbation engine failed: {type(exc).__name__}: {exc}"
            return
        self.all = {k: np.full(t.shape[0], np.nan) for k in _MST_KEYS}

    def chunk(self, i0: int, i1: int) -> dict | None:
        """The columns on samples ``[i0, i1)`` (views of the run's columns), or None."""
        if self._mod is not None:
            try:
                cols = self._mod.columns(i0, i1)
            except Exception as exc:  # the engine's own failure must not take the page down
                self._mod, self.all = None, None
                self.message = f"perturbation engine failed: {type(exc).__name__}: {exc}"
                return None
            finite = True
            for k in _MST_KEYS:
                v = cols[k]
                self.all[k][i0:i1] = v
                if k in ("phi", "dphi", "u", "du") and finite and not np.all(np.isfinite(v)):
                    finite = False
            if not finite:
                self.message = "perturbation solution failed: the modulation equations blew up (amplitudes not finite)"
        return {k: v[i0:i1] for k, v in self.all.items()} if self.all is not None else None

    def finish(self):
        """``(columns or None, message, validity)`` of the whole run (after its last chunk)."""
        if self._mod is not None:
            status, msg, self.validity = self._mod.assess(self.all)
            self.message = f"perturbation solution failed: {msg}" if status == "failed" else ""
        return self.all, self.message, self.validity


# ------------------------------------------------------------------------------------------
# derived quantities the info panel and the envelope plot need (pure functions, tested)
# ------------------------------------------------------------------------------------------


def envelope(x: np.ndarray, dx: np.ndarray, omega: float, centre: float = 0.0) -> np.ndarray:
    """Instantaneous amplitude ``sqrt((x - centre)^2 + (dx/omega)^2)`` of a near-harmonic signal.

    For ``x = c + A cos(omega t + th)`` with slowly varying ``A`` this returns ``A`` exactly;
    it is the numerical counterpart of the MST amplitudes (phi ~ eps a1 cos(...)).
    """
    if not omega > 0:
        raise ParameterError("omega", omega, "omega > 0 rad/s")
    return np.sqrt((np.asarray(x) - centre) ** 2 + (np.asarray(dx) / omega) ** 2)


def detunings(params: Parameters, model: str) -> dict:
    """Detunings of every resonance relation of physics.md section 5 (scaled as there).

    Returns a dict ``name -> (sigma, relation)``: sigma1 = (Omega1 - omega1)/eps^2,
    sigma2 (pendulum) = (Omega - omega1)/eps^2, sigma2 (absorber) = (Omega - omega2)/eps^2,
    sigma3 (1:1) = (omega2 - omega1)/eps^2, sigma3 (2:1) = (omega2 - 2 omega1)/eps.
    """
    w1, w2 = params.omega_linear(model)
    e = params.eps
    return {
        "primary": ((params.Omega1 - w1) / e**2, r"\Omega_1 = \omega_1 + \varepsilon^2\sigma_1"),
        "pivot-pendulum": ((params.Omega - w1) / e**2, r"\Omega = \omega_1 + \varepsilon^2\sigma_2"),
        "pivot-absorber": ((params.Omega - w2) / e**2, r"\Omega = \omega_2 + \varepsilon^2\sigma_2"),
        "internal-1to1": ((w2 - w1) / e**2, r"\omega_2 = \omega_1 + \varepsilon^2\sigma_3"),
        "internal-2to1": ((w2 - 2 * w1) / e, r"\omega_2 = 2\omega_1 + \varepsilon\sigma_3"),
    }


def routh_hurwitz_latex(n: int = 4) -> str:
    r"""Routh--Hurwitz conditions for ``lambda^n + c_1 lambda^{n-1} + ... + c_n`` (n = 2 or 4)."""
    if n == 2:
        return r"\lambda^2 + c_1\lambda + c_2 = 0:\quad c_1 > 0,\; c_2 > 0"
    if n == 4:
        return (r"\lambda^4 + c_1\lambda^3 + c_2\lambda^2 + c_3\lambda + c_4 = 0:\quad "
                r"c_1 > 0,\; c_1c_2 - c_3 > 0,\; c_3(c_1c_2 - c_3) - c_1^2c_4 > 0,\; c_4 > 0")
    raise ParameterError("n", n, "2 or 4")


def hat_warnings(params: Parameters, limit: float = 10.0) -> list[str]:
    """Plain-word warnings for hatted values far from O(1) (physics.md section 4)."""
    s = params.scaled.as_dict()
    out = []
    words = {"c1_hat": "pendulum damping", "c2_hat": "absorber damping", "f_hat": "torque",
             "a_hat": "vertical pivot motion", "b_hat": "horizontal pivot motion", "gamma0": "initial angle",
             "xi0": "initial absorber offset"}
    for k, w in words.items():
        v = abs(s[k])
        if v > limit:
            out.append(f"The {w} is large for this eps ({k} = {s[k]:.3g}, should be about 1): the third-order "
                       "solution may be off; lower the value or raise eps.")
    return out
