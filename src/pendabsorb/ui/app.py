"""The dashboard: controls (:class:`~pendabsorb.ui.state.LabState`), views, and the logic between.

:class:`App` is a :class:`panel.viewable.Viewer`; ``App().servable()`` is the whole page.  One
``App`` per browser session: it owns its :class:`~pendabsorb.service.SimulationService` (cache,
generation counter), its figures and its state, so nothing mutable is shared between sessions.

Update flow: a control changes (numeric controls commit on release, arrow key or Enter)
-> :meth:`App._recompute` maps the controls to ``Parameters`` (errors go to the red box, the last
good plots stay) -> submits a run -> the first chunk is applied at once, each further chunk on a
later event-loop tick (``doc.add_next_tick_callback``), so a newer change is processed between
chunks and supersedes the older run (its chunks are dropped by the generation check).  The page's
own first run is computed in the session's worker thread while its HTML goes out, and applied by
a coroutine that holds the document until then, so the browser pulls the page with its data
(:meth:`App._first_run_locked`).  Without a server (tests), chunks are applied synchronously.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import functools
import html
import io
import json
import logging
import math
import multiprocessing as mp
import os
import pickle
import sys
import threading
import time
import weakref
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from functools import partial
from urllib.parse import urlsplit

import numpy as np
import panel as pn
from bokeh.core.validation import silence
from bokeh.core.validation.warnings import EMPTY_LAYOUT
from bokeh.events import Tap
from bokeh.models import Div
from panel.io.state import set_curdoc

from .. import service as svc
from ..errors import ParameterError
from ..model.parameters import MODEL_NOTES, MODELS, export_dict, tidy
from ..model.presets import PRESETS
from ..model.presets import preset as make_preset
from ..serving import die_with_parent
from . import bokeh_patches
from . import widgets as undebounced
from .fullcurves import FullCurves, Target
from .state import (
    COMMON,
    FULL_METHODS,
    FULL_NUMBERS,
    NUMERIC,
    PHYSICAL,
    RUN,
    SCALED,
    LabState,
    doc,
    label,
    page_range,
    parse_url,
    short,
    url_query,
)
from .ticks import Once
from .views import PLOT_DTYPE, RUN_COLUMNS, Views

URL_KEYS = ("preset", "entry", "model", "resonance", "locked", "vary") + NUMERIC + RUN  # what the address holds
_RECOMPUTE_KEYS = NUMERIC + RUN + ("entry", "model", "resonance", "locked")
_TRACE = bool(os.environ.get("PENDABSORB_UI_TRACE"))
_log = logging.getLogger("pendabsorb.ui")
# seconds of further chunks the page may wait for after its first (App._first_chunks)
_FIRST_PAGE_BUDGET = 0.15


def _trace(msg):
    """Timestamped trace on stderr when PENDABSORB_UI_TRACE is set (bench/latency.py diagnostics).

    The stamp is wall-clock milliseconds, the clock of a browser's ``performance.timeOrigin +
    performance.now()``, so a trace lines up with events timed in the page."""
    if _TRACE:
        print(f"[pendabsorb-ui {1000 * time.time():.1f} {threading.current_thread().name}] {msg}", file=sys.stderr,
              flush=True)


MECHANISM = ("M", "m", "ell", "ell0", "k1", "k2")
_CURVES_KEPT = 6  # resonance curves remembered per session (going back and forth between values)
_N_EFFECTS = 5  # SCALED / PHYSICAL: damping, forcing and ellipse first, then the initial state
# the hidden entry form, the collapsed cards and the views below the first screen are empty
# columns until first shown: by design, not the mistake Bokeh's W-1002 warns of (once per session)
silence(EMPTY_LAYOUT, True)


bokeh_patches.install()  # one cached model-reference map per document for every PATCH-DOC message
_VARY_LABEL = {"Omega1": "Ω₁ (rad/s)", "Omega": "Ω (rad/s)", "F": "F* (N m)", "a": "a (m)", "b": "b (m)"}
_SPEEDS = {"×1": 1, "×5": 5, "×25": 25}



# One pool of helper processes per server process, shared by its sessions: the jobs are pure
# functions of a (hashable) request, so nothing mutable is shared, and a classroom of sessions
# costs a couple of interpreters instead of one spawned interpreter (~150 MB) per session.
_HELPERS = None
_HELPERS_LOCK = threading.Lock()


def _helper_count() -> int:
    try:
        n = int(os.environ.get("PENDABSORB_HELPER_PROCS", "1"))
    except ValueError:
        n = 1
    return min(max(n, 1), 8)


def _helper_call(fn, arg):
    """``fn(arg)`` in a helper process, failing only with an exception that survives pickling.

    An exception the parent cannot unpickle (one whose ``__init__`` takes other arguments than
    its message) marked the whole pool broken, and every session's job in flight failed with it;
    such an exception travels as a ``RuntimeError`` carrying its type and text instead."""
    try:
        return fn(arg)
    except Exception as exc:
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:
            raise RuntimeError(f"{type(exc).__name__}: {str(exc)[:500]}") from None
        raise


def _submit_to_helpers(fn, arg):
    """Submit ``fn(arg)`` to the shared helper pool (a fresh pool if the last one broke)."""
    global _HELPERS
    with _HELPERS_LOCK:
        for _attempt in (0, 1):
            if _HELPERS is None:
                _HELPERS = ProcessPoolExecutor(max_workers=_helper_count(), mp_context=mp.get_context("spawn"),
                                               initializer=die_with_parent, initargs=(os.getpid(),))
            try:
                return _HELPERS.submit(_helper_call, fn, arg)
            except BrokenProcessPool:  # a helper died (killed, OOM): start a fresh pool once
                _HELPERS = None
        raise RuntimeError("helper processes unavailable")


def shutdown_helpers() -> None:
    """Stop the shared helper processes (server shutdown)."""
    global _HELPERS
    with _HELPERS_LOCK:
        if _HELPERS is not None:
            _HELPERS.shutdown(wait=False, cancel_futures=True)
            _HELPERS = None


atexit.register(shutdown_helpers)

class App(pn.viewable.Viewer):
    """The pendabsorb lab (one per session).

    Parameters
    ----------
    sync : bool, optional
        Apply every chunk synchronously (default: when there is no Bokeh server session).
    doc : bokeh.document.Document, optional
        The session's document (default ``pn.state.curdoc``); later chunks are scheduled on it.
    **values
        Initial control values (names of :class:`LabState`).

    Attributes
    ----------
    state : LabState
    views : Views
    service : SimulationService
    params : Parameters or None
        The last valid parameter set (what the plots show).
    result : RunResult or None
        The last completed run.
    counts : dict
        ``recomputes``, ``chunks_applied``, ``stale_dropped``, ``errors`` (for tests and bench).
    """

    def __init__(self, sync: bool | None = None, doc=None, **values):
        super().__init__()
        self.state = LabState(**values)
        self.views = Views()
        self.service = svc.SimulationService()
        self._doc = doc if doc is not None else pn.state.curdoc
        has_session = self._doc is not None and getattr(self._doc, "session_context", None) is not None
        self._has_session = has_session
        # the page address: read once here (validated; every refused key named in url_note),
        # written whole after every change (_write_url)
        self._location = _location(self._doc) if has_session else None
        self._url_full: dict = {}  # the full-equation card's values from the address (card built late)
        self._url_problems: list[str] = []
        self._preset_values_cache: dict = {}
        if self._location is not None:
            self.apply_url(self._location.search)
        self.sync = (not has_session) if sync is None else sync
        self.params = None
        self.result = None
        self.curve = None
        self.counts = {"recomputes": 0, "chunks_applied": 0, "stale_dropped": 0, "errors": 0, "curves": 0}
        self.compute_seconds: list[float] = []
        self._guard = False
        self._executor = None
        self._closed = False
        self._futures: set = set()
        self._curve_future = None
        self._building = True  # the page is being built: no browser holds this document yet
        if not self.sync:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pendabsorb-session")
            if has_session:
                self._doc.on_session_destroyed(self._shutdown)
        # bounded: a class moves sliders for an hour, and every move adds a curve (~20 KB);
        # unbounded, 30 moves left 31 curves, ~0.5 MB per session and growing
        self._curve_cache: OrderedDict = OrderedDict()
        self._latex_cache: dict = {}  # one entry per (model, resonance set): bounded by the menus
        self._build_widgets()
        self._build_panes()
        self._full = None  # FullCurves, built with the views below the first screen (full)
        self._below_views = None
        # Panel runs a widget's handler without the document lock (its changes to Panel objects
        # go out through pn.io.unlocked); every plain Bokeh change made from these watchers must
        # be held the same way, or Bokeh's server session refuses it (_in_document)
        # the address first: it is written (one small message) before the change's work starts
        self.state.param.watch(self._in_document(lambda *e: self._write_url()), list(URL_KEYS))
        self.state.param.watch(self._in_document(self._on_change), list(_RECOMPUTE_KEYS))
        self.state.param.watch(self._in_document(self._on_preset_state), ["preset"])
        self.state.param.watch(self._in_document(lambda *e: self._update_curve()), ["vary"])
        self.player.param.watch(lambda e: self._update_frame(e.new), ["value"])
        self._layout = self._build_layout()
        if self._location is not None:
            # the browser reports its own address when the page starts (Panel's Location view);
            # the whole state is written over it once the page is drawn
            pn.state.onload(partial(_write_url_of, weakref.ref(self)))
        self._recompute()
        self._building = False
        if self._url_problems:
            self._show_url_note()

    def __panel__(self):
        return self._layout

    def _in_document(self, fn):
        """``fn`` wrapped to run with this session's document current and its changes held.

        Panel calls a watcher of a browser change outside the document lock; a plain Bokeh change
        there (an axis label, a source's data) raised "_pending_writes should be non-None" in
        Bokeh's server session and was lost.  Under ``pn.io.hold`` the changes are collected and
        sent the way Panel sends its own; inside a locked callback the hold is one batch.
        """
        @functools.wraps(fn)
        def held(*args, **kwargs):
            with set_curdoc(self._doc), pn.io.hold(self._doc):
                return fn(*args, **kwargs)

        return held

    # ------------------------------------------------------------------------------------
    # widgets and panes
    # ------------------------------------------------------------------------------------
    def _build_widgets(self):
        # numeric sliders are built on first use: the inactive entry form and the collapsed
        # "Mechanism" card stay out of the page until shown, so a session starts with about
        # half the sliders (each ~10 Bokeh models) -- a lighter page to build, send and lay out
        self.widgets = _LazyWidgets(self._make_slider)
        st = self.state
        self.w_preset = undebounced.Select(label="preset", options=list(PRESETS) + ["custom"], value=st.preset,
                                           description="named parameter set, tuned to the chosen model",
                                           css_classes=["ctl-preset"])
        self.w_preset.param.watch(self._in_document(self._on_preset_widget), ["value"])
        self.w_model = undebounced.Select.from_param(st.param.model, label="model (equation set)",
                                                     css_classes=["ctl-model"])
        self.w_resonance = undebounced.Select.from_param(st.param.resonance, label="resonance set (multiple scales)",
                                                         css_classes=["ctl-resonance"])
        self.w_entry = undebounced.RadioButtonGroup.from_param(st.param.entry, color="primary",
                                                               variant="outline", css_classes=["ctl-entry"])
        self.w_locked = undebounced.Checkbox.from_param(st.param.locked, css_classes=["ctl-locked"])
        self.w_vary = undebounced.Select.from_param(st.param.vary, css_classes=["ctl-vary"])
        self.player = undebounced.Player(label="time", start=0, end=max(st.points - 1, 1), value=0, interval=60,
                                         loop_policy="loop", show_value=False, show_loop_controls=False, width=330,
                                         height=60,
                                         css_classes=["ctl-player"])
        self.w_speed = undebounced.RadioButtonGroup(label="speed", options=list(_SPEEDS), value="×5",
                                                    color="default", css_classes=["ctl-speed"])
        self.w_speed.param.watch(lambda e: setattr(self.player, "step", _SPEEDS[e.new]), ["value"])
        self.player.step = _SPEEDS[self.w_speed.value]
        self.dl_csv = pn.widgets.FileDownload(callback=self._csv, filename="pendabsorb_curves.csv",
                                              label="curves (CSV)", color="light", css_classes=["dl-csv"])
        self.dl_json = pn.widgets.FileDownload(callback=self._json, filename="pendabsorb_parameters.json",
                                               label="parameters (JSON)", color="light", css_classes=["dl-json"])
        self.dl_png = pn.widgets.FileDownload(callback=self._png, filename="pendabsorb_time_histories.png",
                                              label="plots (PNG)", color="light", css_classes=["dl-png"])

    def _make_slider(self, name):
        st = self.state
        p = st.param[name]
        v = getattr(st, name)
        lo, hi = page_range(name)  # the slider's ends are what the box accepts (NumberControl)
        lo, hi = min(lo, v), max(hi, v)  # a value set by the page itself (a click on the curve) beyond them
        w = undebounced.NumberControl(label=label(name), description=doc(name), start=lo, end=hi, step=p.step,
                                      value=v, integer=name == "points", sizing_mode="stretch_width", margin=(5, 10),
                                      css_classes=[f"ctl-{name}"])
        # a NumberControl's value changes on commits only (release, arrow key, Enter): the work
        w.param.watch(partial(self._widget_to_state, name), ["value"])
        st.param.watch(partial(self._state_to_widget, w), [name])
        return w

    def _show_lazy(self, column, names):
        if not column.objects:
            column.objects = [self.widgets[k] for k in names]

    def _show_entry_form(self):
        """Build the active form's rows on first use: its small effects, and its initial state once
        the "Initial state" card is opened (collapsed at start: ~40 Bokeh models fewer to build,
        send and lay out in every new session; the other-form text shows those values meanwhile)."""
        scaled = self.state.entry == "scaled"
        names = SCALED if scaled else PHYSICAL
        self._show_lazy(self._scaled_col if scaled else self._physical_col, names[:_N_EFFECTS])
        if not self._initial_card.collapsed:
            self._show_lazy(self._scaled_init if scaled else self._physical_init, names[_N_EFFECTS:])

    def _build_panes(self):
        # the first screen's texts are plain Bokeh Divs (_Text), not Markdown panes: the first
        # Markdown pane a process renders imports and sets up markdown-it (~70 ms), which the
        # first page then waited for; the views below the first screen still use Markdown
        self.error = _Text("error-box", styles=_ERROR_STYLE, sizing_mode="stretch_width")
        self.error.visible = False
        self.url_note = _Text("url-note", styles=_ERROR_STYLE, sizing_mode="stretch_width")
        self.url_note.visible = False
        self.busy = pn.indicators.LoadingSpinner(value=False, size=22, css_classes=["busy"])
        self.status = _Text("status-line", margin=(10, 10))
        self.model_note = _Text("model-note", styles={"font-size": "12px"}, margin=(0, 10))
        self.preset_note = _Text("preset-note", styles={"font-size": "12px"}, margin=(0, 10))
        # the texts rewritten on every move are plain Bokeh Divs (_Text), not Panel panes: a pane
        # update re-resolves the pane's whole styling (and markdown-it parsed Markdown) -- ~15 % of
        # a loaded server's CPU per move went there (py-spy, bench/load.py)
        self.other_form = _Text("other-form", styles={"font-size": "12px"})
        self.validity = pn.pane.Alert("", alert_type="success", css_classes=["validity"], sizing_mode="stretch_width")
        self.info = _Text("info-table", stylesheets=[_TABLE_CSS], sizing_mode="stretch_width")
        self.latex = pn.pane.LaTeX("", css_classes=["equations"], sizing_mode="stretch_width",
                                   styles={"font-size": "12px", "overflow-x": "auto", "max-width": "100%"})
        self.curve_msg = _Text("curve-msg", styles={"font-size": "12px"})

    def _build_layout(self):
        w = self.widgets
        card = lambda title, *objs, **kw: pn.Card(*objs, title=title, sizing_mode="stretch_width",
                                                  header_background="#eef3f8", **kw)
        self._scaled_col = pn.Column(sizing_mode="stretch_width")
        self._physical_col = pn.Column(sizing_mode="stretch_width")
        self._scaled_init = pn.Column(sizing_mode="stretch_width", visible=self.state.entry == "scaled")
        self._physical_init = pn.Column(sizing_mode="stretch_width", visible=self.state.entry == "physical")
        self._initial_card = card("3. Initial state", self._scaled_init, self._physical_init, collapsed=True,
                                  css_classes=["card-initial"])
        self._initial_card.param.watch(lambda e: e.new or self._show_entry_form(), ["collapsed"])
        self._show_entry_form()
        self._mechanism = pn.Column(sizing_mode="stretch_width")
        mechanism = card("5. Mechanism", self._mechanism, collapsed=True, css_classes=["card-mechanism"])
        mechanism.param.watch(lambda e: e.new or self._show_lazy(self._mechanism, MECHANISM), ["collapsed"])
        controls = pn.Column(
            card("1. Start from a preset", self.w_preset, self.preset_note, self.w_model, self.model_note,
                 self.w_resonance),
            card("2. Small effects", self.w_entry, w["eps"], self._scaled_col, self._physical_col,
                 self.other_form),
            self._initial_card,
            card("4. Forcing frequencies", w["Omega1"], w["Omega"]),
            mechanism,
            card("6. Time window", w["t_end"], w["points"], self.w_locked),
            card("Share and export", _Text("share-note", styles={"font-size": "12px"}, margin=(5, 10),
                                           text="The page address holds the full state: copy it to share."),
                 self.dl_csv, self.dl_json, self.dl_png),
            width=330, scroll=False,
        )
        v = self.views
        header = pn.Row(
            _Text("page-title", sizing_mode="stretch_width", margin=(0, 10), text=(
                "<h2 style='margin: 10px 0 6px 0'>pendabsorb — pendulum on an elliptic pivot with a sliding absorber"
                "</h2><p style='margin: 0 0 8px 0'>Blue: the full equations integrated numerically. Orange dashed: "
                "the third-order multiple-scales (perturbation) solution. Move a control and both are recomputed."
                "</p>")),
            self.busy, self.status, sizing_mode="stretch_width")
        # Progressive load: the first screen (controls, time histories, difference, amplitudes) is
        # the initial document; the views below it are built and added once the browser reports the
        # page rendered (Panel's onload), so a student sees data about half the page's work sooner.
        self._below = pn.Column(sizing_mode="stretch_width")
        if self.sync:
            self.show_below()
        else:
            # by weak reference: Panel keeps onload callbacks in a dict keyed weakly by the document,
            # and a callback holding this App (which holds the document) would keep a session that
            # never loaded alive for good
            pn.state.onload(partial(_show_below, weakref.ref(self)))
        main = pn.Column(
            header, self.error, self.url_note,
            pn.Row(_bokeh_pane(v.fig_phi), _bokeh_pane(v.fig_u), sizing_mode="stretch_width"),
            pn.Row(_bokeh_pane(v.fig_err), _bokeh_pane(v.fig_amp), sizing_mode="stretch_width"),
            self._below, sizing_mode="stretch_width")
        return pn.Row(controls, main, sizing_mode="stretch_width")

    def show_below(self):
        """Add the views below the first screen (progressive load; idempotent)."""
        if not self._below.objects:
            self._below.objects = self._build_below()

    @property
    def full(self) -> FullCurves:
        """Full-equation resonance curves and the Poincaré/spectrum card (built on first use)."""
        self._build_below()
        return self._full

    def _build_below(self) -> list:
        """The views below the first screen, built on the first call (or first use of ``full``)."""
        if self._below_views is not None:
            return self._below_views
        v = self.views
        # issue 5 item 7: full-equation overlay on the resonance figure + Poincare/spectrum card
        self._full = FullCurves(v.fig_curve, self._full_target, lambda: self.curve, doc=self._doc,
                                sync=self.sync)
        u = self._url_full
        opts = {name: u[k] for k, (name, _rng) in FULL_NUMBERS.items() if k in u}
        if "full_method" in u:
            opts["method"] = FULL_METHODS[u["full_method"]]
        self._full.opts.param.update(**opts)
        self._full.opts.param.watch(self._in_document(lambda *e: self._write_url()),
                                    ["method"] + [name for name, _rng in FULL_NUMBERS.values()])
        v.fig_curve.on_event(Tap, self._on_tap)
        anim = pn.Column(_bokeh_pane(v.fig_anim, sizing_mode="fixed"), self.player,
                         pn.Row(pn.pane.Markdown("speed", margin=(8, 5)), self.w_speed),
                         pn.pane.Markdown("Black: pivot Q on its ellipse (dotted, to scale); blue: bob M; orange: "
                                          "absorber m sliding on the rod. Press ▶ to animate; the green line in the "
                                          "time plots follows.", styles={"font-size": "12px"}, width=330),
                         width=350)
        curve = pn.Column(self.w_vary, self.curve_msg, _bokeh_pane(v.fig_curve), self._full.overlay_panel,
                          sizing_mode="stretch_width")
        heading = lambda text: pn.pane.Markdown(f"### {text}", margin=(0, 10))
        info = pn.Column(heading("Validity of the perturbation solution"), self.validity,
                         heading("Modulation equations and stability"), self.latex,
                         heading("Parameters and linear frequencies"), self.info, sizing_mode="stretch_width")
        below = [pn.Row(_bokeh_pane(v.fig_pp1), _bokeh_pane(v.fig_pp2), sizing_mode="stretch_width"),
                 pn.Row(anim, curve, sizing_mode="stretch_width"), self._full.section_panel, info]
        self._below_views = below
        return below

    # ------------------------------------------------------------------------------------
    # control plumbing
    # ------------------------------------------------------------------------------------
    def _widget_to_state(self, name, event):
        if event.new is None:
            return
        w, v = self.widgets[name], event.new
        if not (isinstance(v, (int, float)) and math.isfinite(v) and w.start <= v <= w.end):
            # the control refuses such a number itself; one sent by other means changes nothing either
            kind = "a whole number" if name == "points" else "a number"
            self._show_error(_in_words(ParameterError(name, v, f"{kind} from {short(w.start)} to {short(w.end)}")))
            with self._guarded():
                w.value = getattr(self.state, name)
            return
        _trace(f"widget {name}")
        setattr(self.state, name, event.new)

    @staticmethod
    def _state_to_widget(widget, event):
        if widget.value != event.new:
            v = event.new
            if v is not None and hasattr(widget, "start") and isinstance(v, (int, float)):
                # extend the slider's range so an out-of-range (typed or URL) value is shown as is
                if v < widget.start:
                    widget.start = v
                if v > widget.end:
                    widget.end = v
            widget.value = v

    @contextlib.contextmanager
    def _guarded(self):
        old, self._guard = self._guard, True
        try:
            yield
        finally:
            self._guard = old

    def _on_preset_widget(self, event):
        if self._guard:
            return
        self.load_preset(event.new)

    def _on_preset_state(self, event):
        with self._guarded():
            self.w_preset.value = event.new
        self.preset_note.object = html.escape(self.state.preset_note())

    def load_preset(self, name: str):
        """Set every control from preset ``name`` tuned to the current model (one recompute)."""
        if name == "custom" or name not in PRESETS:
            self.state.preset = "custom"
            return
        p = make_preset(name, self.state.model, eps=None)
        values = LabState.values_from(p)
        values.update(preset=name, resonance=PRESETS[name].resonance if PRESETS[name].resonance in
                      self.state.param.resonance.objects else self.state.resonance,
                      vary=PRESETS[name].curve_vary)  # the curve that shows the preset's physics
        self.state.param.update(**values)

    # ------------------------------------------------------------------------------------
    # the page address
    # ------------------------------------------------------------------------------------
    def _preset_values(self, name, model) -> dict:
        key = (name, model)
        if key not in self._preset_values_cache:
            self._preset_values_cache[key] = LabState.values_from(make_preset(name, model, eps=None))
        return self._preset_values_cache[key]

    def url_query(self) -> str:
        """The query (no ``?``) of the address that restores this page: the menus, the run, the
        full-equation card's choices, and every number that differs from the preset's own value
        (a preset's values come back exact, not as 12 rounded digits)."""
        st = self.state
        full = dict(self._url_full)
        if self._full is not None:
            o = self._full.opts
            codes = {v: k for k, v in FULL_METHODS.items()}
            full = {"full_method": codes.get(o.method, "orbits")}
            full.update({k: getattr(o, name) for k, (name, _rng) in FULL_NUMBERS.items()})
        q = url_query(st, full)
        if st.preset not in PRESETS:
            return q
        try:
            base = self._preset_values(st.preset, st.model)
        except ParameterError:
            return q
        keep = []
        for part in q.split("&"):
            k, _, v = part.partition("=")
            if k in NUMERIC and k in base and short(base[k]) == v:
                continue
            keep.append(part)
        return "&".join(keep)

    def _write_url(self):
        """Put the page's whole state in its address, now (one PATCH of the Location model)."""
        loc = self._location
        if loc is None or self._building or self._closed:
            return
        search = "?" + self.url_query()
        if loc.search != search:
            with set_curdoc(self._doc), pn.io.hold(self._doc):
                loc.search = search

    def apply_url(self, search: str) -> None:
        """Set the controls from a page address's query (before the page's first run).

        Every valid key is applied; each refused one is named, with what it allows, in one message
        (``url_note``).  ``preset=X`` applies preset X whole (tuned to the address's model), and
        explicit keys next to it override its values.  Values of the entry form the address does
        not use are refused with the reason; physical values alone select the physical form.
        """
        values, problems = parse_url(search or "")
        st = self.state
        before = {k: getattr(st, k) for k in st.param if k != "name"}
        entry = values.get("entry")
        sc = [k for k in values if k in SCALED]
        ph = [k for k in values if k in PHYSICAL]
        if entry is None and ph and not sc:
            entry = values["entry"] = "physical"  # physical values alone: the physical form was meant
        entry = entry or st.entry
        other, form = (PHYSICAL, "physical") if entry == "scaled" else (SCALED, "scaled")
        for k in [k for k in values if k in other]:
            problems.append(f"{k} (a value of the {form} entry form, and this address uses the {entry} form: "
                            f"add entry={form} to use it)")
            del values[k]
        upd = {}
        model = values.get("model", st.model)
        upd["model"] = model
        name = values.get("preset")
        if name in PRESETS:
            try:
                upd.update(self._preset_values(name, model))
                upd["vary"] = PRESETS[name].curve_vary
                if PRESETS[name].resonance in st.param.resonance.objects:
                    upd["resonance"] = PRESETS[name].resonance
            except ParameterError as exc:
                problems.append(f"preset = {name!r} for model {model!r} ({_param_words(exc)})")
                name = None
        if name is not None:
            upd["preset"] = name
        for k in ("resonance", "entry", "locked", "vary") + COMMON + SCALED + PHYSICAL + RUN:
            if k in values:
                upd[k] = values[k]
        self._url_full = {k: values[k] for k in ("full_method",) + tuple(FULL_NUMBERS) if k in values}
        st.param.update(**upd)
        try:
            st.request()
        except ParameterError as exc:  # each value in its range, but not together: keep the defaults
            st.param.update(**before)
            problems.append(f"the address's values taken together ({_param_words(exc)}); the page shows its defaults")
        self._url_problems = problems

    def _show_url_note(self):
        items = "; ".join(self._url_problems)
        self.url_note.object = (f"<b>Not applied from the page address:</b> {html.escape(items)}. "
                                "Everything else in the address was applied.")
        self.url_note.visible = True

    def _on_change(self, *events):
        if self._guard:
            return
        if self.url_note.visible:  # the address's refusals were about the page as it loaded
            self.url_note.visible = False
        _trace(f"change {[e.name for e in events]}")
        names = {e.name for e in events}
        st = self.state
        if "entry" in names and self.params is not None:
            # the newly active form starts from what the plots show
            with self._guarded():
                st.param.update(**LabState.values_from(self.params))
        if "model" in names and st.preset in PRESETS and self.params is not None:
            old = next(e.old for e in events if e.name == "model")
            try:
                untouched = make_preset(st.preset, old) == self.params
            except ParameterError:
                untouched = False
            if untouched:  # re-tune the preset's frequencies to the new model
                with self._guarded():
                    st.param.update(**LabState.values_from(make_preset(st.preset, st.model)))
        if names == {"locked"}:
            self._overlay_locked_now()
        self._recompute()

    def _overlay_locked_now(self):
        """Show or hide the locked-absorber response at once, in the toggle's own handler.

        The run it belongs to is recomputed as for any change (downloads, later chunks), but the
        overlay of the run on screen is one cheap fixed-step integration over its samples: the
        user sees it appear (or go) with the click, not with the next run."""
        res, locked = self.result, bool(self.state.locked)
        for r in self.views.locked_renderers:
            r.visible = locked
        if not locked or res is None or self.params is None:
            return
        req = res.request
        if (req.params, req.model) != (self.params, self.state.model):
            return  # the plots show another run: its own chunks bring the overlay
        t = np.asarray(res.full["t"], float)
        if len(self.views.run.data["t"]) != len(t):
            return
        rows = svc.locked_response(req.params, req.model, t)
        us = req.params.u_s(req.model)
        self.views.run.patch({"phi_l": [(slice(None), rows[:, 0].astype(PLOT_DTYPE))],
                              "v_l": [(slice(None), (rows[:, 2] - us).astype(PLOT_DTYPE))]})

    def _on_tap(self, event):
        """A click on the resonance curve sets the varied parameter to the clicked abscissa."""
        if self.params is None or event.x is None:
            return
        x = float(event.x)
        if self.state.vary not in ("Omega1", "Omega"):
            x = max(x, 0.0)
        try:
            p = self.params.with_values(**{self.state.vary: x})
        except ParameterError as exc:
            self._show_error(_in_words(exc))
            return
        self.state.param.update(**LabState.values_from(p))

    # ------------------------------------------------------------------------------------
    # computing and applying runs
    # ------------------------------------------------------------------------------------
    def request(self) -> svc.RunRequest:
        """The run the controls ask for (raises ``ParameterError``)."""
        return self.state.request()

    def _show_error(self, text):
        self.counts["errors"] += 1
        self.error.object = f"<b>Not applied:</b> {html.escape(text)}. The plots still show the last valid values."
        self.error.visible = True

    def _recompute(self):
        self.counts["recomputes"] += 1
        try:
            req = self.request()
        except ParameterError as exc:
            self.service.cancel()
            self.busy.value = False
            self._show_error(_in_words(exc))
            return
        if self.error.visible:
            self.error.visible = False
        self.params = req.params
        if self._full is not None:  # a full-equation run for other parameters is cancelled and cleared
            self._full.target_changed()
        job = self.service.submit(req)
        if self.sync or self._building:
            self._update_static(req)
            self._sync_inactive_form(req.params)
            if self.sync or not self._has_session:
                self._pump(job)
            else:
                # while the page is built, the panes go into the document itself and the run is
                # computed in the worker thread while the page's HTML goes out and the browser
                # loads BokehJS; the document stays locked until the run is in, so the browser's
                # pull gets the page with its data (drawn at first paint), never a page without it
                self._doc.add_next_tick_callback(Once(self._first_run_locked, job))
        else:
            # The data goes first: the first chunk is computed and applied in a next-tick callback
            # (Bokeh writes a callback's messages as it returns; changes made inside Panel's
            # widget-event handler waited for the next locked callback), and the panes that do not
            # carry data (info tables, notes, hidden controls) follow on the tick after.
            self._doc.add_next_tick_callback(Once(self._pump_in_doc, job))
            self._doc.add_next_tick_callback(Once(self._static_in_doc, job))

    def _static_in_doc(self, job):
        if not job.current:
            return
        # one held batch: Panel writes each change outside a hold as its own PATCH-DOC message, and
        # every message has a fixed cost (a serializer over the ~600 synced models, see
        # bokeh_patches) -- this tick's ~20 pane/widget changes were ~8 % of a loaded server's event
        # loop as separate messages (py-spy, bench/load.py)
        with set_curdoc(self._doc), pn.io.hold(self._doc):
            self._update_static(job.request)
            self._sync_inactive_form(job.request.params)

    def _sync_inactive_form(self, p):
        """Keep the hidden entry form equal to what the plots show (URL, switching forms)."""
        with self._guarded():
            inactive = PHYSICAL if self.state.entry == "scaled" else SCALED
            vals = LabState.values_from(p)
            self.state.param.update(**{k: vals[k] for k in inactive if getattr(self.state, k) != vals[k]})

    def _background(self, work, apply):
        """Run ``work()`` in the session's worker thread, then ``apply(result)`` on the event loop.

        Heavy work (later chunks, resonance curves, equations) must not block the event loop, or
        the next keypress would wait behind it.  ``doc.add_next_tick_callback`` is the one Document
        method safe to call from another thread.  In sync mode (tests) both run inline.
        """
        def run():
            try:
                out = work()
            except Exception as exc:  # handed to apply, shown in the page
                out = exc
            return out

        if self.sync:
            apply(run())
            return
        doc = self._doc

        def in_thread():
            try:
                out = run()
            except Exception as exc:  # delivered like a result: never a silently dead worker and a busy page
                out = exc
            if self._closed:
                return
            try:
                doc.add_next_tick_callback(Once(self._in_doc, apply, out))
            except Exception:  # the session went away meanwhile
                pass

        self._executor.submit(in_thread)

    def _in_helper(self, fn, arg, apply):
        """Run ``fn(arg)`` in a helper *process*, then ``apply(result)`` on the event loop.

        Resonance curves (continuation, seconds of pure Python) would hold the GIL against the event
        loop if run in a thread -- every keypress would then wait behind them.  A separate process
        has its own interpreter; a request not yet started is cancelled when a newer one comes.
        """
        if self.sync:
            try:
                out = fn(arg)
            except Exception as exc:
                out = exc
            apply(out)
            return None
        doc = self._doc

        def submit(retried):
            f = _submit_to_helpers(fn, arg)
            self._futures.add(f)
            f.add_done_callback(self._futures.discard)
            f.add_done_callback(partial(done, retried))
            return f

        def done(retried, f):
            if f.cancelled() or self._closed:
                return
            try:
                out = f.result()
            except BrokenProcessPool as exc:
                # a helper died under some job (perhaps another session's): this session's job
                # is not to blame, so it goes once more to a fresh pool before anything is shown
                out = exc
                if not retried:
                    try:
                        submit(True)
                        return
                    except Exception as again:  # no pool can be started: shown in words
                        out = again
            except Exception as exc:
                out = exc
            try:
                doc.add_next_tick_callback(Once(self._in_doc, apply, out))
            except Exception:  # the session went away meanwhile: nothing to show it on
                pass

        return submit(False)

    def _shutdown(self, *_):
        """Stop the session's worker thread and cancel its queued helper work (session closed)."""
        self._closed = True
        if self._full is not None:
            self._full.shutdown()
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
        for fut in list(self._futures):  # the shared helpers are the server's: drop only our queued work
            fut.cancel()

    def _in_doc(self, apply, out):
        # the apply functions batch their own changes under pn.io.hold (one PATCH-DOC message each);
        # not here: a chunk's message must leave before the next chunk starts in the worker thread
        with set_curdoc(self._doc):
            try:
                apply(out)
            except Exception as exc:  # never leave the page dead: report and keep the last plots
                self.busy.value = False
                self._show_error(_in_words(exc))

    def _pump_in_doc(self, job):
        with set_curdoc(self._doc):
            self._pump(job)

    async def _first_run_locked(self, job):
        """Compute the page's first run in the worker thread and apply it, holding the document.

        A coroutine run as a next-tick callback: Bokeh's server session holds the document lock
        for the whole coroutine, and the browser's document pull waits for that lock.  Scheduled
        while the session is created, so it takes the lock long before any browser can ask.  A
        process's first run pays for numba loading its cached kernels (0.35-0.6 s), which now
        overlaps the browser fetching and starting BokehJS instead of delaying the page's HTML;
        and the browser pulls the whole run (or as much as ``_FIRST_PAGE_BUDGET`` allows), not its
        first chunk followed by patches that make it lay the page out again while it is drawing it
        (bench/coldstart.py).
        """
        # one turn of the event loop first, so the page's HTML is written before the thread
        # competes for the GIL with it
        await asyncio.sleep(0)
        try:
            chunks = await asyncio.wrap_future(self._executor.submit(self._first_chunks, job))
        except asyncio.CancelledError:  # the session was closed before its page was pulled
            return
        if self._closed:
            return
        # the spinner only if the run goes on after the pull: a spinner started and stopped in one
        # go sometimes reached the pulled document still spinning (Panel's update of it came late)
        whole = getattr(chunks[-1], "done", False)  # a failure or a stale end is not a whole run
        with set_curdoc(self._doc), _before_pull(self._doc):
            for i, chunk in enumerate(chunks):
                self._step(job, chunk, first=i == 0 and not whole, follow=i == len(chunks) - 1)

    @classmethod
    def _first_chunks(cls, job, budget: float = _FIRST_PAGE_BUDGET) -> list:
        """The first chunk of ``job``, then further chunks while ``budget`` seconds allow.

        The page's default run is done in three chunks (~10 ms after the first); a long run from a
        shared link still shows its first samples at once, and streams the rest after the pull.
        A failure ends the list, as it ends the run.
        """
        out, t0 = [], None
        while True:
            try:
                chunk = cls._next_chunk(job)
            except Exception as exc:  # shown in the page like any failed run
                chunk = exc
            out.append(chunk)
            if chunk is None or isinstance(chunk, Exception) or chunk.done:
                return out
            t0 = time.perf_counter() if t0 is None else t0
            if time.perf_counter() - t0 > budget:
                return out

    def _pump(self, job):
        """Compute and apply the first chunk now; later chunks one at a time in the worker thread."""
        self._step(job, self._next_chunk(job), first=True)

    @staticmethod
    def _next_chunk(job):
        try:
            return next(job)
        except StopIteration:
            return None

    def _step(self, job, chunk, first=False, follow=True):
        if isinstance(chunk, Exception):
            if job.current:
                self.busy.value = False
                self._show_error(_in_words(chunk))
            else:  # a superseded run's failure is as stale as its data
                self.counts["stale_dropped"] += 1
            return
        if chunk is None or not job.current:
            self.counts["stale_dropped"] += 1
            return
        # one message for the chunk and what goes with it (status, busy flag, finish), and it is
        # written when the hold ends -- before the next chunk starts competing for the GIL
        with pn.io.hold(self._doc):
            self._apply_chunk(job, chunk)
            _trace(f"applied chunk {chunk.index} gen {chunk.generation} compute {1000 * chunk.compute_seconds:.1f} ms")
            if chunk.done:
                self._finish(job)
            elif first:
                self.busy.value = True
        if follow and not chunk.done:
            self._background(partial(self._next_chunk, job), partial(self._step, job))

    def _apply_chunk(self, job, chunk):
        if not self.service.is_current(chunk.generation):
            self.counts["stale_dropped"] += 1
            return
        req = job.request
        data = _run_columns(req, chunk)
        with pn.io.hold(self._doc):
            if chunk.index == 0:
                self.views.run.data = data
            else:
                self.views.run.stream(data)
        self.compute_seconds.append(chunk.compute_seconds)
        self.counts["chunks_applied"] += 1
        n = int(req.points)
        if not chunk.done:
            _set(self.status, f"computing… {chunk.stop}/{n} samples")

    def _finish(self, job):
        self.result = job.result
        self.busy.value = False
        res = job.result
        note = "cached" if job.cached else f"computed in {1000 * res.compute_seconds:.0f} ms"
        self.status.object = f"{len(res.full['t'])} samples, {note}"
        if res.status != "ok":
            self._show_error(f"numerical solution: {res.message}")
        self._update_validity()
        self.player.end = max(len(res.full["t"]) - 1, 1)
        self.player.value = min(self.player.value, self.player.end)
        self._update_frame(self.player.value)
        if self.sync:
            self.full.trajectory_changed(job.request.params, job.request.model, res.full)
            self._update_curve()
            self._update_latex()
        else:
            # wait for the user to pause before the (slow) resonance curve: a newer run cancels it
            gen = job.generation
            self._doc.add_timeout_callback(Once(self._after_pause, gen), 300)

    def _after_pause(self, generation):
        if self.service.is_current(generation):
            with set_curdoc(self._doc), pn.io.hold(self._doc):
                # the Poincare section integrates in a thread (holding the GIL): after the pause too
                self.full.trajectory_changed(self.params, self.state.model, self.result.full)
                self._update_curve()
                self._update_latex()

    # ------------------------------------------------------------------------------------
    # static and derived panes
    # ------------------------------------------------------------------------------------
    def _update_static(self, req):
        p, model = req.params, req.model
        st = self.state
        _set(self.model_note, f"<i>{html.escape(MODEL_NOTES[model])}</i>")
        _set(self.preset_note, html.escape(st.preset_note()))
        self._scaled_col.visible = self._scaled_init.visible = st.entry == "scaled"
        self._physical_col.visible = self._physical_init.visible = st.entry == "physical"
        self._show_entry_form()
        s = p.scaled
        if st.entry == "scaled":
            other = (
                "<b>Physical values (follow from ε and the hatted values):</b> "
                f"C₁ = {p.C1:.4g} N m s, C₂ = {p.C2:.4g} N s/m, F* = {p.F:.4g} N m, a = {p.a:.4g} m, b = {p.b:.4g} m, "
                f"φ(0) = {p.phi0:.4g} rad, φ′(0) = {p.dphi0:.4g} rad/s, u(0) − u_s = {p.u0:.4g} m, "
                f"u′(0) = {p.du0:.4g} m/s")
        else:
            other = (
                "<b>Scaled values (at this ε):</b> "
                f"ĉ₁ = {s.c1_hat:.4g}, ĉ₂ = {s.c2_hat:.4g}, f̂ = {s.f_hat:.4g}, â = {s.a_hat:.4g}, b̂ = {s.b_hat:.4g}, "
                f"γ(0) = {s.gamma0:.4g}, γ′(0) = {s.dgamma0:.4g}, ξ(0) = {s.xi0:.4g}, ξ′(0) = {s.dxi0:.4g}")
        for r in self.views.locked_renderers:
            r.visible = bool(req.locked)
        # ellipse (to scale) and a view box that fits the mechanism
        th = np.linspace(0, 2 * np.pi, 121)
        self.views.ellipse.data = {"x": p.b * np.sin(th), "y": -p.a * np.cos(th)}
        L = p.ell + p.ell0 + p.u_s("exact") + max(p.u0, 0.0) + 0.3
        v = self.views
        v.anim_x_range.start, v.anim_x_range.end = -L, L
        v.anim_y_range.start, v.anim_y_range.end = -L - 0.1, 0.25 * L
        _set(self.other_form, other)
        _set(self.info, _info_html(p, model))

    def _update_frame(self, i):
        res = self.result
        if res is None:
            return
        full = res.full
        n = len(full["t"])
        i = int(min(max(i, 0), n - 1))
        g = lambda k: float(np.nan_to_num(full[k][i]))
        px, py = g("pivot_y"), -g("pivot_x")
        bx, by = g("bob_y"), -g("bob_x")
        ax, ay = g("absorber_y"), -g("absorber_x")
        far = (ax, ay) if math.hypot(ax - px, ay - py) > math.hypot(bx - px, by - py) else (bx, by)
        v = self.views
        with pn.io.hold(self._doc):
            v.frame.data = {"x": [px, bx, ax], "y": [py, by, ay], "what": ["pivot Q", "bob M", "absorber m"],
                            "size": [8, 18, 14], "color": ["black", "#1f77b4", "#ff7f0e"]}
            v.rod.data = {"x": [px, far[0]], "y": [py, far[1]]}
            j0 = max(0, i - 150)
            v.trail.data = {"x": np.nan_to_num(full["absorber_y"][j0:i + 1]),
                            "y": -np.nan_to_num(full["absorber_x"][j0:i + 1])}
            t = float(full["t"][i])
            for c in v.cursors:
                c.location = t

    def _update_validity(self):
        res, p = self.result, self.params
        if res is None or p is None:
            return
        words = list(res.validity)
        words += svc.hat_warnings(p)
        if res.status != "ok":
            words.append(f"The numerical solution stopped early: {res.message}.")
        phi = res.full["phi"]
        amp = float(np.nanmax(np.abs(phi))) if np.any(np.isfinite(phi)) else float("nan")
        if math.isfinite(amp) and amp / p.eps > 5:
            words.append(f"The pendulum swings to {amp:.3g} rad, {amp / p.eps:.1f} times ε: the expansion assumes "
                         "about ε, so expect the perturbation solution to drift.")
        sig = svc.detunings(p, self.state.model)
        for key in self.state.resonance.split(","):
            if key in sig and abs(sig[key][0]) > 20:
                words.append(f"The detuning of the '{key}' resonance is large (σ = {sig[key][0]:.3g}): the "
                             "frequencies are far from that resonance for this ε; choose a closer frequency or "
                             "another resonance set.")
        if res.mst is None:
            words.append(_LINEAR_NO_MST if self.state.model == "linear" else
                         (svc.MST_UNAVAILABLE if not res.mst_message else
                          "The perturbation solution is not available for these values: "
                          + (res.mst_message.replace(" is not allowed: ", ": allowed is ")
                             if " is not allowed: " in res.mst_message else "a numerical failure.")))
        else:
            err = np.nanmax(np.abs(res.full["phi"] - res.mst.get("phi", np.nan)))
            if math.isfinite(err) and math.isfinite(amp) and amp > 0 and err / amp > 0.2:
                words.append(f"Numerical and perturbation solutions differ by {100 * err / amp:.0f}% of the "
                             "amplitude in this window.")
        if words:
            if self.validity.alert_type != "warning":
                self.validity.alert_type = "warning"
            _set(self.validity, "\n".join(f"- {w}" for w in words))
        else:
            if self.validity.alert_type != "success":
                self.validity.alert_type = "success"
            _set(self.validity, ("The perturbation solution should be reliable here: hatted values are O(1), "
                                    "amplitudes are of order ε and the detunings are moderate."))

    def _update_latex(self):
        key = (self.state.model, self.state.resonance)
        if key[0] == "linear":
            _set(self.latex, r"$$\text{No modulation equations: the linear model has no nonlinear terms.}$$")
            return
        if key in self._latex_cache:
            self._apply_latex(key, self._latex_cache[key])
        else:
            self._in_helper(_latex_job, key, partial(self._apply_latex, key))

    def _apply_latex(self, key, parts):
        if isinstance(parts, Exception):
            _in_words(parts)  # logged
            parts = [_EQUATIONS_FAILED]
        self._latex_cache[key] = parts
        if key != (self.state.model, self.state.resonance):
            return
        rh = svc.routh_hurwitz_latex(4)
        _set(self.latex, "\n\n".join(parts) + "\n\nStability of a steady state (Routh–Hurwitz conditions "
                             f"on the characteristic polynomial of the Jacobian): $${rh}$$")

    def _full_target(self):
        """The MST curve's problem now on the page, for the full-equation overlay (None: no valid set)."""
        if self.params is None:
            return None
        start, stop = self._curve_range(self.params, self.state.vary)
        return Target(self.params, self.state.model, self.state.vary, float(start), float(stop))

    def _curve_range(self, p, vary):
        v0 = getattr(p, vary)
        pr = PRESETS.get(self.state.preset)
        if pr is not None and pr.curve_range is not None and vary == pr.curve_vary and v0 > 0:
            return pr.curve_range[0] * v0, pr.curve_range[1] * v0
        if vary in ("Omega1", "Omega"):
            half = 5 * p.eps if "internal-2to1" in self.state.resonance else max(8 * p.eps**2, 0.02)
            base = v0 if v0 > 0 else p.omega_linear(self.state.model)[0]
            return max(base - half, 1e-3), base + half
        return 0.0, (3 * v0 if v0 > 0 else 3e-3)

    def _update_curve(self):
        """Resonance curve of the MST steady states (engine, worker thread) + the numerical operating point."""
        p, v = self.params, self.views
        if p is None:
            return
        vary = self.state.vary
        v.fig_curve.xaxis.axis_label = _VARY_LABEL[vary]
        start, stop = self._curve_range(p, vary)
        self.full.target_changed()
        if self.result is not None:
            phi = self.result.full["phi"]
            tail = phi[int(0.75 * len(phi)):]
            amp = float(np.nanmax(np.abs(tail))) if np.any(np.isfinite(tail)) else float("nan")
            v.operating.data = {"x": [getattr(p, vary)], "y": [amp]}
        if self.state.model == "linear" or self.state.resonance == "none" or p.F == p.a == p.b == 0.0:
            self.curve_msg.object = html.escape(_LINEAR_NO_MST if self.state.model == "linear"
                                                else _UNFORCED_NO_CURVE)
            self._apply_curve(None, None)
            return
        eng = svc.perturbation_engine()
        if eng is None or not hasattr(eng, "resonance_curve"):
            self.curve_msg.object = ("<b>Resonance curve:</b> perturbation engine not available yet; the star is "
                                     "the numerical amplitude over the last quarter of the run.")
            self._apply_curve(None, None)
            return
        key = (p, self.state.model, self.state.resonance, vary, start, stop)
        if key in self._curve_cache:
            self._apply_curve(key, self._curve_cache[key])  # (moves it to the recent end)
            return
        self.curve_msg.object = "Resonance curve: computing steady states…"
        if self._curve_future is not None:
            self._curve_future.cancel()  # not started yet: drop it, this one supersedes it
        self._curve_future = self._in_helper(_curve_job, key, partial(self._apply_curve, key))

    def _apply_curve(self, key, curve):
        _trace("curve ready")
        v = self.views
        if curve is None or isinstance(curve, Exception):
            for s in (v.curve_s, v.curve_u, v.curve_s2, v.curve_u2, v.curve_out, v.curve_out2):
                s.data = {"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}
            v.folds.data = {"x": np.zeros(0), "y": np.zeros(0), "label": []}
            v.branch_points.data = {"x": np.zeros(0), "y": np.zeros(0), "label": []}
            v.show_curve_items()
            if curve is not None:
                self.curve_msg.object = (f"<b>Resonance curve not available:</b> {html.escape(_in_words(curve))}"
                                         if isinstance(curve, ParameterError) else html.escape(_CURVE_FAILED))
                if not isinstance(curve, ParameterError):
                    _in_words(curve)  # logged
            return
        self._curve_cache[key] = curve
        self._curve_cache.move_to_end(key)
        while len(self._curve_cache) > _CURVES_KEPT:
            self._curve_cache.popitem(last=False)
        if key[0] != self.params:  # a newer parameter set arrived meanwhile: its own curve follows
            return
        self.curve = curve
        self.counts["curves"] += 1
        d = _curve_data(curve)
        # the curve's own message only when it has something to say (a branch cut short); "2
        # branch(es)" is said in words already
        msg = "" if getattr(curve, "status", "ok") == "ok" else html.escape(str(getattr(curve, "message", "") or ""))
        with pn.io.hold(self._doc):
            v.curve_s.data, v.curve_u.data = d["phi_s"], d["phi_u"]
            v.curve_s2.data, v.curve_u2.data = d["u_s"], d["u_u"]
            v.curve_out.data, v.curve_out2.data = d["phi_out"], d["u_out"]
            v.folds.data = d["folds"]
            v.branch_points.data = d["branch_points"]
            v.show_curve_items()
            self.curve_msg.object = _curve_words(d) + msg
            self.full.curve_changed()

    # ------------------------------------------------------------------------------------
    # downloads
    # ------------------------------------------------------------------------------------
    def csv_text(self) -> str:
        """The current curves as CSV (header row, one row per sample)."""
        res = self.result
        if res is None:
            return "t\n"
        cols = {"t": res.full["t"], "phi": res.full["phi"], "dphi": res.full["dphi"], "u": res.full["u"],
                "du": res.full["du"]}
        if res.mst is not None:
            cols.update({f"{k}_mst": v for k, v in res.mst.items()})
        if res.locked is not None:
            cols.update({f"{k}_locked": v for k, v in res.locked.items()})
        buf = io.StringIO()
        arr = np.column_stack([np.asarray(v, float) for v in cols.values()])
        buf.write(",".join(cols) + "\n")
        np.savetxt(buf, arr, delimiter=",", fmt="%.10g")
        return buf.getvalue()

    def _csv(self):
        return io.StringIO(self.csv_text())

    def json_text(self) -> str:
        """The parameters as ``pendabsorb simulate --params FILE`` reads them, each number to 12
        significant digits (``C1 = 0.015``, not the ``0.015000000000000003`` of ε² ĉ₁ I)."""
        if self.params is None:
            raise ParameterError("parameters", None, "a valid parameter set")
        return json.dumps(tidy(export_dict(self.params, self.state.model)), indent=2)

    def _json(self):
        return io.StringIO(self.json_text())

    def png_bytes(self) -> bytes:
        """φ(t) and u(t) (numerical and MST) rendered server side as a PNG."""
        from .png import render_time_histories

        return render_time_histories(self.result, self.params, self.state.model)

    def _png(self):
        return io.BytesIO(self.png_bytes())


# ------------------------------------------------------------------------------------------
# work done in the session's helper process (module-level: picklable)
# ------------------------------------------------------------------------------------------


def _curve_job(key):
    """Resonance curve of ``key = (params, model, resonance, vary, start, stop)`` (helper process)."""
    from .. import perturbation

    p, model, resonance, vary, start, stop = key
    return perturbation.resonance_curve(p, model=model, resonance=resonance, vary=vary, start=start, stop=stop,
                                        points=120)


def _latex_job(key):
    """KaTeX blocks of the modulation equations of ``key = (model, resonance)`` (helper process)."""
    eng = svc.perturbation_engine()
    if eng is None or not hasattr(eng, "modulation_equations"):
        return [r"$$\text{Modulation equations: perturbation engine not available.}$$"]
    try:
        return _katex_blocks(eng.modulation_equations(*key).latex())
    except Exception:  # show, do not fail
        return [_EQUATIONS_FAILED]


# ------------------------------------------------------------------------------------------
# pure helpers (tested without a server)
# ------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _before_pull(doc):
    """Write changes into ``doc`` as the document its browser is about to pull, and nothing else.

    For the page's first run, applied holding the document lock while the browser's pull waits
    for that lock (``App._first_run_locked``):

    * Panel defers every widget and pane update of a session whose browser has not reported the
      page loaded to a next-tick callback (``state._unblocked``), which would queue behind the
      pull: those changes (the busy spinner stopping, ...) came as patches after it, and the
      browser laid the page out again while drawing it (~0.2 s, Chromium trace).  Marked as
      connected here, Panel writes them into the document at once (under ``pn.io.hold`` nothing
      goes to the socket directly).
    * The browser's websocket is subscribed to the session before it pulls, so each change would
      also be written to it as a patch that BokehJS drops unread (the pulled document has it):
      ~60 ms of serializing the run before the pull could be answered.  The session's subscribed
      connections are set aside meanwhile.
    """
    connected = pn.state._connected
    was = connected.get(doc)
    connected[doc] = True
    session = getattr(doc.session_context, "session", None)
    subscribed = getattr(session, "_subscribed_connections", None)
    if isinstance(subscribed, set):
        session._subscribed_connections = set()
    try:
        yield
    finally:
        if isinstance(subscribed, set):
            subscribed |= session._subscribed_connections
            session._subscribed_connections = subscribed
        if was is None:
            connected.pop(doc, None)
        else:
            connected[doc] = was


# a string template extends Panel's page template (panel.io.server: "{% extends base %}" + it);
# the links are listed when the page is rendered, after Panel has pointed every stylesheet at
# this server's static route
_PRELOAD_TEMPLATE = """{% block postamble %}{{ super() }}
{%- for href in pendabsorb_stylesheets() %}
    <link rel="preload" as="style" href="{{ href }}">
{%- endfor %}
{% endblock %}"""


def preload_stylesheets(doc) -> None:
    """Have the page's HTML ask for the first screen's stylesheets at once.

    Panel's components link their CSS files from inside their shadow roots, so the browser only
    asks for them once it builds those views -- a dozen requests in the middle of drawing the page
    (0.15 s on a loaded machine, a round trip the layout waits for).  Listed as ``preload`` links
    in the page's head, they load while the browser fetches BokehJS, and the components' links are
    then served from the browser's memory cache.
    """
    from bokeh.models import ImportedStyleSheet

    def hrefs():
        urls = {m.url for m in doc.models if isinstance(m, ImportedStyleSheet)}
        return sorted(u for u in urls if u.split("?")[0].endswith(".css"))

    doc.template_variables["pendabsorb_stylesheets"] = hrefs
    doc.template = _PRELOAD_TEMPLATE


def _bokeh_pane(fig, **kw):
    return pn.pane.Bokeh(fig, **({"sizing_mode": "stretch_width"} | kw))


def _show_below(ref):
    app = ref()
    if app is not None:
        app.show_below()


def _write_url_of(ref):
    app = ref()
    if app is not None:
        app._write_url()


def _location(doc):
    """The session's ``pn.state.location``, built without Panel reading the query.

    Panel's own reader (``panel.util.parse_query``, run whenever ``Location.search`` changes)
    converts a long digit string with ``int()``, which raises beyond 4300 digits: a URL with
    ``?eps=`` and 5000 nines left an empty page.  The page reads its query itself
    (:func:`~pendabsorb.ui.state.parse_url`, each value capped in length before it is parsed), so
    Panel's reader is switched off for this Location (it only served ``Location.sync``, unused).
    """
    from panel.io.location import Location
    from panel.util import edit_readonly

    locs = pn.state._locations
    if doc in locs:
        return locs[doc]
    req = getattr(doc.session_context, "request", None)
    uri = str(getattr(req, "uri", "") or "")
    loc = Location()
    loc._syncing = True  # Location._update_synced returns at once: no parse_query of the raw query
    query = urlsplit(uri).query
    with set_curdoc(doc), edit_readonly(loc):
        loc.param.update(pathname=urlsplit(uri).path or "", search=("?" + query) if query else "")
    locs[doc] = loc
    return loc


class _Text(pn.viewable.Viewer):
    """HTML text in a plain Bokeh ``Div``; setting ``object`` sets the Div's text and nothing else.

    For texts rewritten on every slider move (status line, tables, notes): a Panel pane update
    recomputes the pane's properties and stylesheets before sending the text.
    """

    def __init__(self, css_class: str, styles=None, stylesheets=(), text: str = "", **layout):
        super().__init__()
        self.div = Div(text=text, css_classes=[css_class], styles=dict(styles or {}),
                       stylesheets=list(stylesheets), sizing_mode=layout.get("sizing_mode"))
        self._pane = pn.pane.Bokeh(self.div, **layout)

    @property
    def visible(self) -> bool:
        return self.div.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        with pn.io.hold(self.div.document):
            self.div.visible = value

    @property
    def object(self) -> str:
        return self.div.text

    @object.setter
    def object(self, text: str) -> None:
        # under Panel's hold: a widget's event handler runs without the document lock, and a
        # plain Bokeh change there must go out the way Panel writes its own (pn.io.unlocked)
        with pn.io.hold(self.div.document):
            self.div.text = text

    def __panel__(self):
        return self._pane


class _LazyWidgets(dict):
    """``name -> widget``, each built on first access by ``make(name)``."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, name):
        w = self[name] = self._make(name)
        return w


def _set(pane, obj):
    """Update a pane only when its content changes (each update re-renders it server and client side)."""
    if pane.object != obj:
        pane.object = obj


def _katex_blocks(tex: str) -> list[str]:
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


def _tex_escape(s: str) -> str:
    return "".join("\\" + c if c in "{}_^#%&$" else c for c in s)


def _run_columns(req, chunk) -> dict:
    """Map a service chunk onto the ``run`` source's columns (physical units, v = u - u_s)."""
    p, model = req.params, req.model
    us = p.u_s(model)
    w1, w2 = p.omega_linear(model)
    f = chunk.full
    n = len(f["t"])
    nan = np.full(n, np.nan)
    v, dv = f["u"] - us, f["du"]
    out = {"t": f["t"], "phi": f["phi"], "dphi": f["dphi"], "v": v, "dv": dv,
           "env1": svc.envelope(f["phi"], f["dphi"], w1), "env2": svc.envelope(v, dv, w2)}
    m = chunk.mst
    if m is not None and "phi" in m:
        out.update(phi_m=m["phi"], dphi_m=m.get("dphi", nan), v_m=m.get("u", nan + us) - us,
                   dv_m=m.get("du", nan))
        out["A1"] = p.eps * np.abs(m["a1"]) if "a1" in m else nan
        out["A2"] = p.eps * np.abs(m["a2"]) if "a2" in m else nan
    else:
        out.update(phi_m=nan, dphi_m=nan, v_m=nan, dv_m=nan, A1=nan, A2=nan)
    out["phi_e"] = out["phi"] - out["phi_m"]
    out["v_e"] = out["v"] - out["v_m"]
    lk = chunk.locked
    out["phi_l"] = lk["phi"] if lk is not None else nan
    out["v_l"] = lk["u"] - us if lk is not None else nan
    # float32 on the wire: 7 significant digits are ~10^4 times finer than a plot's pixel, and they
    # halve every move's message (0.69 -> 0.34 MB for the default view) and the session's copy.
    # Everything computed (differences, envelopes) is float64 before this; downloads (CSV) and
    # every number shown come from the float64 results, never from these columns.
    return {k: np.ascontiguousarray(out[k], dtype=PLOT_DTYPE) for k in RUN_COLUMNS}


def _curve_words(d) -> str:
    """What the resonance figure shows, in words (HTML), from :func:`_curve_data`'s output."""
    n, nbp = d["n_branches"], len(d["branch_points"]["x"])
    parts = [f"{n} branch{'es' if n != 1 else ''} of steady states. Solid: stable, dashed: unstable; "
             "diamonds: folds (jumps)"]
    if nbp:
        parts.append(f"triangles BP: {nbp} branch point{'s' if nbp != 1 else ''}, where another branch of "
                     "steady states starts")
    parts.append("star: numerical amplitude over the last quarter of the run. ")
    text = html.escape("; ".join(parts[:-1]) + "; " + parts[-1])
    if d["out_words"]:
        text += ("<b>Grey band: outside the expansion's range</b>, the third-order solution is not reliable "
                 "there: " + html.escape("; ".join(d["out_words"])) + ". ")
    return text


def _curve_data(curve) -> dict:
    """Plot data of a ResonanceCurve: per stability NaN-separated polylines of every branch (with
    its ``branch`` number), fold and branch-point (``BP``) markers, the stretches outside the
    expansion's range (``ResonanceBranch.valid`` False) and their reasons in words (``out_words``)."""
    from .fullcurves import SYMBOL

    def split(x, y, keep_mask):
        # a point joins the polyline of its mask; neighbours of a switch are shared so lines meet
        xs, ys = [], []
        for i in range(len(x)):
            m = bool(keep_mask[i])
            nb = (i > 0 and bool(keep_mask[i - 1])) or (i + 1 < len(x) and bool(keep_mask[i + 1]))
            keep = m or nb
            xs.append(x[i] if keep else np.nan)
            ys.append(y[i] if keep else np.nan)
        return xs, ys

    keys = ("phi_s", "phi_u", "u_s", "u_u", "phi_out", "u_out")
    acc = {k: ([], [], []) for k in keys}
    fx, fy, fl = [], [], []
    bx, by = [], []
    words = []
    sym = SYMBOL.get(getattr(curve, "vary", ""), getattr(curve, "vary", "λ"))
    for b, br in enumerate(getattr(curve, "branches", [])):
        x = np.asarray(br.values, float)
        num = float(getattr(br, "index", b))
        stable = np.asarray(getattr(br, "stable", np.ones_like(x, bool)), bool)
        valid = np.asarray(getattr(br, "valid", np.ones_like(x, bool)), bool)
        for key, ycol in (("phi", "phi_amp"), ("u", "u_amp")):
            y = np.asarray(getattr(br, ycol), float)
            for k, mask in ((f"{key}_s", stable), (f"{key}_u", ~stable), (f"{key}_out", ~valid)):
                if k.endswith("_out") and valid.all():
                    continue
                xs, ys = split(x, y, mask)
                acc[k][0].extend(xs + [np.nan])
                acc[k][1].extend(ys + [np.nan])
                acc[k][2].extend([num if np.isfinite(v) else np.nan for v in xs] + [np.nan])
        phi_amp = np.asarray(br.phi_amp, float)
        for i, lab in enumerate(list(getattr(br, "labels", []) or [])):
            if lab == "BP" and not hasattr(curve, "branch_points"):
                bx.append(float(x[i]))
                by.append(float(phi_amp[i]))
            elif lab and lab != "BP":
                fx.append(float(x[i]))
                fy.append(float(phi_amp[i]))
                fl.append(str(lab))
        for note in getattr(br, "notes", []) or []:
            i0, i1 = int(note["from"]), int(note["to"])
            lo, hi = sorted((float(x[i0]), float(x[min(i1, len(x) - 1)])))
            words.append(f"branch {int(num)} for {sym} from {lo:.6g} to {hi:.6g} ({note['reason']})")
    for bp in getattr(curve, "branch_points", []) or []:  # one marker per BP (it lies on two branches)
        bx.append(float(bp["value"]))
        by.append(float(bp["phi_amp"]))
    out = {k: {"x": np.array(v[0], float), "y": np.array(v[1], float), "branch": np.array(v[2], float)}
           for k, v in acc.items()}
    out["folds"] = {"x": np.array(fx, float), "y": np.array(fy, float), "label": fl}
    out["branch_points"] = {"x": np.array(bx, float), "y": np.array(by, float), "label": ["BP"] * len(bx)}
    out["out_words"] = words
    out["n_branches"] = len(getattr(curve, "branches", []))
    return out


# the red box of an input that was not applied (the look of Panel's danger Alert)
_ERROR_STYLE = {"background-color": "#f8d7da", "color": "#721c24", "border": "1px solid #f5c6cb",
                "border-radius": "4px", "padding": "10px 14px", "font-size": "14px"}

_TABLE_CSS = """
table { border-collapse: collapse; margin: 2px 0 12px 0; font-size: 13px; }
th, td { border-bottom: 1px solid #dde3ea; padding: 3px 10px; text-align: left; }
th { background: #f3f6f9; font-weight: 600; }
"""


# what the page says when a view does not apply, in words (never an exception's text)
_LINEAR_NO_MST = ("The multiple-scales (perturbation) solution does not apply to the linear model: its "
                  "equations have no nonlinear terms to expand, so there is no resonance curve, no modulation "
                  "equations and no orange curve; the numerical solution is shown alone. Choose the printed, "
                  "centered or exact model for the perturbation views.")
_UNFORCED_NO_CURVE = ("Resonance curve: nothing is driven here (no torque and no pivot motion, or the resonance "
                      "set 'none'), so there is no steady forced response to follow. Choose a forced preset "
                      "(primary, pivot, saturation, ...) to see one.")
_CURVE_FAILED = ("Resonance curve not available: the steady states could not be followed for these values (the "
                 "continuation met a degenerate point). The time histories above are not affected; try a nearby "
                 "value or another resonance set.")
_EQUATIONS_FAILED = r"$$\text{Modulation equations: not available for this model and resonance set.}$$"


def _param_words(exc: ParameterError) -> str:
    """``name = value: allowed is <range>`` -- the parameter, the refused value and its range."""
    value = exc.value if isinstance(exc.value, str) else (short(exc.value) if isinstance(exc.value, float)
                                                          else repr(exc.value))
    text = f"{exc.name} = {value}: allowed is {exc.allowed}"
    return text + (f" ({exc.hint})" if getattr(exc, "hint", "") else "")


def _in_words(exc) -> str:
    """A failure as the page shows it: a ParameterError's own message (it names the parameter and
    its range), anything else as one sentence -- the exception itself goes to the server's log."""
    if isinstance(exc, ParameterError):
        return _param_words(exc)
    _log.warning("computation failed: %s: %s", type(exc).__name__, str(exc)[:200])
    return "the computation failed for these values (a numerical failure, reported in the server's log)"


def _html_table(head, rows) -> str:
    cell = lambda tag, x: f"<{tag}>{html.escape(str(x))}</{tag}>"
    out = ["<table><thead><tr>", *(cell("th", h) for h in head), "</tr></thead><tbody>"]
    for r in rows:
        out += ["<tr>", *(cell("td", x) for x in r), "</tr>"]
    return "".join(out + ["</tbody></table>"])


def _info_html(p, model) -> str:
    r = p.reduced
    reduced = [
        ("β = m/(ℓ²(m+M))", f"{r.beta:.5g} 1/m²"), ("ℓc (equivalent length)", f"{r.ellc:.5g} m"),
        ("W₁ = √(g/ℓc)", f"{r.W1:.5g} rad/s"), ("c₁ = C₁/(ℓ²(m+M))", f"{r.c1:.5g} 1/s"),
        ("c₂ = C₂/m", f"{r.c2:.5g} 1/s"), ("f = F*/(ℓ²(m+M))", f"{r.f:.5g} 1/s²"),
        ("ω₂ = √(k₁/m)", f"{r.omega2:.5g} rad/s"), ("α = k₂/m", f"{r.alpha:.5g} 1/(m² s²)"),
    ]
    freqs = [("Eq. (5)", "0", f"{r.omega1_eq5:.6g}", f"{r.omega2:.6g}")]
    for mo in MODELS:
        mark = " ← in use" if mo == model else ""
        freqs.append((f"{mo}{mark}", f"{r.u_s[mo]:.4g}", f"{r.omega1_lin[mo]:.6g}", f"{r.omega2_lin[mo]:.6g}"))
    rel = {"primary": "Ω₁ = ω₁ + ε²σ₁", "pivot-pendulum": "Ω = ω₁ + ε²σ₂", "pivot-absorber": "Ω = ω₂ + ε²σ₂",
           "internal-1to1": "ω₂ = ω₁ + ε²σ₃", "internal-2to1": "ω₂ = 2ω₁ + εσ₃"}
    # σ of a tuned preset is 0 up to rounding (ω₁ − Ω₁ ~ 1e-16, over ε²): shown as 0, not −8.882e-15
    detunings = [(k, rel[k], f"{(0.0 if abs(sig) < 1e-9 else sig):.4g}")
                 for k, (sig, _tex) in svc.detunings(p, model).items()]
    return (_html_table(("reduced parameter (Eq. 5)", "value"), reduced)
            + _html_table(("model", "u_s (m)", "ω₁ (rad/s)", "ω₂ (rad/s)"), freqs)
            + _html_table(("resonance", "relation", "detuning σ"), detunings))


__all__ = ["App"]
