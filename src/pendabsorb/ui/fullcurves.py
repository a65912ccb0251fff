"""The dashboard's full-equation views: the resonance-curve overlay and the Poincaré/spectrum card.

:class:`FullCurves` is composed by :class:`~pendabsorb.ui.app.App` and owns its own sources,
figures and widgets (the App only constructs it, places its panels and calls three hooks).

Overlay (issue 5, item 7)
    On **Compute**, the full equations are solved over the same parameter and range as the
    multiple-scales (MST) curve currently shown: periodic orbits by shooting and pseudo-arclength
    continuation with Floquet stability, every branch switched onto at its branch points
    (:func:`pendabsorb.dynamics.orbits.resonance_orbits`, default; each point carries its branch number), or a
    settled up/down sweep (:func:`pendabsorb.dynamics.sweeps.sweep`, one value at a time so each point
    streams).  The work runs in the component's own worker thread; every accepted point is queued
    and streamed (``ColumnDataSource.stream``) onto the resonance figure on the document's next
    tick (``doc.add_next_tick_callback``, the one Document method safe from another thread).
    Stable points are filled markers, unstable (or unsettled) ones open; fold / PD / NS labels
    follow when the branch is done.  **Cancel** sets a :class:`threading.Event` that the point
    callback checks (the continuation stops at the next point and keeps the branch so far).  A
    control change that changes the curve's parameters cancels the run and clears the overlay;
    a generation counter drops whatever a superseded run still delivers.  The operator's caps
    (:mod:`pendabsorb.service.limits`: continuation steps, sweep values, compute budget) are enforced
    with a message in the page.  When the run ends, :func:`pendabsorb.dynamics.orbits.compare_with_mst`
    measures the gap to the MST branches (one line under the plot).

Poincaré / spectrum
    Whenever the trajectory is recomputed (and when the section's controls change): the
    stroboscopic section ``x(kT)`` (``T`` the forcing period) of the trajectory from the run's
    initial state (:func:`pendabsorb.dynamics.sweeps.poincare`, ``periods`` and ``skip`` controls), and the
    Hann-windowed amplitude spectrum of the run's φ(t) and u(t) (:func:`pendabsorb.dynamics.sweeps.spectrum`)
    with the forcing and linear natural frequencies marked.  The section is classified in words
    (periodic with period qT, transient still decaying, or quasi-periodic).

Without a Bokeh server (``sync=True``, tests) everything runs inline, in order.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial

import numpy as np
import panel as pn
import param
from bokeh.document import Document
from bokeh.models import ColumnDataSource, LabelSet, LegendItem, Range1d, Span
from panel.io.state import set_curdoc

from ..dynamics.orbits import compare_with_mst, resonance_orbits
from ..dynamics.sweeps import SweepOptions, poincare, spectrum, strobe_period, sweep
from ..errors import ParameterError
from ..service import limits
from . import widgets as undebounced
from .ticks import Once
from .views import _fig, lean

__all__ = ["FullCurves", "FullOptions", "Target", "classify_section", "ABBREV"]

PHI_COLOR = "#1f77b4"  # the page's colour of the phi amplitude on the resonance figure
U_COLOR = "#ff7f0e"    # ... and of the u amplitude
ABBREV = {"fold": "fold", "BP": "BP", "period-doubling": "PD", "neimark-sacker": "NS"}
METHODS = {"periodic orbits + Floquet stability": "orbits", "settled up/down sweep": "sweep"}
_POINT_KEYS = ("x", "phi", "u", "fill", "stable", "branch")
# default ``points`` per method, each measured to finish well inside the default compute budget
# (30 s) on a 2-core machine shared with other sessions: 24 values per direction took 3-10 s per
# preset (load ~3.5), 120 per direction had hit the budget at 208 of 240
DEFAULT_POINTS = {"orbits": 120, "sweep": 24}
FLUSH_EVERY_S = 0.2  # shortest interval between two streamed batches of points (s)
SYMBOL = {"Omega1": "Ω₁", "Omega": "Ω", "F": "F*", "a": "a", "b": "b"}


class _Cancelled(Exception):
    """Unwinds a run from inside a point callback (cancel or superseded)."""


@dataclass(frozen=True)
class Target:
    """What a full-equation curve is computed for: the MST curve's problem on the page.

    Attributes
    ----------
    params : Parameters
    model : str
    vary : str
        The abscissa (``Omega1``, ``Omega``, ``F``, ``a``, ``b``).
    start, stop : float
        Its range (same units as ``vary``).
    """

    params: object
    model: str
    vary: str
    start: float
    stop: float


class FullOptions(param.Parameterized):
    """Controls of the overlay and of the Poincaré section (per session)."""

    method = param.Selector(default="periodic orbits + Floquet stability", objects=list(METHODS),
                            label="full equations: method", doc=(
                                "periodic orbits: shooting + continuation, stability from the Floquet "
                                "multipliers (unstable branches too); sweep: settle the motion at each value "
                                "going up then down (only attractors: jumps and hysteresis)"))
    # one range for the box, its label and the page address (ui/state.py FULL_NUMBERS["full_points"])
    points = param.Integer(default=DEFAULT_POINTS["orbits"], bounds=(10, 400), label="points (10 to 400)",
                           doc=("target number of orbits along the branch (continuation; folds add more), or "
                                "values per sweep direction"))
    periods = param.Integer(default=500, bounds=(1, None), softbounds=(10, 2000), label="section periods", doc=(
        "number of stroboscopic points x(kT) (T: forcing period)"))
    skip = param.Integer(default=0, bounds=(0, None), softbounds=(0, 2000), label="skip periods", doc=(
        "periods left out first (the transient)"))


def _geometric_decay(e: np.ndarray) -> float | None:
    """Rate ``s`` (per period, < 0) at which a sequence is still shrinking at its end, else None.

    Compares the root-mean-square size of ``e`` over the record's last quarter with the quarter
    before, and that one with the first half (rms, not the values: beats between two decaying
    modes make ``e`` itself swing by a factor of ten).  A decay towards a repeating state keeps
    shrinking; an approach to a closed curve (a torus) or a chaotic set levels off (ratio ~ 1).
    """
    e = np.asarray(e, float)
    if len(e) < 24 or not np.all(np.isfinite(e)):
        return None
    q = len(e) // 4
    rms = lambda v: float(np.sqrt(np.mean(v**2)))
    r_half, r_a, r_b = rms(e[:len(e) - 2 * q]), rms(e[-2 * q:-q]), rms(e[-q:])
    if r_b <= 0 or r_a <= 0 or not (r_b < 0.8 * r_a and r_a < r_half):
        return None
    return math.log(r_b / r_a) / q


def _spectral_concentration(Y: np.ndarray) -> float:
    """Share of the section sequence's power (about its mean) in its strongest tenth of frequencies.

    A quasi-periodic section is a smooth function of ``k ρ`` (ρ irrational): its power sits in
    a few lines (ρ and its harmonics), share near 1; a chaotic or random sequence spreads it (a
    white sequence puts about a third in its strongest tenth).
    """
    Z = Y - Y.mean(axis=0)
    w = np.hanning(len(Z))[:, None]
    P = np.abs(np.fft.rfft(Z * w, axis=0)) ** 2
    total = P.sum()
    if total <= 0:
        return 1.0
    nb = max(3, int(math.ceil(0.1 * len(P))))
    top = np.sort(P, axis=0)[::-1][:nb].sum()
    return float(top / total)


def classify_section(X: np.ndarray, scale: np.ndarray, periodic_forcing: bool = True, tol: float = 1e-4,
                     max_period: int = 8) -> str:
    """Plain-language kind of a stroboscopic section.

    In order: periodic with period qT (the last half of the points repeats every q points, q =
    1 … ``max_period``); still settling onto such a response (the return distance
    ``|x_{k+q} − x_k|`` shrinks geometrically to the record's end); quasi-periodic (the points
    lie on a smooth closed curve: their sequence is a sum of a few frequencies,
    :func:`_spectral_concentration` ≥ 0.9); otherwise irregular (chaotic, or a transient too
    slow to tell).

    Parameters
    ----------
    X : ndarray (n, 4)
        Section points ``x(kT)`` in order.
    scale : ndarray (4,)
        Size of each coordinate (amplitude over a period), > 0.
    periodic_forcing : bool
        False when the strobe period is not a period of the forcing (incommensurate Ω/Ω₁).
    tol : float
        Relative repetition tolerance of ``x_{k+q} = x_k``.
    max_period : int
        Largest period multiple q looked for.

    Returns
    -------
    str
        ``"periodic: … (period T)"``, ``"periodic with period qT: …"``, ``"transient still settling
        …"``, ``"quasi-periodic: …"`` or ``"irregular …"``.
    """
    X = np.asarray(X, float)
    n = len(X)
    if n < 8:
        return "too few section points to tell periodic from quasi-periodic motion (raise 'section periods')"
    Y = X / np.asarray(scale, float)
    tail = Y[n // 2:]
    for q in range(1, max_period + 1):
        if len(tail) < 2 * q:  # each of the q points seen at least twice
            break
        d = np.max(np.abs(tail[q:] - tail[:-q]))
        if d < tol:
            # a shorter period q' | q whose points differ by little more than the tolerance: a
            # response just settled, not a subharmonic (its q points would be far apart)
            q = min(m for m in range(1, q + 1) if q % m == 0 and np.max(np.abs(tail[m:] - tail[:-m])) < 20 * tol)
            if not periodic_forcing:
                return ("the section repeats although Ω/Ω₁ is irrational: the pivot forcing has no effect "
                        "at this resolution")
            return "periodic: the section is one point (period T)" if q == 1 else (
                f"periodic with period {q}T: the section repeats every {q} points (subharmonic response)")
    why = "" if periodic_forcing else " (Ω/Ω₁ is irrational: the forcing itself is quasi-periodic)"
    # settling onto a period-q response: the q-step return distance shrinks geometrically (light
    # damping: by ~exp(-c qT/2) per q periods, slow); the smallest such q
    for q in range(1, max_period + 1):
        if n - q < 12:
            break
        e = np.max(np.abs(Y[q:] - Y[:-q]), axis=1)
        s = _geometric_decay(e)
        if s is None:
            continue
        last = float(np.max(e[-max(q, 8):]))
        more = max(0.0, math.log(tol / last) / s) if last > tol else 0.0
        target = "one point (period T)" if q == 1 else f"a period-{q}T response ({q} points)"
        return (f"transient still settling: the section approaches {target}, the distance shrinking by "
                f"{100 * (1 - math.exp(s)):.2g} % per period; about {more:.0f} more periods to settle at this "
                "rate (raise 'skip periods' to see where it settles)" + why)
    if len(tail) < 64:
        return ("not periodic; too few section points to tell a closed curve (quasi-periodic) from scattered "
                "points (chaotic) (raise 'section periods')" + why)
    if _spectral_concentration(tail) >= 0.9:
        # a spiral tightening too slowly to show over the record has a few frequencies too: say so
        # when the return distances still shrink a little
        q4 = n // 4
        shrink = min(float(np.sqrt(np.mean(e[-q4:] ** 2)) / max(np.sqrt(np.mean(e[-2 * q4:-q4] ** 2)), 1e-300))
                     for e in (np.max(np.abs(Y[q:] - Y[:-q]), axis=1) for q in range(1, max_period + 1)))
        if shrink < 0.95:
            return ("quasi-periodic, or a transient settling too slowly to tell over these periods: the section "
                    f"points lie on a closed curve that still shrinks ({100 * (1 - shrink):.0f} % over the last "
                    f"{q4} periods; raise 'skip periods' to tell)" + why)
        return ("quasi-periodic: the section points fill a closed curve without repeating (two "
                "incommensurate frequencies)" + why)
    return ("irregular: the section points neither repeat nor lie on a closed curve (chaotic motion, "
            "or a transient too slow to tell; raise 'skip periods')" + why)


def _empty_points() -> dict:
    return {"x": np.zeros(0), "phi": np.zeros(0), "u": np.zeros(0), "fill": np.zeros(0), "stable": np.zeros(0),
            "branch": np.zeros(0)}


def _not_forced(tgt: Target) -> str:
    """Why the full-equation curve has nothing to follow over ``tgt`` (no periodic forcing), or ''."""
    p = tgt.params
    val = lambda k: tgt.start if tgt.vary == k else getattr(p, k)  # at the start of the range
    torque = val("F") > 0 and val("Omega1") > 0
    pivot = (val("a") > 0 or val("b") > 0) and val("Omega") > 0
    if torque or pivot:
        return ""
    sym = SYMBOL.get(tgt.vary, tgt.vary)
    return (f"nothing drives this motion periodically at {sym} = {tgt.start:.4g} (no torque F* at Ω₁ > 0 and no "
            "pivot motion a, b at Ω > 0): the full-equation curve follows forced periodic responses, and "
            "there are none here. Choose a forced preset, or give the torque or the pivot an amplitude.")


class _SweepAsBranch:
    """A sweep direction in the shape :func:`compare_with_mst` reads (lam, amplitudes, stable)."""

    def __init__(self, lam, phi_amp, u_amp, stable, folds=()):
        self.lam, self.phi_amp, self.u_amp = np.asarray(lam), np.asarray(phi_amp), np.asarray(u_amp)
        self.stable = np.asarray(stable, bool)
        self._folds = list(folds)

    def indices(self, label):
        return list(self._folds) if label == "fold" else []


def _jump(lam, amp) -> int | None:
    """Index of a sweep's jump (largest amplitude step, if it stands out), else None."""
    a = np.asarray(amp, float)
    if len(a) < 4 or not np.all(np.isfinite(a)):
        return None
    d = np.abs(np.diff(a))
    j = int(np.argmax(d))
    if d[j] > 5 * np.median(d) and d[j] > 0.1 * np.max(np.abs(a)):
        return j
    return None


