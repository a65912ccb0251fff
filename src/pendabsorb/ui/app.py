"""The dashboard: :class:`App` composes the session's data store, its views and its runner.

``App().servable()`` is the whole page.  One ``App`` per browser session: it owns its
:class:`~pendabsorb.ui.store.DataStore` (the controls, the service's run cache and generation
counter, what the plots show), its views (:mod:`pendabsorb.ui.views`) and its
:class:`~pendabsorb.ui.runner.Runner`, so nothing mutable is shared between sessions.  Every
computation goes through the service: runs (:class:`~pendabsorb.service.SimulationService`),
resonance curves and equations (:class:`~pendabsorb.service.curves.CurveService`), the
full-equation curves (:mod:`pendabsorb.ui.fullcurves` over :mod:`pendabsorb.service.fullcurves`).

Update flow (docs/architecture.md): a control changes (numeric controls commit on release, arrow
key or Enter) -> :meth:`App._recompute` maps the controls to ``Parameters`` (errors go to the red
box, the last good plots stay) -> submits a run -> the first chunk is applied at once, each
further chunk on a later event-loop tick (``doc.add_next_tick_callback``), so a newer change is
processed between chunks and supersedes the older run (its chunks are dropped by the generation
check).  The page's own first run is computed in the session's worker thread while its HTML goes
out, and applied by a coroutine that holds the document until then, so the browser pulls the page
with its data (``Runner.first_run_locked``).  Without a server (tests), chunks are applied
synchronously.
"""

from __future__ import annotations

import html
import weakref
from functools import partial

import numpy as np
import panel as pn
from bokeh.core.validation import silence
from bokeh.core.validation.warnings import EMPTY_LAYOUT
from bokeh.events import Tap
from panel.io.state import set_curdoc

from ..errors import ParameterError
from ..service import mst_case
from .bokeh import patches as bokeh_patches
from .bokeh.location import session_location
from .convergence import Convergence
from .curves import MstCurves
from .fullcurves import FullCurves
from .runner import Runner, next_chunk
from .state import FULL_METHODS, FULL_NUMBERS, NUMERIC, RUN, LabState
from .store import DataStore
from .text import ERROR_STYLE, Text, in_words, trace
from .ticks import Once
from .views import Controls, Downloads, Equations, Info, Mechanism, PhasePortraits, ResonanceView, TimeHistories
from .views.info import validity_words

