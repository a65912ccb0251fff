"""The dashboard's full-equation views: the resonance-curve overlay and the Poincaré/spectrum card.

:class:`FullCurves` is composed by :class:`~pendabsorb.ui.app.App`, which constructs it, places
its two panels (``overlay_panel``, ``section_panel``) and calls its hooks (``target_changed``,
``curve_changed``, ``trajectory_changed``, ``shutdown``).  It only builds widgets and figures,
asks :mod:`pendabsorb.service.fullcurves` for the work, and updates its ColumnDataSources in
place under ``hold()`` (docs/user-guide.md, the dashboard; docs/architecture.md).

Overlay
    **Compute** builds a :class:`~pendabsorb.service.fullcurves.FullCurveRequest` for the MST curve's
    problem on the page and starts its job on the session's
    :class:`~pendabsorb.service.fullcurves.Runner`.  Every point the job finishes is queued and
    streamed (``ColumnDataSource.stream``, at most ~5 batches a second) on the document's next tick
    (``doc.add_next_tick_callback``, the one Document method safe from another thread).  Stable
    points are filled markers, unstable (or unsettled) ones open; fold / BP / PD / NS and jump
    labels follow when the job ends.  **Cancel** stops the job at its next point (the points so far
    stay); a control change that changes the curve's problem cancels it and clears the overlay, and
    a generation counter drops whatever a superseded job still delivers.

Poincaré / spectrum
    Whenever the trajectory is recomputed (and when the section's controls change) while the card
    is open: :func:`~pendabsorb.service.fullcurves.section` of the run, its verdict in words, and
    the run's spectrum with the forcing and linear natural frequencies marked.

Without a Bokeh server (``sync=True``, tests) everything runs inline, in order.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import replace
from functools import partial

import numpy as np
import panel as pn
import param
from bokeh.document import Document
from bokeh.models import ColumnDataSource, LabelSet, LegendItem
from panel.io.state import set_curdoc
from panel.viewable import Viewer

from ..errors import ParameterError
from ..service import fullcurves as service
from ..service.fullcurves import ABBREV, DEFAULT_POINTS, POINTS, SYMBOL
from . import widgets as undebounced
from .state import FULL_METHODS
from .ticks import Once
from .views.figures import lean
from .views.poincare import PoincareCard

__all__ = ["FullCurves", "FullOptions", "Target", "ABBREV", "SYMBOL"]

PHI_COLOR = "#1f77b4"  # the page's colour of the phi amplitude on the resonance figure
U_COLOR = "#ff7f0e"    # ... and of the u amplitude
METHODS = {label: code for code, label in FULL_METHODS.items()}  # the method box's words -> the service's
FLUSH_EVERY_S = 0.2  # shortest interval between two streamed batches of points (s)


# the MST curve's problem on the page, as App builds it: ``Target(params, model, vary, start, stop)``
# (validated; method and points are the card's, set on Compute)
Target = service.FullCurveRequest


class FullOptions(param.Parameterized):
    """Controls of the overlay and of the Poincaré section (per session)."""

    method = param.Selector(default=FULL_METHODS["orbits"], objects=list(METHODS),
                            label="full equations: method", doc=(
                                "periodic orbits: shooting + continuation, stability from the Floquet "
                                "multipliers (unstable branches too); sweep: settle the motion at each value "
                                "going up then down (only attractors: jumps and hysteresis)"))
    # one range for the box, its label, the request and the page address (ui/state.py FULL_NUMBERS)
    points = param.Integer(default=DEFAULT_POINTS["orbits"], bounds=POINTS,
                           label=f"points ({POINTS[0]} to {POINTS[1]})",
                           doc=("target number of orbits along the branch (continuation; folds add more), or "
                                "values per sweep direction"))
    periods = param.Integer(default=500, bounds=(1, None), softbounds=(10, 2000), label="section periods", doc=(
        "number of stroboscopic points x(kT) (T: forcing period)"))
    skip = param.Integer(default=0, bounds=(0, None), softbounds=(0, 2000), label="skip periods", doc=(
        "periods left out first (the transient)"))


def _empty_points() -> dict:
    return {k: np.zeros(0) for k in ("x", "phi", "u", "fill", "stable", "branch")}


class FullCurves(Viewer):
    """Full-equation overlay on the resonance figure, and the Poincaré/spectrum card.

    Parameters
    ----------
    fig_curve : bokeh.plotting.figure
        The resonance figure (renderers are added to it once, here).
    target : callable
        ``target() -> Target or None``: the MST curve's problem now on the page.
    mst_curve : callable
        ``mst_curve() -> ResonanceCurve or None``: the MST curve now shown (for the comparison).
    doc : bokeh.document.Document, optional
        The session's document (needed unless ``sync``).
    sync : bool
        Run inline (tests without a server).

    Attributes
    ----------
    points : ColumnDataSource
        Streamed points: ``x`` (the varied parameter), ``phi``, ``u`` (half peak-to-peak, rad and
        m), ``fill`` (1 stable, 0 unstable), ``stable``, ``branch``.
    labels : ColumnDataSource
        Bifurcation labels ``x, y, text``.
    section, spec : ColumnDataSource
        Poincaré points ``phi, dphi, v, dv`` (v = u - u_s) and the spectrum ``omega, phi, u``.
    counts : dict
        ``runs, points_streamed, stale_dropped, cancelled, capped, sections, spectra``.
    last : dict or None
        Outcome of the last finished run: ``status, message, n_points, seconds, result, comparison,
        target`` (the page's problem).
    """

    def __init__(self, fig_curve, target, mst_curve=lambda: None, *, doc=None, sync: bool = True):
        super().__init__()
        self.fig_curve, self._target, self._mst_curve = fig_curve, target, mst_curve
        self._doc, self.sync = doc, bool(sync)
        self.opts = FullOptions()
        self.runner = service.Runner(sync=self.sync)
        self.counts = {"runs": 0, "points_streamed": 0, "stale_dropped": 0, "cancelled": 0, "capped": 0,
                       "sections": 0, "spectra": 0}
        self.last: dict | None = None
        self.point_log: list = []  # (generation, lam, phi_amp, u_amp, stable) as computed, for tests
        self._gen = 0  # overlay generation: bumped by a new run, a cancel-and-clear, a target change
        self._job: service.FullCurveJob | None = None
        self._result = None
        self._run_target: Target | None = None
        self._lock = threading.Lock()
        self._pending: list = []
        self._flush_posted = False
        self._last_flush = 0.0
        self._t0 = 0.0
        self._n_target = 1
        self._method = "orbits"
        self._shown = 0
        self._last_lam = None
        self._reach = 0.0
        self._running = False
        self._closed = False
        self._build_overlay()
        self.card = PoincareCard(self.opts, self.runner, self._post, self._hold, like=fig_curve, counts=self.counts)
        self.section, self.spec = self.card.section, self.card.spec
        self.opts.param.watch(self._on_method, ["method", "points"])

    def __panel__(self):
        return pn.Column(self.overlay_panel, self.card, sizing_mode="stretch_width")

    def _on_method(self, *events):
        """A method switch takes that method's default ``points`` unless the student set their own
        (or the same change sets ``points`` too, as a page address does)."""
        names = {e.name for e in events}
        if "method" not in names or "points" in names:
            return
        ev = next(e for e in events if e.name == "method")
        old, new = METHODS.get(ev.old), METHODS.get(ev.new)
        if old in DEFAULT_POINTS and self.opts.points == DEFAULT_POINTS[old]:
            self.opts.points = DEFAULT_POINTS[new]

    # ------------------------------------------------------------------------------------
    # figures and widgets
    # ------------------------------------------------------------------------------------
    def _build_overlay(self):
        f = self.fig_curve
        self.points = ColumnDataSource(_empty_points(), name="full_points")
        self.labels = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "text": []}, name="full_labels")
        # one source per run, filled (stable) or open (unstable) through the fill_alpha column:
        # stream() appends to one source, no per-stability view to keep in step
        r_phi = f.scatter("x", "phi", source=self.points, marker="circle", size=7, line_color=PHI_COLOR,
                          fill_color=PHI_COLOR, fill_alpha="fill", line_width=1.5)
        r_u = f.scatter("x", "u", source=self.points, marker="square", size=7, line_color=U_COLOR,
                        fill_color=U_COLOR, fill_alpha="fill", line_width=1.5)
        r_lab = f.scatter("x", "y", source=self.labels, marker="x", size=14, color="black", line_width=2)
        f.add_layout(LabelSet(x="x", y="y", text="text", source=self.labels, x_offset=6, y_offset=6,
                              text_font_size="11px", text_font_style="bold"))
        self.renderers = [r_phi, r_u, r_lab]
        lean(f)
        for leg in f.legend:
            leg.items.extend([LegendItem(label="full eqs φ (● stable, ○ unstable)", renderers=[r_phi]),
                              LegendItem(label="full eqs u (■ stable, □ unstable)", renderers=[r_u]),
                              LegendItem(label="fold / BP / PD / NS (full eqs)", renderers=[r_lab])])
        self._items = [it for leg in f.legend for it in leg.items[-3:]]
        self._show_items()
        o = self.opts
        self.w_method = undebounced.Select.from_param(o.param.method, css_classes=["ctl-full-method"], width=260)
        self.w_points = undebounced.IntInput.from_param(o.param.points, css_classes=["ctl-full-points"], width=90)
        self.b_compute = pn.widgets.Button(label="Compute full equations", color="primary",
                                           css_classes=["full-compute"], width=190)
        self.b_cancel = pn.widgets.Button(label="Cancel", color="warning", disabled=True,
                                          css_classes=["full-cancel"], width=80)
        self.b_compute.on_click(lambda e: self.compute())
        self.b_cancel.on_click(lambda e: self.cancel())
        self.progress = pn.indicators.Progress(value=0, max=1, width=200, bar_color="primary", active=False,
                                               css_classes=["full-progress"], margin=(12, 10))
        self.progress_text = pn.pane.HTML("", css_classes=["full-progress-text"], margin=(8, 5),
                                          styles={"font-size": "12px"})
        self.message = pn.pane.Markdown("", css_classes=["full-msg"], styles={"font-size": "12px"},
                                        sizing_mode="stretch_width")
        self.discrepancy = pn.pane.Markdown("", css_classes=["full-discrepancy"], styles={"font-size": "12px"},
                                            sizing_mode="stretch_width")
        self.overlay_panel = pn.Column(
            pn.Row(self.w_method, self.w_points, self.b_compute, self.b_cancel, sizing_mode="stretch_width"),
            pn.Row(self.progress, self.progress_text), self.message, self.discrepancy,
            sizing_mode="stretch_width")

    # ------------------------------------------------------------------------------------
    # document plumbing
    # ------------------------------------------------------------------------------------
    def _hold(self):
        return pn.io.hold(self._doc) if isinstance(self._doc, Document) else contextlib.nullcontext()

    def _post(self, fn, *args):
        """Run ``fn(*args)`` on the document's thread (inline when ``sync``)."""
        if self.sync:
            fn(*args)
            return
        if self._closed:
            return
        try:
            self._doc.add_next_tick_callback(Once(self._in_doc, fn, *args))
        except Exception:  # the session went away meanwhile: nothing to show it on
            pass

    def _in_doc(self, fn, *args):
        ctx = set_curdoc(self._doc) if isinstance(self._doc, Document) else contextlib.nullcontext()
        with ctx:
            try:
                fn(*args)
            except Exception as exc:  # never leave the card dead
                self.message.object = f"**Full equations: internal error** {type(exc).__name__}: {exc}"

    def shutdown(self, *_):
        """Stop the run and the worker threads (session closed)."""
        self._closed = True
        if self._job is not None:
            self._job.cancel(discard=True)
        self.runner.shutdown()

    # ------------------------------------------------------------------------------------
    # the overlay: public actions
    # ------------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._running

    @property
    def generation(self) -> int:
        return self._gen

    def _supersede(self) -> int:
        """Cancel a run still going (its deliveries become stale) and clear the overlay."""
        if self._job is not None:
            self._job.cancel(discard=True)
        self._gen += 1
        self._clear()
        self.point_log = []
        return self._gen

    def compute(self) -> None:
        """Start a full-equation curve for the MST curve's problem now on the page (Compute)."""
        tgt = self._target()
        if tgt is None:
            self.message.object = "No valid parameter set yet: nothing to compute."
            return
        method, n = METHODS[self.opts.method], int(self.opts.points)
        gen = self._supersede()
        try:
            req = replace(tgt, method=method, points=n)
            job = service.FullCurveJob(req, on_point=partial(self._on_point, gen), mst_curve=self._mst_curve)
        except service.NotComputed as exc:
            self.counts["capped"] += isinstance(exc, service.OverCap)
            self._idle(f"**Not computed:** {exc.words}")
            return
        except ParameterError as exc:
            self._idle(f"**Full equations failed:** {exc}.")
            return
        self.counts["runs"] += 1
        self._job, self._run_target, self._running = job, tgt, True
        self._t0 = time.monotonic()
        self._n_target = n if method == "orbits" else 2 * n
        self._method, self._shown, self._last_lam, self._reach = method, 0, None, 0.0
        start, stop = req.computed_range()
        with self._hold():
            self.b_compute.disabled = True
            self.b_cancel.disabled = False
            # a continuation's point count is not known in advance (folds add orbits): its bar
            # shows how far along the range it got; a sweep's shows values done of 2n
            self.progress.max = 1000 if method == "orbits" else self._n_target
            self.progress.value = 0
            self.progress.active = True
            self.progress_text.object = self._progress_words(0.0)
            self.message.object = (f"Computing the full equations ({self.opts.method}) over "
                                   f"{tgt.vary} = {start:.5g} … {stop:.5g}…")
        self.runner.start(job, on_done=lambda j: self._post(self._finish, gen, j.result))

    def cancel(self) -> None:
        """Stop the run at its next point; the points already shown stay (Cancel)."""
        if self._running and self._job is not None:
            self._job.cancel()

    def target_changed(self) -> None:
        """Hook: the page's controls changed; a run or overlay for other parameters is dropped."""
        if self._run_target is None or self._target() == self._run_target:
            return
        self._supersede()
        self._run_target = None
        with self._hold():
            self.progress.value = 0
            self.progress_text.object = ""
            self._idle("The parameters changed: the full-equation points were for the old ones"
                       + (" (run cancelled)" if self._running else "") + ". Press Compute again.")

    def _idle(self, message: str) -> None:
        """No run going (a superseded one is dropped): Compute enabled, ``message`` shown."""
        self._running = False
        with self._hold():
            self.b_compute.disabled = False
            self.b_cancel.disabled = True
            self.progress.active = False
            self.message.object = message

    def curve_changed(self) -> None:
        """Hook: a new MST curve is shown; compare it with a finished full-equation curve."""
        if self.last is None or self._running or self.last.get("target") != self._target():
            return
        if self.last.get("comparison") is not None:
            return
        gen = self._gen
        self.runner.compare(self._result, self._mst_curve, lambda out: self._post(self._apply_comparison, gen, *out))

    def _show_items(self):
        """Legend entries of the overlay only for what it draws (points, labels)."""
        has = [len(self.points.data["x"]) > 0, len(self.points.data["x"]) > 0, len(self.labels.data["x"]) > 0]
        for k, item in enumerate(self._items):
            if item.visible != has[k % 3]:
                item.visible = has[k % 3]

    def _clear(self):
        with self._lock:
            self._pending = []
        with self._hold():
            self.points.data = _empty_points()
            self.labels.data = {"x": np.zeros(0), "y": np.zeros(0), "text": []}
            self._show_items()
            self.discrepancy.object = ""
        self.last = None

    # ------------------------------------------------------------------------------------
    # the overlay: points from the job (worker thread), shown on the document's thread
    # ------------------------------------------------------------------------------------
    def _on_point(self, gen, value, record) -> None:
        """One finished point (worker thread): queue it; post a flush when one is due."""
        self.point_log.append((gen, value, record["phi"], record["u"], record["stable"]))
        with self._lock:
            self._pending.append((value, record["phi"], record["u"], record["stable"], record["branch"]))
            # at most ~5 flushes a second: each one re-renders the resonance figure in the browser,
            # and a continuation finds tens of orbits a second (the page froze for seconds, Cancel
            # unclickable); what waits goes with the next point, or with the run's finish
            post = not self._flush_posted and (self.sync or time.monotonic() - self._last_flush >= FLUSH_EVERY_S)
            self._flush_posted = self._flush_posted or post
        if post:
            self._post(self._flush, gen)

    def _sym(self) -> str:
        tgt = self._run_target
        return SYMBOL.get(tgt.vary, tgt.vary) if tgt else "λ"

    def _progress_words(self, elapsed: float) -> str:
        """The progress line: orbits so far and where (continuation), or values of 2n (sweep)."""
        if self._method == "orbits":
            at = "" if self._last_lam is None else f", at {self._sym()} = {self._last_lam:.4g}"
            return f"{self._shown} periodic orbits{at}, {elapsed:.1f} s elapsed"
        return f"{self._shown} / {self._n_target} sweep values (up, then down), {elapsed:.1f} s elapsed"

    def _flush(self, gen):
        """Stream the queued points (document thread)."""
        with self._lock:
            batch, self._pending = self._pending, []
            self._flush_posted = False
            self._last_flush = time.monotonic()
        if gen != self._gen:
            self.counts["stale_dropped"] += len(batch)
            return
        if not batch:
            return
        lam, phi, u, st, br = (np.array(c, float) for c in zip(*batch))
        self._shown += len(batch)
        self._last_lam = float(lam[-1])
        self.counts["points_streamed"] += len(batch)
        tgt = self._run_target
        if tgt is not None and tgt.stop != tgt.start:
            frac = np.clip(np.abs(lam - tgt.start) / abs(tgt.stop - tgt.start), 0.0, 1.0)
            self._reach = max(self._reach, float(frac.max()))
        with self._hold():
            self.points.stream({"x": lam, "phi": phi, "u": u, "fill": st, "stable": st, "branch": br})
            self._show_items()
            if self._method == "orbits":
                self.progress.value = int(round(1000 * self._reach))
            else:
                self.progress.value = min(self._shown, self.progress.max)
            self.progress_text.object = self._progress_words(time.monotonic() - self._t0)

    def _apply_comparison(self, gen, comp, why_not):
        if gen != self._gen or self.last is None:
            return
        self.last.update(comparison=comp, why_not=why_not)
        self.discrepancy.object = self._discrepancy_text(comp, why_not)

    def _discrepancy_text(self, comp, why_not=None) -> str:
        if comp is None:
            return f"Full equations vs multiple scales: not compared: {why_not or 'nothing to compare yet'}."
        tgt = self._run_target or (self.last or {}).get("target")
        v = tgt.vary if tgt else "λ"
        gap = comp["max_rel_gap"]
        gtxt = (f"max relative gap of the φ amplitude on the stable branches **{100 * gap:.2f} %** "
                f"(at {v} = {comp['worst_at']:.5g}, {comp['n_compared']} points compared)"
                if math.isfinite(gap) else "no stable points to compare")
        fmt = lambda xs: ", ".join(f"{x:.5g}" for x in xs) or "none"
        gaps = comp["fold_gaps"]
        return (f"**Full equations vs multiple scales:** {gtxt}; folds: full {fmt(comp['full_folds'])}, "
                f"MST {fmt(comp['mst_folds'])}" + (f" (MST − full: {', '.join(f'{g:+.3g}' for g in gaps)})"
                                                   if gaps else "") + ".")

    def _finish(self, gen, res):
        """The job ended (document thread): labels, buttons, progress and the summary in words."""
        if gen != self._gen:
            self.counts["stale_dropped"] += 1
            return
        self._flush(gen)  # points queued after the last flush
        self._running = False
        status, n = res.status, self._shown
        self.counts["cancelled"] += status == "cancelled"
        self.counts["capped"] += status == "capped"
        self._result = res
        self.last = {"status": status, "message": res.message, "stop": res.stop, "labels": res.labels,
                     "result": res.branches, "comparison": res.comparison, "why_not": res.why_not,
                     "target": self._run_target, "method": res.request.method, "seconds": res.seconds,
                     "budget_s": res.budget_s, "cap": res.cap, "n_points": n, "curve": res.curve}
        lab = res.labels
        with self._hold():
            self.labels.data = {"x": np.array([x for x, _, _ in lab], float),
                                "y": np.array([y for _, y, _ in lab], float), "text": [t for _, _, t in lab]}
            self._show_items()
            self.b_compute.disabled = False
            self.b_cancel.disabled = True
            self.progress.active = False
            if status == "done":
                self.progress.value = self.progress.max
            elif self._method == "orbits" and status == "partial":
                self.progress.value = int(round(1000 * self._reach))
            word = {"done": "done", "cancelled": "cancelled", "capped": "stopped at the server's limit",
                    "partial": "done (branch ended early)", "failed": "failed"}.get(status, status)
            self.progress_text.object = f"{self._progress_words(res.seconds)} — {word}"
            if status == "capped":
                if res.stop == "cap":
                    why = (f"stopped after {res.cap:,} orbits, the server's limit on continuation steps per "
                           f"request; the {n} points so far are kept")
                else:
                    why = (f"stopped after {res.budget_s:g} s, the server's compute budget per request; the "
                           f"{n} points so far are kept (lower 'points', or ask the operator to raise the budget)")
                text = f"{res.message}; {why}" if res.message else why
            elif status == "cancelled":
                text = f"{res.message}; the {n} points so far are kept"
            else:
                text = res.message
            prefix = "**Full equations:**" if status != "failed" else "**Full equations failed:**"
            self.message.object = f"{prefix} {text}."
            if status != "failed":
                self.discrepancy.object = self._discrepancy_text(res.comparison, res.why_not)

    # ------------------------------------------------------------------------------------
    # the Poincaré card
    # ------------------------------------------------------------------------------------
    @property
    def section_panel(self):
        return self.card.panel

    def trajectory_changed(self, params, model, full: dict) -> None:
        """Hook: a run finished; ``full`` holds ``t, phi, u`` (uniform samples) of the full equations."""
        self.card.trajectory_changed(params, model, full)
