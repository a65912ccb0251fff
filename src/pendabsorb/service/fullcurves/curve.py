"""Full-equation resonance curves as jobs: the request, its checks, the worker and its result.

A :class:`FullCurveRequest` (frozen, validated) names the problem and the method: periodic orbits
by shooting and continuation with Floquet stability, every branch switched onto at its branch
points (:func:`pendabsorb.dynamics.orbits.resonance_orbits`), or a settled up/down sweep
(:func:`pendabsorb.dynamics.sweeps.sweep`); docs/physics.md §7 says what each finds.
:func:`check` refuses, as types, what is not started (:class:`NotForced`, :class:`OverCap`).
A :class:`FullCurveJob` runs one request, reports every point it finishes to ``on_point(value,
record)`` and stops at the next point on :meth:`FullCurveJob.cancel`, at the server's compute budget
or its continuation cap (docs/class-server.md, the server's caps), keeping what was done.  Its
:class:`FullCurveResult` holds status, message, counts and what :func:`compare` needs to measure the
gap to the multiple-scales curve (:func:`pendabsorb.dynamics.orbits.compare_with_mst`).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ...dynamics.callback import STOPPED
from ...dynamics.orbits import compare_with_mst, resonance_orbits
from ...dynamics.sweeps import SweepOptions, sweep
from ...errors import ParameterError, PendabsorbError
from ...model.parameters import MODELS, Parameters
from .. import limits
from ..curves import CURVE_VARY, JobResult  # the page's curves vary the same parameters

METHODS = ("orbits", "sweep")
POINTS = (10, 400)  # the range of ``points`` a request takes (the page's box and address share it)
# default ``points`` per method, each measured to finish well inside the default compute budget
# (30 s) on a 2-core machine shared with other sessions: 24 values per direction took 3-10 s per
# preset (load ~3.5), 120 per direction had hit the budget at 208 of 240
DEFAULT_POINTS = {"orbits": 120, "sweep": 24}
SYMBOL = {"Omega1": "Ω₁", "Omega": "Ω", "F": "F*", "a": "a", "b": "b"}
ABBREV = {"fold": "fold", "BP": "BP", "period-doubling": "PD", "neimark-sacker": "NS"}
STATUSES = ("done", "partial", "cancelled", "capped", "failed")


class NotComputed(PendabsorbError):
    """A request the service does not start; ``words`` says why in the page's language."""

    def __init__(self, words: str):
        self.words = words
        super().__init__(words)


class NotForced(NotComputed):
    """Nothing drives the motion periodically at the start of the range: no orbit to follow.

    Attributes
    ----------
    vary : str
    value : float
        The start of the range, where nothing is forced.
    """

    def __init__(self, vary: str, value: float):
        self.vary, self.value = vary, float(value)
        sym = SYMBOL.get(vary, vary)
        super().__init__(
            f"nothing drives this motion periodically at {sym} = {value:.4g} (no torque F* at Ω₁ > 0 and no "
            "pivot motion a, b at Ω > 0): the full-equation curve follows forced periodic responses, and "
            "there are none here. Choose a forced preset, or give the torque or the pivot an amplitude.")


class OverCap(NotComputed):
    """``points`` above the server's cap for the method.

    Attributes
    ----------
    name : str
        ``"points"``.
    value, cap : int
    limit : str
        The :class:`~pendabsorb.service.limits.Limits` field; ``env`` its environment variable.
    """

    def __init__(self, method: str, value: int, cap: int):
        self.name, self.value, self.cap = "points", int(value), int(cap)
        if method == "orbits":
            what, self.limit, self.env = ("orbits per continuation", "max_continuation_points",
                                          "PENDABSORB_MAX_CONTINUATION_POINTS")
        else:
            what, self.limit, self.env = "values per sweep direction", "max_sweep_points", "PENDABSORB_MAX_SWEEP_POINTS"
        super().__init__(f"points = {value} is more than this server allows: at most {cap:,} {what} "
                         f"({self.limit}). Lower 'points' (the operator sets the limit with {self.env}).")