MST_CASE = ("order", "c1_order", "c2_order")  # the multiple-scales case of the "Advanced" card
URL_KEYS = ("preset", "entry", "model", "resonance", "locked", "vary") + NUMERIC + RUN + MST_CASE  # the address's
_RECOMPUTE_KEYS = NUMERIC + RUN + ("entry", "model", "resonance", "locked") + MST_CASE
# the hidden entry form, the collapsed cards and the views below the first screen are empty
# columns until first shown: by design, not the mistake Bokeh's W-1002 warns of (once per session)
silence(EMPTY_LAYOUT, True)
bokeh_patches.install()  # one cached model-reference map per document for every PATCH-DOC message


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
    store : DataStore
        The session's state; ``state``, ``service``, ``params``, ``result``, ``curve`` and
        ``counts`` are its attributes.
    time, phase, mechanism, resonance, equations, info, downloads, controls
        The views (:mod:`pendabsorb.ui.views`).
    full : FullCurves
        The full-equation overlay and the Poincaré card (built with the views below the first screen).
    """

    def __init__(self, sync: bool | None = None, doc=None, **values):
        super().__init__()
        doc = doc if doc is not None else pn.state.curdoc
        self._doc = doc
        self._has_session = has_session = doc is not None and getattr(doc, "session_context", None) is not None
        self.store = store = DataStore(doc, **values)
        # the page address: read once here (validated; every refused key named in url_note),
        # written whole after every change (_write_url)
        self._location = session_location(doc) if has_session else None
        if self._location is not None:
            store.apply_url(self._location.search)
        self.sync = (not has_session) if sync is None else sync
        self.runner = Runner(doc, self.sync, self._failed)
        self._building = True  # the page is being built: no browser holds this document yet
        if not self.sync and has_session:
            doc.on_session_destroyed(self._shutdown)
        self._build_views()
        self._full = None  # FullCurves, built with the views below the first screen (full)
        self._below_views = None
        st, held = self.state, store.in_document
        # Panel runs a widget's handler without the document lock: every plain Bokeh change made
        # from these watchers is held (DataStore.in_document).  The address first: it is written
        # (one small message) before the change's work starts
        st.param.watch(held(lambda *e: self._write_url()), list(URL_KEYS))
        st.param.watch(held(self._on_change), list(_RECOMPUTE_KEYS))
        st.param.watch(held(self._on_preset_state), ["preset"])
        st.param.watch(held(lambda *e: self.mst.update_curve()), ["vary"])
        self.mechanism.player.param.watch(lambda e: self._update_frame(e.new), ["value"])
        self._layout = self._build_layout()
        if self._location is not None:
            # the browser reports its own address when the page starts (Panel's Location view);
            # the whole state is written over it once the page is drawn
            pn.state.onload(partial(_call, weakref.ref(self), "_write_url"))
        self._recompute()
        self._building = False
        if store.url_problems:
            self._show_url_note()

    def __panel__(self):
        return self._layout

    # the store's state, as the page's callers (tests, bench, the full-equation views) read it
    state = property(lambda self: self.store.state)
    service = property(lambda self: self.store.service)
    params = property(lambda self: self.store.params)
    result = property(lambda self: self.store.result)
    curve = property(lambda self: self.store.curve)
    counts = property(lambda self: self.store.counts)
    _full_target = property(lambda self: self.mst.target)
    _executor = property(lambda self: self.runner.executor)

    # ------------------------------------------------------------------------------------
    # composition
    # ------------------------------------------------------------------------------------
    def _build_views(self):
        self.error = Text("error-box", styles=ERROR_STYLE, sizing_mode="stretch_width")
        self.error.visible = False
        self.url_note = Text("url-note", styles=ERROR_STYLE, sizing_mode="stretch_width")
        self.url_note.visible = False
        self.busy = pn.indicators.LoadingSpinner(value=False, size=22, css_classes=["busy"])
        self.status = Text("status-line", margin=(10, 10))
        self.time = TimeHistories()
        like = self.time.fig_phi
        self.info = Info()
        self.equations = Equations()
        self.downloads = Downloads(self.store)
        self.controls = self.store.controls = Controls(
            self.store, self.downloads, self.info.preset_note, self.info.model_note, self.info.other_form,
            lambda exc: self._show_error(in_words(exc)))
        self.mechanism = Mechanism(self.state.points, like)
        self.phase = PhasePortraits(self.time.run, like)
        self.resonance = ResonanceView(self.controls.w_vary, like)
        self.mst = MstCurves(self.store, self.runner, self.resonance, self.equations, lambda: self.full)
        self.convergence = Convergence(self.store, self.runner)  # "watch it converge", on request

    def _build_layout(self):
        header = pn.Row(
            Text("page-title", sizing_mode="stretch_width", margin=(0, 10), text=(
                "<h2 style='margin: 10px 0 6px 0'>pendabsorb — pendulum on an elliptic pivot with a sliding absorber"
                "</h2><p style='margin: 0 0 8px 0'>Blue: the full equations integrated numerically. Orange dashed: "
                "the multiple-scales (perturbation) solution, third order unless the Advanced card says otherwise. "
                "Move a control and both are recomputed."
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
            pn.state.onload(partial(_call, weakref.ref(self), "show_below"))
        main = pn.Column(header, self.error, self.url_note, self.time, self._below, sizing_mode="stretch_width")
        return pn.Row(self.store, main, sizing_mode="stretch_width")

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
        fig_curve = self.resonance.figure
        # the full-equation overlay on the resonance figure + the Poincaré/spectrum card
        self._full = FullCurves(fig_curve, self.mst.target, lambda: self.store.curve, doc=self._doc,
                                sync=self.sync)
        u = self.store.url_full
        opts = {name: u[k] for k, (name, _rng) in FULL_NUMBERS.items() if k in u}
        if "full_method" in u:
            opts["method"] = FULL_METHODS[u["full_method"]]
        self._full.opts.param.update(**opts)
        self._full.opts.param.watch(self.store.in_document(lambda *e: self._write_url()),
                                    ["method"] + [name for name, _rng in FULL_NUMBERS.values()])
        fig_curve.on_event(Tap, self._on_tap)
        self._below_views = [self.phase, pn.Row(self.mechanism, self.resonance.panel(self._full.overlay_panel),
                                                sizing_mode="stretch_width"),
                             self._full.section_panel, self.info.panel(self.equations), self.convergence.view]
        return self._below_views

    # ------------------------------------------------------------------------------------
    # control plumbing and the page address
    # ------------------------------------------------------------------------------------
    def _on_preset_state(self, event):
        self.controls.show_preset(event.new)
        self.info.preset_note.object = html.escape(self.state.preset_note())

    def load_preset(self, name: str):
        """Set every control from preset ``name`` tuned to the current model (one recompute)."""
        self.store.load_preset(name)

    def url_query(self) -> str:
        """The query (no ``?``) of the address that restores this page (:meth:`DataStore.url_query`)."""
        return self.store.url_query(self._full.opts if self._full is not None else None)

    def _write_url(self):
        """Put the page's whole state in its address, now (one PATCH of the Location model)."""
        loc = self._location
        if loc is None or self._building or self.runner.closed:
            return
        search = "?" + self.url_query()
        if loc.search != search:
            with set_curdoc(self._doc), pn.io.hold(self._doc):
                loc.search = search

    def _show_url_note(self):
        items = "; ".join(self.store.url_problems)
        self.url_note.object = (f"<b>Not applied from the page address:</b> {html.escape(items)}. "
                                "Everything else in the address was applied.")
        self.url_note.visible = True

    def _on_change(self, *events):
        if self.store.guard:
            return
        if self.url_note.visible:  # the address's refusals were about the page as it loaded
            self.url_note.visible = False
        trace(f"change {[e.name for e in events]}")
        names = {e.name for e in events}
        self.store.retune(names, events)
        if names == {"locked"}:
            self._overlay_locked_now()
        self._recompute()

    def _overlay_locked_now(self):
        """Show or hide the locked-absorber response at once, in the toggle's own handler.

        The run it belongs to is recomputed as for any change (downloads, later chunks), but the
        overlay of the run on screen is one cheap fixed-step integration over its samples: the
        user sees it appear (or go) with the click, not with the next run."""
        res, locked = self.result, bool(self.state.locked)
        self.time.show_locked(locked)
        if not locked or res is None or self.params is None:
            return
        req = res.request
        if (req.params, req.model) != (self.params, self.state.model):
            return  # the plots show another run: its own chunks bring the overlay
        self.time.overlay_locked(req, np.asarray(res.full["t"], float))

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
            self._show_error(in_words(exc))
            return
        self.state.param.update(**LabState.values_from(p))

    # ------------------------------------------------------------------------------------
    # computing and applying runs
    # ------------------------------------------------------------------------------------
    def request(self):
        """The run the controls ask for (raises ``ParameterError``)."""
        return self.store.request()

    def _show_error(self, text):
        self.counts["errors"] += 1
        self.error.object = f"<b>Not applied:</b> {html.escape(text)}. The plots still show the last valid values."
        self.error.visible = True

    def _failed(self, exc):
        self.busy.value = False
        self._show_error(in_words(exc))

    def _recompute(self):
        self.counts["recomputes"] += 1
        try:
            req = self.request()
        except ParameterError as exc:
            self.service.cancel()
            self._failed(exc)
            return
        if self.error.visible:
            self.error.visible = False
        self.store.params = req.params
        if self._full is not None:  # a full-equation run for other parameters is cancelled and cleared
            self._full.target_changed()
        job = self.service.submit(req)
        if self.sync or self._building:
            self._update_static(req)
            if self.sync or not self._has_session:
                self._step(job, next_chunk(job), first=True)
            else:
                # while the page is built, the panes go into the document itself and the run is
                # computed in the worker thread while the page's HTML goes out and the browser
                # loads BokehJS; the document stays locked until the run is in, so the browser's
                # pull gets the page with its data (drawn at first paint), never a page without it
                self._doc.add_next_tick_callback(Once(self.runner.first_run_locked, job, self._step))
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
        # ui/bokeh/patches.py) -- this tick's ~20 pane/widget changes were ~8 % of a loaded server's
        # event loop as separate messages (py-spy, bench/load.py)
        with set_curdoc(self._doc), pn.io.hold(self._doc):
            self._update_static(job.request)

    def _pump_in_doc(self, job):
        with set_curdoc(self._doc):
            self._step(job, next_chunk(job), first=True)

    def _shutdown(self, *_):
        """Stop the session's worker thread and drop its queued helper work (session closed)."""
        self.runner.shutdown()
        self.mst.cancel()
        self.convergence.cancel()
        if self._full is not None:
            self._full.shutdown()

    def _step(self, job, chunk, first=False, follow=True):
        if isinstance(chunk, Exception):
            if job.current:
                self._failed(chunk)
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
            trace(f"applied chunk {chunk.index} gen {chunk.generation} compute {1000 * chunk.compute_seconds:.1f} ms")
            if chunk.done:
                self._finish(job)
            elif first:
                self.busy.value = True
        if follow and not chunk.done:
            self.runner.background(partial(next_chunk, job), partial(self._step, job))

    def _apply_chunk(self, job, chunk):
        if not self.service.is_current(chunk.generation):
            self.counts["stale_dropped"] += 1
            return
        self.time.apply_chunk(job.request, chunk, self._doc)
        self.store.compute_seconds.append(chunk.compute_seconds)
        self.counts["chunks_applied"] += 1
        if not chunk.done:
            self.status.object = f"computing… {chunk.stop}/{int(job.request.points)} samples"

    def _finish(self, job):
        self.store.result = res = job.result
        self.busy.value = False
        note = "cached" if job.cached else f"computed in {1000 * res.compute_seconds:.0f} ms"
        self.status.object = f"{len(res.full['t'])} samples, {note}"
        if res.status != "ok":
            self._show_error(f"numerical solution: {res.message}")
        self.info.show_validity(validity_words(res, res.request.model))
        self.mechanism.set_length(len(res.full["t"]))
        self._update_frame(self.mechanism.player.value)
        if self.sync:
            self.full.trajectory_changed(job.request.params, job.request.model, res.full)
            self.mst.update_curve()
            self.mst.update_latex()
        else:
            # wait for the user to pause before the (slow) resonance curve: a newer run cancels it
            self._doc.add_timeout_callback(Once(self._after_pause, job.generation), 300)

    def _after_pause(self, generation):
        if self.service.is_current(generation):
            with set_curdoc(self._doc), pn.io.hold(self._doc):
                # the Poincare section integrates in a thread (holding the GIL): after the pause too
                self.full.trajectory_changed(self.params, self.state.model, self.result.full)
                self.mst.update_curve()
                self.mst.update_latex()

    # ------------------------------------------------------------------------------------
    # the views that follow a run
    # ------------------------------------------------------------------------------------
    def _update_static(self, req):
        st = self.state
        self.info.show_notes(req.model, st.preset_note())
        self.controls.show_entry_form()
        self.time.show_locked(req.locked)
        self.mechanism.show_geometry(req.params)
        self.info.show_parameters(req.params, req.model, st.entry)
        try:
            why = mst_case.not_precomputed(req.model, req.resonance, req.order, req.ordering)
        except ParameterError as exc:  # the linear model: no multiple-scales solution at all
            why = in_words(exc)
        self.controls.show_case(why)
        self.store.sync_inactive_form(req.params)

    def _update_frame(self, i):
        res = self.result
        if res is None:
            return
        with pn.io.hold(self._doc):
            self.time.set_cursor(self.mechanism.show_frame(res.full, i, self._doc))


def _call(ref, method):
    """``ref().method()`` unless the App is gone (Panel's onload callbacks are kept by document)."""
    app = ref()
    if app is not None:
        getattr(app, method)()


__all__ = ["App"]