class FullCurves:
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
        Outcome of the last finished run: ``status, message, n_points, seconds, result, comparison``.
    """

    def __init__(self, fig_curve, target, mst_curve=lambda: None, *, doc=None, sync: bool = True):
        self.fig_curve, self._target, self._mst_curve = fig_curve, target, mst_curve
        self._doc, self.sync = doc, bool(sync)
        self.opts = FullOptions()
        self.counts = {"runs": 0, "points_streamed": 0, "stale_dropped": 0, "cancelled": 0, "capped": 0,
                       "sections": 0, "spectra": 0}
        self.last: dict | None = None
        self.point_log: list = []  # (generation, lam, phi_amp, u_amp, stable) as computed, for tests
        self._gen = 0  # overlay generation: bumped by a new run, a cancel-and-clear, a target change
        self._sec_gen = 0
        self._run_target: Target | None = None
        self._cancel = threading.Event()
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
        self._section_args = None
        self._executor = None if self.sync else ThreadPoolExecutor(max_workers=2,
                                                                   thread_name_prefix="pendabsorb-full")
        self._build_overlay()
        self._build_section()
        self.opts.param.watch(self._on_method, ["method", "points"])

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

    def _build_section(self):
        self.section = ColumnDataSource({k: np.zeros(0) for k in ("k", "phi", "dphi", "v", "dv")},
                                        name="poincare")
        self.spec = ColumnDataSource({k: np.zeros(0) for k in ("omega", "phi", "u")}, name="spectrum")
        self.opts.param.watch(lambda e: self._recompute_section(), ["periods", "skip"])
        # collapsed and empty until opened: its figures are built then, so a page load has three
        # figures fewer to build, send and lay out, and no run integrates a section nobody looks at
        self.section_panel = pn.Card(title="Poincaré section and spectrum (full equations)", collapsed=True,
                                     sizing_mode="stretch_width", header_background="#eef3f8",
                                     css_classes=["poincare-card"])
        self.section_panel.param.watch(self._on_section_card, ["collapsed"])

    def _on_section_card(self, event):
        if event.new:
            return
        if not self.section_panel.objects:
            self.section_panel.objects = self._build_section_body()
        self._recompute_section()

    def _build_section_body(self) -> list:
        self.fig_sec_phi = _fig("Poincaré section of the pendulum: (φ, φ′) at t = kT", "φ (rad)", "φ′ (rad/s)",
                                height=280)
        self.fig_sec_phi.scatter("phi", "dphi", source=self.section, size=4, color=PHI_COLOR, alpha=0.7)
        self.fig_sec_u = _fig("Poincaré section of the absorber: (u − u_s, u′) at t = kT", "u − u_s (m)",
                              "u′ (m/s)", height=280)
        self.fig_sec_u.scatter("v", "dv", source=self.section, size=4, color=U_COLOR, alpha=0.7)
        self.fig_spec = _fig("Amplitude spectrum of the run (Hann window)", "ω (rad/s)",
                             "amplitude (rad for φ, m for u)", y_axis_type="log", x_range=Range1d(0, 10),
                             height=280)
        r1 = self.fig_spec.line("omega", "phi", source=self.spec, color=PHI_COLOR, line_width=1.3)
        r2 = self.fig_spec.line("omega", "u", source=self.spec, color=U_COLOR, line_width=1.3)
        from bokeh.models import Legend

        self.fig_spec.add_layout(Legend(items=[("φ", [r1]), ("u", [r2])], location="top_right",
                                        label_text_font_size="11px", background_fill_alpha=0.6))
        span = lambda color, dash: Span(location=0.0, dimension="height", line_color=color, line_dash=dash,
                                        line_width=1.5, visible=False)
        self.marks = {"Omega1": span("#d62728", "dashed"), "Omega": span("#9467bd", "dashed"),
                      "omega1": span("#2ca02c", "dotted"), "omega2": span("#7f7f7f", "dotted")}
        for s in self.marks.values():
            self.fig_spec.add_layout(s)
        for fig in (self.fig_sec_phi, self.fig_sec_u, self.fig_spec):
            lean(fig, like=self.fig_curve)
        o = self.opts
        self.w_periods = undebounced.IntInput.from_param(o.param.periods, css_classes=["ctl-sec-periods"], width=120)
        self.w_skip = undebounced.IntInput.from_param(o.param.skip, css_classes=["ctl-sec-skip"], width=120)
        self.section_kind = pn.pane.Markdown("", css_classes=["section-kind"], styles={"font-size": "13px"},
                                             sizing_mode="stretch_width")
        caption = pn.pane.Markdown(
            "Stroboscopic section: the state sampled once per forcing period T from the run's initial state. "
            "One point: a periodic response; a closed curve: quasi-periodic; a spiral: a decaying transient. "
            "Spectrum of the whole run: red dashed Ω₁ (torque), purple dashed Ω (pivot), green dotted ω₁ and "
            "grey dotted ω₂ (linear natural frequencies of the model).", styles={"font-size": "12px"},
            sizing_mode="stretch_width")
        bk = lambda f: pn.pane.Bokeh(f, sizing_mode="stretch_width")
        return [pn.Row(self.w_periods, self.w_skip, self.section_kind, sizing_mode="stretch_width"),
                pn.Row(bk(self.fig_sec_phi), bk(self.fig_sec_u), bk(self.fig_spec), sizing_mode="stretch_width"),
                caption]

    # ------------------------------------------------------------------------------------
    # thread plumbing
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

    def _spawn(self, fn, *args):
        if self.sync:
            fn(*args)
        else:
            self._executor.submit(fn, *args)

    def shutdown(self, *_):
        """Stop the run and the worker threads (session closed)."""
        self._closed = True
        self._cancel.set()
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)

    # ------------------------------------------------------------------------------------
    # the overlay: public actions
    # ------------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._running

    @property
    def generation(self) -> int:
        return self._gen

    def compute(self) -> None:
        """Start a full-equation curve for the MST curve's problem now on the page (Compute)."""
        tgt = page_tgt = self._target()
        if tgt is None:
            self.message.object = "No valid parameter set yet: nothing to compute."
            return
        if tgt.vary in ("F", "a", "b") and min(tgt.start, tgt.stop) <= 0 < max(tgt.start, tgt.stop):
            # an amplitude range from zero: at zero nothing drives the motion and there is no
            # periodic orbit to start from; begin a little way in (half a percent of the range)
            lo = 0.005 * max(tgt.start, tgt.stop)
            tgt = Target(tgt.params, tgt.model, tgt.vary, *((lo, tgt.stop) if tgt.start <= 0 else (tgt.start, lo)))
        why = _not_forced(tgt)
        if why:
            self._clear()
            self.message.object = f"**Not computed:** {why}"
            return
        self._cancel.set()  # a run still going is superseded
        self._gen += 1
        gen = self._gen
        self._cancel = threading.Event()
        method = METHODS[self.opts.method]
        n = int(self.opts.points)
        self._clear()
        self.point_log = []
        lim = limits.current()
        cap = lim.max_continuation_points if method == "orbits" else lim.max_sweep_points
        if n > cap:
            self.counts["capped"] += 1
            what, var = (("orbits per continuation (max_continuation_points)", "PENDABSORB_MAX_CONTINUATION_POINTS")
                         if method == "orbits" else
                         ("values per sweep direction (max_sweep_points)", "PENDABSORB_MAX_SWEEP_POINTS"))
            self.message.object = (f"**Not computed:** points = {n} is more than this server allows: at most "
                                   f"{cap:,} {what}. Lower 'points' (the operator sets the limit with {var}).")
            return
        self.counts["runs"] += 1
        self._run_target = page_tgt
        self._running = True
        self._t0 = time.monotonic()
        self._n_target = n if method == "orbits" else 2 * n
        self._method = method
        self._shown = 0
        self._last_lam = None
        self._reach = 0.0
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
                                   f"{tgt.vary} = {tgt.start:.5g} … {tgt.stop:.5g}…")
        self._spawn(self._work, gen, tgt, method, n, self._cancel, lim, page_tgt)

    def cancel(self) -> None:
        """Stop the run at its next point; the points already shown stay (Cancel)."""
        if self._running:
            self._cancel.set()

    def target_changed(self) -> None:
        """Hook: the page's controls changed; a run or overlay for other parameters is dropped."""
        if self._run_target is None:
            return
        tgt = self._target()
        if tgt == self._run_target:
            return
        self._cancel.set()
        self._gen += 1  # whatever the old run still delivers is stale
        self._run_target = None
        was_running = self._running
        self._running = False
        self._clear()
        with self._hold():
            self.b_compute.disabled = False
            self.b_cancel.disabled = True
            self.progress.active = False
            self.progress.value = 0
            self.progress_text.object = ""
            self.message.object = ("The parameters changed: the full-equation points were for the old ones"
                                   + (" (run cancelled)" if was_running else "") + ". Press Compute again.")

    def curve_changed(self) -> None:
        """Hook: a new MST curve is shown; compare it with a finished full-equation curve."""
        if self.last is None or self._running or self.last.get("target") != self._target():
            return
        if self.last.get("comparison") is not None:
            return
        gen = self._gen
        self._spawn(self._compare_job, gen, self.last)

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
    # the overlay: work (worker thread) and its application (document thread)
    # ------------------------------------------------------------------------------------
    def _emit(self, gen, cancel, deadline, cap, count, lam, phi, u, stable, branch) -> str | None:
        """One computed point (worker thread): queue it, then say whether the run must stop.

        ``count`` is the run's one-element point counter.  Returns None to go on, or why to stop:
        ``"cancelled"`` (Cancel, or superseded), ``"budget"`` (compute budget spent), ``"cap"``
        (the server's continuation cap reached).  The point is queued first: every point
        computed is shown and counted, so the summary and the progress agree.
        """
        self.point_log.append((gen, float(lam), float(phi), float(u), bool(stable)))
        with self._lock:
            self._pending.append((float(lam), float(phi), float(u), bool(stable), branch))
            # at most ~5 flushes a second: each one re-renders the resonance figure in the browser,
            # and a continuation finds tens of orbits a second (the page froze for seconds, Cancel
            # unclickable); what waits goes with the next point, or with the run's finish
            post = not self._flush_posted and (self.sync or time.monotonic() - self._last_flush >= FLUSH_EVERY_S)
            self._flush_posted = self._flush_posted or post
        if post:
            self._post(self._flush, gen)
        count[0] += 1
        if cancel.is_set() or gen != self._gen:
            return "cancelled"
        if deadline.expired:
            return "budget"
        if cap is not None and count[0] >= cap:  # folds add steps beyond the requested points
            return "cap"
        return None

    def _sym(self) -> str:
        tgt = self._run_target
        return SYMBOL.get(tgt.vary, tgt.vary) if tgt else "λ"

    def _progress_words(self, elapsed: float) -> str:
        """The progress line: orbits so far and where (continuation), or values of 2n (sweep)."""
        if getattr(self, "_method", "orbits") == "orbits":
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
        lam, phi, u, st, br = (np.array(c) for c in zip(*batch))
        new = {"x": lam.astype(float), "phi": phi.astype(float), "u": u.astype(float),
               "fill": st.astype(float), "stable": st.astype(float), "branch": br.astype(float)}
        self._shown += len(batch)
        self._last_lam = float(lam[-1])
        self.counts["points_streamed"] += len(batch)
        tgt = self._run_target
        if tgt is not None and tgt.stop != tgt.start:
            frac = np.clip(np.abs(lam - tgt.start) / abs(tgt.stop - tgt.start), 0.0, 1.0)
            self._reach = max(self._reach, float(frac.max()))
        with self._hold():
            self.points.stream(new)
            self._show_items()
            if self._method == "orbits":
                self.progress.value = int(round(1000 * self._reach))
            else:
                self.progress.value = min(self._shown, self.progress.max)
            self.progress_text.object = self._progress_words(time.monotonic() - self._t0)

    def _work(self, gen, tgt: Target, method, n, cancel, lim, page_tgt=None):
        deadline = lim.deadline()
        t0 = time.monotonic()
        # the page's problem (the comparison and the hooks match on it), computed over ``tgt``
        out = {"target": page_tgt or tgt, "method": method, "result": None, "labels": [], "comparison": None,
               "stop": None, "budget_s": lim.compute_budget_s, "cap": lim.max_continuation_points}
        try:
            if method == "orbits":
                out.update(self._work_orbits(gen, tgt, n, cancel, deadline, lim.max_continuation_points))
            else:
                out.update(self._work_sweep(gen, tgt, n, cancel, deadline))
        except _Cancelled:
            out.update(status="cancelled", message="cancelled")
        except limits.BudgetExceeded:
            out.update(status="capped", stop="budget", message="")
        except ParameterError as exc:
            out.update(status="failed", message=str(exc))
        except Exception as exc:  # shown in the page, never a silently dead worker
            out.update(status="failed", message=f"internal error: {type(exc).__name__}: {exc}")
        if out["status"] == "capped":
            self.counts["capped"] += 1
        out["seconds"] = time.monotonic() - t0
        if out["status"] in ("done", "cancelled", "capped", "partial") and gen == self._gen:
            out["comparison"] = self._comparison(out)
        self._post(self._finish, gen, out)

    def _work_orbits(self, gen, tgt, n, cancel, deadline, cap):
        """Every branch of periodic orbits over the range (branch switching at each BP), streamed
        point by point with its branch number (worker thread)."""
        emit = partial(self._emit, gen, cancel, deadline, cap, [0])
        stop = []
        last = []  # the last orbit streamed: (branch, lam), where a cancel or a cap left off

        def on_point(branch, lam, d):
            if cancel.is_set() or gen != self._gen:
                stop.append("cancelled")
                return False  # the continuation stops here and returns the branches so far
            last[:] = [branch, float(lam)]
            why = emit(lam, d.get("phi_amp", np.nan), d.get("u_amp", np.nan), d.get("stable", False), branch)
            if why is not None:
                stop.append(why)
                return False
            return None

        oc = resonance_orbits(tgt.params, model=tgt.model, vary=tgt.vary, start=tgt.start, stop=tgt.stop,
                              points=n, on_point=on_point)
        brs = [b for b in oc.branches if len(b)]
        # a BP lies on two branches (and is labelled on both): one label per located BP
        labels = [(float(b.lam[i]), float(b.phi_amp[i]), ABBREV.get(lab, lab))
                  for b in brs for i, lab in b.labels if lab != "BP"]
        labels += [(float(bp["lam"]), float(bp["phi_amp"]), ABBREV["BP"]) for bp in oc.branch_points]
        why = stop[0] if stop else None
        sym = SYMBOL.get(tgt.vary, tgt.vary)
        n_orb = sum(len(b) for b in brs)
        counts = (f"{n_orb} periodic orbits on {len(brs)} branch{'es' if len(brs) != 1 else ''}, "
                  f"{len(oc.branch_points)} branch point{'s' if len(oc.branch_points) != 1 else ''} (BP) "
                  f"({sum(b.n_steps for b in brs)} continuation steps, {sum(b.n_integrations for b in brs)} "
                  "integrations)")
        at = f"branch {last[0]} at {sym} = {last[1]:.4g}" if last else ""
        if why in ("budget", "cap"):
            status, words = "capped", ""
        elif why == "cancelled" or oc.status == "cancelled":
            status, words = "cancelled", f"cancelled on {at}" if at else "cancelled"
        elif not brs:
            status, words = "failed", (f"no periodic orbit found at the start of the range, {sym} = {tgt.start:.4g} "
                                       "(the shooting did not converge there)")
        elif oc.status == "ok":
            ends = [float(b.lam[-1]) for b in brs if b.success and min(abs(b.lam[-1] - tgt.start),
                                                                        abs(b.lam[-1] - tgt.stop))
                    <= 1e-9 * max(1.0, abs(tgt.stop))]
            words = f"reached the end of the range at {sym} = {ends[0]:.4g}" if ends else "covered the range"
            if len(brs) > 1:
                words += "; the other branches were switched onto at the branch points and followed to their ends"
            status = "done"
        else:
            # where a branch stopped and why, in the page's symbols (the API's messages use names)
            words = oc.message.split("; ", 1)[-1].replace(f"{tgt.vary} = ", f"{sym} = ")
            status = "partial"
        return {"result": brs[0] if len(brs) == 1 else (brs or None), "labels": labels, "status": status,
                "stop": why, "message": f"{counts}; {words}" if words else counts, "curve": oc}

    def _work_sweep(self, gen, tgt, n, cancel, deadline):
        emit = partial(self._emit, gen, cancel, deadline, None, [0])
        values = np.linspace(tgt.start, tgt.stop, n)
        opts = SweepOptions()
        x = None
        parts = []
        why = None
        for b, order in enumerate((values, values[::-1])):
            lam_l, phi_l, u_l, st_l, rp_l = [], [], [], [], []
            parts.append((lam_l, phi_l, u_l, st_l, rp_l))
            for lam in order:
                if cancel.is_set() or gen != self._gen:
                    why = "cancelled"
                    break
                # one value per call, the state carried on by hand, so every point can stream
                res = sweep(tgt.params, model=tgt.model, vary=tgt.vary, values=[float(lam)], direction="up",
                            y0=x, options=opts)
                p = res.up
                x = None if not np.all(np.isfinite(p.states[0])) else p.states[0]
                lam_l.append(float(lam))
                phi_l.append(float(p.phi_amp[0]))
                u_l.append(float(p.u_amp[0]))
                st_l.append(bool(p.settled[0]))
                rp_l.append(int(p.response_periods[0]))
                why = emit(lam, p.phi_amp[0], p.u_amp[0], p.settled[0], b)
                if why is not None:
                    break
            if why is not None:
                break
        status = {"cancelled": "cancelled", "budget": "capped"}.get(why, "done")
        # a jump (and the fold it stands for) only from both passes complete over the same values:
        # a pass cut short ends anywhere, and its last step is no jump
        complete = status == "done" and len(parts) == 2 and all(len(q[0]) == n for q in parts)
        branches, labels = [], []
        for b, (lam_l, phi_l, u_l, st_l, rp_l) in enumerate(parts):
            if not lam_l:
                continue
            j = _jump(lam_l, phi_l)
            if j is None:
                branches.append(_SweepAsBranch(lam_l, phi_l, u_l, st_l))
            else:
                # two pieces, so the comparison never interpolates across the step; a jump (the
                # last point before it) stands for the fold the sweep fell off
                folds = [j] if complete else []
                branches.append(_SweepAsBranch(lam_l[:j + 1], phi_l[:j + 1], u_l[:j + 1], st_l[:j + 1], folds))
                branches.append(_SweepAsBranch(lam_l[j + 1:], phi_l[j + 1:], u_l[j + 1:], st_l[j + 1:]))
                if complete:
                    labels.append((float(lam_l[j]), float(phi_l[j]), "jump ↑" if b == 0 else "jump ↓"))
            rp = np.asarray(rp_l)
            for i in np.flatnonzero((rp[1:] == 2) & (rp[:-1] == 1)):
                labels.append((float(lam_l[i + 1]), float(phi_l[i + 1]), "PD"))
        n_done = sum(len(q[0]) for q in parts)
        n_set = sum(int(np.sum(q[3])) for q in parts)
        message = f"{n_done} of {2 * n} sweep values (up, then down), {n_set} settled"
        if status == "cancelled":
            message += "; cancelled, so no jump is marked (that needs both passes complete)"
        return {"result": branches, "labels": labels, "status": status, "stop": why, "message": message}

    def _comparison(self, out) -> dict | None:
        """``compare_with_mst`` against each branch of the MST curve on the page (worker thread)."""
        curve = self._mst_curve()
        tgt = out["target"]
        full = out["result"]
        if curve is None or not getattr(curve, "branches", None):
            out["why_not"] = "no multiple-scales curve on the page to compare with (yet)"
            return None
        if getattr(curve, "vary", tgt.vary) != tgt.vary:
            out["why_not"] = "the multiple-scales curve on the page is drawn against another parameter"
            return None
        refine = out["method"] == "orbits"
        if full is None or (refine and len(full) < 2) or (not refine and not full):
            out["why_not"] = "too few full-equation points to compare with the multiple-scales curve"
            return None
        comps = []
        for b in curve.branches:
            folds = [float(b.values[i]) for i, lab in enumerate(b.labels) if lab == "fold"]
            try:
                comps.append(compare_with_mst(full, b.values, b.phi_amp, b.stable, mst_folds=folds, refine=refine))
            except Exception:  # a comparison that fails leaves the overlay as it is
                continue
        if not comps:
            out["why_not"] = "the comparison with the multiple-scales curve failed on these points"
            return None
        gaps = [c["max_rel_gap"] for c in comps if c["n_compared"]]
        worst = max(comps, key=lambda c: c["max_rel_gap"] if c["n_compared"] else -1.0)
        return {"max_rel_gap": max(gaps) if gaps else float("nan"), "worst_at": worst["worst_at"],
                "n_compared": sum(c["n_compared"] for c in comps),
                "full_folds": comps[0]["full_folds"],
                "mst_folds": sorted({f for c in comps for f in c["mst_folds"]}),
                "fold_gaps": [g for c in comps for g in c["fold_gaps"]], "branches": comps}

    def _compare_job(self, gen, last):
        comp = self._comparison(last)
        self._post(self._apply_comparison, gen, comp)

    def _apply_comparison(self, gen, comp):
        if gen != self._gen or self.last is None:
            return
        self.last["comparison"] = comp
        self.discrepancy.object = self._discrepancy_text(comp, self.last.get("why_not"))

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
        return (f"**Full equations vs multiple scales:** {gtxt}; folds: full {fmt(comp['full_folds'])}, "
                f"MST {fmt(comp['mst_folds'])}" + (f" (MST − full: {', '.join(f'{g:+.3g}' for g in comp['fold_gaps'])})"
                                                   if comp["fold_gaps"] else "") + ".")

    def _finish(self, gen, out):
        if gen != self._gen:
            self.counts["stale_dropped"] += 1
            return
        self._flush(gen)  # points queued after the last flush
        self._running = False
        if out["status"] == "cancelled":
            self.counts["cancelled"] += 1
        out["n_points"] = self._shown
        self.last = out
        lab = out.get("labels") or []
        with self._hold():
            self.labels.data = {"x": np.array([x for x, _, _ in lab], float),
                                "y": np.array([y for _, y, _ in lab], float), "text": [t for _, _, t in lab]}
            self._show_items()
            self.b_compute.disabled = False
            self.b_cancel.disabled = True
            self.progress.active = False
            if out["status"] == "done":
                self.progress.value = self.progress.max
            elif self._method == "orbits" and out["status"] == "partial":
                self.progress.value = int(round(1000 * self._reach))
            word = {"done": "done", "cancelled": "cancelled", "capped": "stopped at the server's limit",
                    "partial": "done (branch ended early)", "failed": "failed"}.get(out["status"], out["status"])
            self.progress_text.object = f"{self._progress_words(out['seconds'])} — {word}"
            n = self._shown
            if out["status"] == "capped":
                if out.get("stop") == "cap":
                    why = (f"stopped after {out['cap']:,} orbits, the server's limit on continuation steps per "
                           f"request; the {n} points so far are kept")
                else:
                    why = (f"stopped after {out['budget_s']:g} s, the server's compute budget per request; the "
                           f"{n} points so far are kept (lower 'points', or ask the operator to raise the budget)")
                text = f"{out['message']}; {why}" if out.get("message") else why
            elif out["status"] == "cancelled":
                text = f"{out['message']}; the {n} points so far are kept"
            else:
                text = out["message"]
            prefix = "**Full equations:**" if out["status"] != "failed" else "**Full equations failed:**"
            self.message.object = f"{prefix} {text}."
            if out["status"] != "failed":
                self.discrepancy.object = self._discrepancy_text(out["comparison"], out.get("why_not"))

    # ------------------------------------------------------------------------------------
    # Poincaré section and spectrum
    # ------------------------------------------------------------------------------------
    def trajectory_changed(self, params, model, full: dict) -> None:
        """Hook: a run finished; ``full`` holds ``t, phi, u`` (uniform samples) of the full equations."""
        self._section_args = (params, model, full)
        self._recompute_section()

    def _recompute_section(self):
        if self._section_args is None or self.section_panel.collapsed:
            return
        self._sec_gen += 1
        params, model, full = self._section_args
        periods, skip = int(self.opts.periods), int(self.opts.skip)
        self._spawn(self._section_job, self._sec_gen, params, model, full, periods, skip)

    def _section_job(self, gen, params, model, full, periods, skip):
        try:
            out = self._section_impl(params, model, full, periods, skip)
        except Exception as exc:  # shown in the card
            out = exc
        self._post(self._apply_section, gen, params, model, out)

    @staticmethod
    def _section_impl(params, model, full, periods, skip):
        try:
            T, periodic = strobe_period(params)
        except ParameterError:  # nothing periodic drives the motion: no period to sample it at
            out = FullCurves._spectrum_only(full)
            out["kind"] = ("no section: nothing drives this motion periodically (Ω₁ = 0 and no pivot motion at "
                           "Ω > 0), so there is no forcing period to sample it at; the spectrum shows its "
                           "own frequencies")
            return out
        note = ""
        lim = limits.current()
        span = (periods + skip) * T
        if span > lim.max_t_end:  # the operator's cap on simulated time: fewer periods, said so
            periods = max(1, int(lim.max_t_end / T) - skip)
            if periods < 1 or (periods + skip) * T > lim.max_t_end:
                skip, periods = 0, max(1, int(lim.max_t_end / T))
            note = (f" (reduced to {periods} periods after {skip} skipped: this server allows t_end <= "
                    f"{lim.max_t_end:g} s)")
        # tighter than the default tolerances: the section of a periodic response must collapse to a
        # point well below the (small) absorber amplitude, not to the integration noise
        sec = poincare(params, model=model, periods=periods, skip_periods=skip, rtol=1e-10, atol=1e-13)
        X = np.column_stack([sec.phi, sec.dphi, sec.u, sec.du])
        kind = "the motion diverged" if sec.status != "success" else ""
        if not kind:
            # the coordinates' sizes over one period from the last section point (64 samples)
            per = poincare(params, model=model, periods=64, y0=X[-1], frequency=64 * 2 * math.pi / T)
            Yp = np.column_stack([per.phi, per.dphi, per.u, per.du])
            scale = np.maximum(0.5 * (Yp.max(axis=0) - Yp.min(axis=0)), [1e-12, 1e-12, 1e-12, 1e-12])
            kind = classify_section(X, scale, periodic)
        us = params.u_s(model)
        sec_data = {"k": sec.k.astype(float), "phi": sec.phi, "dphi": sec.dphi, "v": sec.u - us, "dv": sec.du}
        out = FullCurves._spectrum_only(full)
        out.update(section=sec_data, kind=kind, note=note, period=T, message=sec.message)
        return out

    @staticmethod
    def _spectrum_only(full) -> dict:
        """The card's result with the run's spectrum and an empty section."""
        t = np.asarray(full["t"], float)
        spec = None
        if len(t) >= 8 and np.all(np.isfinite(full["phi"])) and np.all(np.isfinite(full["u"])):
            dt = float(t[1] - t[0])
            sp = spectrum(full["phi"], dt, window="hann")
            su = spectrum(full["u"], dt, window="hann")
            floor = 1e-14
            spec = {"omega": sp.omega, "phi": np.maximum(sp.amplitude, floor * max(sp.amplitude.max(), floor)),
                    "u": np.maximum(su.amplitude, floor * max(su.amplitude.max(), floor))}
        return {"section": {k: np.zeros(0) for k in ("k", "phi", "dphi", "v", "dv")}, "kind": "", "note": "",
                "period": None, "spectrum": spec, "message": ""}

    def _apply_section(self, gen, params, model, out):
        if gen != self._sec_gen:
            return
        if isinstance(out, Exception):
            self.section_kind.object = f"**Section not available:** {out}"
            return
        w1, w2 = params.omega_linear(model)
        with self._hold():
            self.section.data = out["section"]
            self.counts["sections"] += 1
            if out["spectrum"] is not None:
                self.spec.data = out["spectrum"]
                self.counts["spectra"] += 1
            locs = {"Omega1": params.Omega1 if params.F > 0 else 0.0,
                    "Omega": params.Omega if (params.a > 0 or params.b > 0) else 0.0, "omega1": w1, "omega2": w2}
            for k, s in self.marks.items():
                s.location = float(locs[k])
                s.visible = bool(locs[k] > 0)
            top = 2.5 * max(locs.values())
            if top > 0 and out["spectrum"] is not None:
                self.fig_spec.x_range.end = min(top, float(out["spectrum"]["omega"][-1]))
            if out["period"] is None:
                self.section_kind.object = f"**Section:** {out['kind']}."
            else:
                self.section_kind.object = (f"**Section ({len(out['section']['k'])} points, T = {out['period']:.5g} "
                                            f"s):** {out['kind']}{out['note']}")