@dataclass(frozen=True)
class FullCurveRequest:
    """One full-equation curve: the problem on the page and how to compute it.

    Attributes
    ----------
    params : Parameters
        The parameter set (``vary`` replaced along the range).
    model : str
        The equation set, one of :data:`pendabsorb.model.parameters.MODELS`.
    vary : str
        The abscissa, one of :data:`CURVE_VARY` (units of that parameter).
    start, stop : float
        Its range, finite and distinct.
    method : str
        ``"orbits"`` (continuation) or ``"sweep"`` (settled up/down sweep).
    points : int
        Orbits along the branch (folds add more) or values per sweep direction, in :data:`POINTS`.

    Raises
    ------
    ParameterError
        Naming the field and its allowed values.
    """

    params: Parameters
    model: str
    vary: str
    start: float
    stop: float
    method: str = "orbits"
    points: int = DEFAULT_POINTS["orbits"]

    def __post_init__(self):
        if not isinstance(self.params, Parameters):
            raise ParameterError("params", type(self.params).__name__, "a pendabsorb.Parameters instance")
        if self.model not in MODELS:
            raise ParameterError("model", self.model, "one of " + ", ".join(MODELS))
        if self.vary not in CURVE_VARY:
            raise ParameterError("vary", self.vary, "one of " + ", ".join(CURVE_VARY))
        for name in ("start", "stop"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not math.isfinite(v):
                raise ParameterError(name, v, "a finite number")
            object.__setattr__(self, name, float(v))
        if self.start == self.stop:
            raise ParameterError("stop", self.stop, f"a value other than start = {self.start:g}")
        if self.method not in METHODS:
            raise ParameterError("method", self.method, "one of " + ", ".join(METHODS))
        lo, hi = POINTS
        if isinstance(self.points, bool) or not isinstance(self.points, (int, np.integer)) or \
                not lo <= self.points <= hi:
            raise ParameterError("points", self.points, f"an integer in [{lo}, {hi}]")
        object.__setattr__(self, "points", int(self.points))

    def computed_range(self) -> tuple[float, float]:
        """The range the work runs over: an amplitude range from zero starts a little way in
        (half a percent of it), since at zero nothing drives the motion and no orbit exists."""
        a, b = self.start, self.stop
        if self.vary in ("F", "a", "b") and min(a, b) <= 0 < max(a, b):
            lo = 0.005 * max(a, b)
            return (lo, b) if a <= 0 else (a, lo)
        return a, b


def check(request: FullCurveRequest, lim: limits.Limits | None = None) -> None:
    """Refuse what is not started: :class:`NotForced` (no periodic forcing), :class:`OverCap`."""
    start, _ = request.computed_range()
    p, vary = request.params, request.vary
    val = lambda k: start if vary == k else getattr(p, k)  # at the start of the range
    if not ((val("F") > 0 and val("Omega1") > 0) or ((val("a") > 0 or val("b") > 0) and val("Omega") > 0)):
        raise NotForced(vary, start)
    lim = lim or limits.current()
    cap = lim.max_continuation_points if request.method == "orbits" else lim.max_sweep_points
    if request.points > cap:
        raise OverCap(request.method, request.points, cap)


@dataclass
class FullCurveResult(JobResult):
    """A finished (or stopped) curve job, in the shape of the service's other results.

    Attributes
    ----------
    request : FullCurveRequest
    status : str
        One of :data:`STATUSES`: ``partial`` a branch ended early, ``capped`` the budget or the
        continuation cap stopped it (``stop`` says which: ``"budget"`` or ``"cap"``).
    message : str
        The summary in the page's symbols.
    error : Exception or None
        The :class:`ParameterError` (or other error) of a ``failed`` job.
    counts : dict
        ``points`` (reported) and the method's own counts.
    labels : list of (x, y, text)
        Bifurcation (fold, BP, PD, NS) and jump labels.
    branches : object
        What :func:`compare` reads (OrbitBranch(es), or the sweep's passes).
    seconds, budget_s, cap
        Time taken (s), the compute budget (s) and the continuation cap it ran under.
    comparison, why_not
        :func:`compare`'s answer once done (with an MST curve to compare with).
    curve : OrbitCurve or None
    """

    stop: str | None = None
    labels: list = field(default_factory=list)
    branches: object = None
    seconds: float = 0.0
    budget_s: float = 0.0
    cap: int = 0
    comparison: dict | None = None
    why_not: str | None = None
    curve: object = None

    @property
    def parameters(self) -> dict:
        """The request's parameter set and choices."""
        r = self.request
        return {**r.params.as_dict(), "model": r.model, "vary": r.vary, "start": r.start, "stop": r.stop,
                "method": r.method, "points": r.points}


class FullCurveJob:
    """One :class:`FullCurveRequest` at work: points reported as they finish, cancel, result.

    Parameters
    ----------
    request : FullCurveRequest
    on_point : callable, optional
        ``on_point(value, record)`` per finished point (worker thread), ``record`` with ``phi``,
        ``u`` (half peak-to-peak, rad and m), ``stable`` and ``branch``; returning ``False`` stops.
    mst_curve : callable, optional
        ``mst_curve() -> ResonanceCurve or None``, the curve to compare with once done.
    lim : Limits, optional
        The caps (default :func:`pendabsorb.service.limits.current`).

    Raises
    ------
    NotComputed
        :class:`NotForced` or :class:`OverCap` (:func:`check`): the job does not exist.
    """

    def __init__(self, request: FullCurveRequest, on_point=None, mst_curve=None, lim: limits.Limits | None = None):
        self.lim = lim or limits.current()
        check(request, self.lim)
        self.request, self._on_point, self._mst_curve = request, on_point, mst_curve
        self.points: list = []  # (value, phi, u, stable, branch) as computed
        self.result: FullCurveResult | None = None
        self.discarded = False
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._deadline = None
        self.stop_reason: str | None = None

    def cancel(self, discard: bool = False) -> None:
        """Stop at the next point; ``discard``: superseded, so skip the comparison too."""
        self.discarded = self.discarded or discard
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        return self._done.wait(timeout)

    def _point(self, value, phi, u, stable, branch) -> bool:
        """Record and report one finished point; False once the job must stop (``stop_reason``)."""
        pt = (float(value), float(phi), float(u), bool(stable), int(branch))
        self.points.append(pt)
        if self._on_point is not None and self._on_point(pt[0], dict(zip(("phi", "u", "stable", "branch"),
                                                                           pt[1:]))) is False:
            self._cancel.set()
        if self._cancel.is_set():
            self.stop_reason = "cancelled"
        elif self._deadline.expired:
            self.stop_reason = "budget"
        elif self.request.method == "orbits" and len(self.points) >= self.lim.max_continuation_points:
            self.stop_reason = "cap"  # folds add steps beyond the requested points
        return self.stop_reason is None

    def run(self) -> FullCurveResult:
        """Compute (in the calling thread) and return the result; never raises."""
        req, lim = self.request, self.lim
        self._deadline = lim.deadline()
        t0 = time.monotonic()
        res = FullCurveResult(req, "failed", "", budget_s=lim.compute_budget_s, cap=lim.max_continuation_points)
        try:
            (_orbits if req.method == "orbits" else _sweep)(self, res)
        except limits.BudgetExceeded:
            res.status, res.stop, res.message = "capped", "budget", ""
        except ParameterError as exc:
            res.status, res.message, res.error = "failed", str(exc), exc
        except Exception as exc:  # noqa: BLE001 - shown in the page, never a silently dead worker
            res.status, res.message, res.error = "failed", f"internal error: {type(exc).__name__}: {exc}", exc
        res.seconds = time.monotonic() - t0
        res.counts["points"] = len(self.points)
        if res.status != "failed" and not self.discarded and self._mst_curve is not None:
            res.comparison, res.why_not = compare(res, self._mst_curve())
        self.result = res
        self._done.set()
        return res


def _orbits(job: FullCurveJob, res: FullCurveResult) -> None:
    """Every branch of periodic orbits over the range, each orbit reported with its branch number."""
    req = job.request
    start, stop = req.computed_range()
    last = []  # the last orbit reported: (branch, lam), where a cancel or a cap left off

    def on_point(lam, d):  # the one protocol of pendabsorb.dynamics.callback
        if job.cancelled:
            job.stop_reason = "cancelled"
            return False  # the continuation stops here and returns the branches so far
        last[:] = [d["branch"], float(lam)]
        return None if job._point(lam, d.get("phi_amp", np.nan), d.get("u_amp", np.nan), d.get("stable", False),
                                  d["branch"]) else False

    oc = resonance_orbits(req.params, model=req.model, vary=req.vary, start=start, stop=stop, points=req.points,
                          on_point=on_point)
    brs = [b for b in oc.branches if len(b)]
    # a BP lies on two branches (and is labelled on both): one label per located BP
    res.labels = [(float(b.lam[i]), float(b.phi_amp[i]), ABBREV.get(lab, lab))
                  for b in brs for i, lab in b.labels if lab != "BP"]
    res.labels += [(float(bp["lam"]), float(bp["phi_amp"]), ABBREV["BP"]) for bp in oc.branch_points]
    why = job.stop_reason
    sym = SYMBOL.get(req.vary, req.vary)
    n_bp = len(oc.branch_points)
    res.counts.update(orbits=sum(len(b) for b in brs), branches=len(brs), branch_points=n_bp,
                      steps=sum(b.n_steps for b in brs), integrations=sum(b.n_integrations for b in brs))
    c = res.counts
    counts = (f"{c['orbits']} periodic orbits on {len(brs)} branch{'es' if len(brs) != 1 else ''}, "
              f"{n_bp} branch point{'s' if n_bp != 1 else ''} (BP) ({c['steps']} continuation steps, "
              f"{c['integrations']} integrations)")
    at = f"branch {last[0]} at {sym} = {last[1]:.4g}" if last else ""
    if why in ("budget", "cap"):
        status, words = "capped", ""
    elif why == "cancelled" or oc.status == STOPPED:
        status, words = "cancelled", f"cancelled on {at}" if at else "cancelled"
    elif not brs:
        status, words = "failed", (f"no periodic orbit found at the start of the range, {sym} = {start:.4g} "
                                   "(the shooting did not converge there)")
    elif oc.status == "ok":
        tol = 1e-9 * max(1.0, abs(stop))
        ends = [float(b.lam[-1]) for b in brs
                if b.success and min(abs(b.lam[-1] - start), abs(b.lam[-1] - stop)) <= tol]
        words = f"reached the end of the range at {sym} = {ends[0]:.4g}" if ends else "covered the range"
        if len(brs) > 1:
            words += "; the other branches were switched onto at the branch points and followed to their ends"
        status = "done"
    else:
        status, words = "partial", _where_stopped(oc, req.vary)
    res.status, res.stop, res.curve = status, why, oc
    res.branches = brs[0] if len(brs) == 1 else (brs or None)
    res.message = f"{counts}; {words}" if words else counts


def _where_stopped(oc, vary: str) -> str:
    """Where the branches stopped and why (``OrbitCurve.problems``, parameters by name), in the
    page's symbols; the curve's message when it names no problem (stopped on request)."""
    return ("; ".join(oc.problems) or oc.message).replace(f"{vary} = ", f"{SYMBOL.get(vary, vary)} = ")


def _sweep(job: FullCurveJob, res: FullCurveResult) -> None:
    """Settled sweep up, then down from where it ended; jumps and PD onsets labelled."""
    req, n = job.request, job.request.points
    start, stop = req.computed_range()
    parts = ([], [])  # per pass: (lam, phi, u, settled, response periods) of each value

    def on_point(lam, r):  # after every settled value of both passes, in order (dynamics.callback)
        b = 0 if r["direction"] == "up" else 1
        parts[b].append((float(lam), r["phi_amp"], r["u_amp"], bool(r["settled"]), int(r["response_periods"])))
        return job._point(lam, r["phi_amp"], r["u_amp"], r["settled"], b)

    # one call: up, then down from where the up pass ended, every value streamed as it settles
    sweep(req.params, model=req.model, vary=req.vary, values=np.linspace(start, stop, n), direction="both",
          options=SweepOptions(), on_point=on_point)
    why = job.stop_reason
    status = {"cancelled": "cancelled", "budget": "capped"}.get(why, "done")
    # a jump (and the fold it stands for) only from both passes complete over the same values:
    # a pass cut short ends anywhere, and its last step is no jump
    complete = status == "done" and all(len(q) == n for q in parts)
    branches, labels = [], []
    for b, rows in enumerate(parts):
        if not rows:
            continue
        lam, phi, u, st, rp = (list(c) for c in zip(*rows))
        j = _jump(phi)
        if j is None:
            branches.append(SweepAsBranch(lam, phi, u, st))
        else:
            # two pieces, so the comparison never interpolates across the step; a jump (the
            # last point before it) stands for the fold the sweep fell off
            branches.append(SweepAsBranch(lam[:j + 1], phi[:j + 1], u[:j + 1], st[:j + 1], [j] if complete else []))
            branches.append(SweepAsBranch(lam[j + 1:], phi[j + 1:], u[j + 1:], st[j + 1:]))
            if complete:
                labels.append((lam[j], phi[j], "jump ↑" if b == 0 else "jump ↓"))
        rp = np.asarray(rp)
        for i in np.flatnonzero((rp[1:] == 2) & (rp[:-1] == 1)):
            labels.append((lam[i + 1], phi[i + 1], "PD"))
    n_done = sum(len(q) for q in parts)
    n_set = sum(r[3] for q in parts for r in q)
    res.counts.update(values=n_done, settled=n_set)
    res.message = f"{n_done} of {2 * n} sweep values (up, then down), {n_set} settled"
    if status == "cancelled":
        res.message += "; cancelled, so no jump is marked (that needs both passes complete)"
    res.status, res.stop, res.branches, res.labels = status, why, branches, labels


class SweepAsBranch:
    """A sweep pass in the shape :func:`compare_with_mst` reads (lam, amplitudes, stable)."""

    def __init__(self, lam, phi_amp, u_amp, stable, folds=()):
        self.lam, self.phi_amp, self.u_amp = np.asarray(lam), np.asarray(phi_amp), np.asarray(u_amp)
        self.stable = np.asarray(stable, bool)
        self._folds = list(folds)

    def indices(self, label):
        return list(self._folds) if label == "fold" else []


def _jump(amp) -> int | None:
    """Index of a sweep's jump (largest amplitude step, if it stands out), else None."""
    a = np.asarray(amp, float)
    if len(a) < 4 or not np.all(np.isfinite(a)):
        return None
    d = np.abs(np.diff(a))
    j = int(np.argmax(d))
    if d[j] > 5 * np.median(d) and d[j] > 0.1 * np.max(np.abs(a)):
        return j
    return None


def compare(res: FullCurveResult, curve) -> tuple[dict | None, str | None]:
    """The gap between a full-equation curve and the multiple-scales ``curve`` on the page.

    Returns
    -------
    (comparison, why_not)
        ``comparison``: ``max_rel_gap, worst_at, n_compared, full_folds, mst_folds, fold_gaps,
        branches`` (:func:`pendabsorb.dynamics.orbits.compare_with_mst` on each MST branch), or
        None with ``why_not`` in words.
    """
    full, vary = res.branches, res.request.vary
    if curve is None or not getattr(curve, "branches", None):
        return None, "no multiple-scales curve on the page to compare with (yet)"
    if getattr(curve, "vary", vary) != vary:
        return None, "the multiple-scales curve on the page is drawn against another parameter"
    refine = res.request.method == "orbits"
    if full is None or (refine and len(full) < 2) or (not refine and not full):
        return None, "too few full-equation points to compare with the multiple-scales curve"
    comps = []
    for b in curve.branches:
        folds = [float(b.values[i]) for i, lab in enumerate(b.labels) if lab == "fold"]
        try:
            comps.append(compare_with_mst(full, b.values, b.phi_amp, b.stable, mst_folds=folds, refine=refine))
        except Exception:  # noqa: BLE001 - a comparison that fails leaves the overlay as it is
            continue
    if not comps:
        return None, "the comparison with the multiple-scales curve failed on these points"
    gaps = [c["max_rel_gap"] for c in comps if c["n_compared"]]
    worst = max(comps, key=lambda c: c["max_rel_gap"] if c["n_compared"] else -1.0)
    return {"max_rel_gap": max(gaps) if gaps else float("nan"), "worst_at": worst["worst_at"],
            "n_compared": sum(c["n_compared"] for c in comps), "full_folds": comps[0]["full_folds"],
            "mst_folds": sorted({f for c in comps for f in c["mst_folds"]}),
            "fold_gaps": [g for c in comps for g in c["fold_gaps"]], "branches": comps}, None
