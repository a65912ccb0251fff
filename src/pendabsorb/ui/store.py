"""The session's data store: the controls' state, what the plots show, and the page address.

Panel's "structure a data store" pattern: :class:`DataStore` holds the state of one session --
the controls (:class:`~pendabsorb.ui.state.LabState`), the last valid parameter set, the last
completed run, the resonance curve on screen -- and each view in :mod:`pendabsorb.ui.views` only
draws it; :class:`~pendabsorb.ui.app.App` composes them.  Its panel is the controls column.
"""

from __future__ import annotations

import contextlib
import functools

import panel as pn
from panel.io.state import set_curdoc

from .. import service as svc
from ..errors import ParameterError
from ..model.presets import PRESETS
from ..model.presets import preset as make_preset
from .state import COMMON, FULL_METHODS, FULL_NUMBERS, NUMERIC, PHYSICAL, RUN, SCALED, LabState, parse_url, short
from .state import url_query as state_query
from .text import param_words


class DataStore(pn.viewable.Viewer):
    """One session's state.

    Parameters
    ----------
    doc : bokeh.document.Document or None
        The session's document (changes made from watchers are held on it, see :meth:`in_document`).
    **values
        Initial control values (names of :class:`LabState`).

    Attributes
    ----------
    state : LabState
        The controls.
    service : SimulationService
        The session's runs (cache, generation counter).
    params : Parameters or None
        The last valid parameter set (what the plots show).
    result : RunResult or None
        The last completed run.
    curve : ResonanceCurve or None
        The MST resonance curve on screen.
    counts : dict
        ``recomputes``, ``chunks_applied``, ``stale_dropped``, ``errors``, ``curves`` (tests, bench).
    """

    def __init__(self, doc=None, **values):
        super().__init__()
        self.doc = doc
        self.state = LabState(**values)
        self.service = svc.SimulationService()
        self.params = None
        self.result = None
        self.curve = None
        self.counts = {"recomputes": 0, "chunks_applied": 0, "stale_dropped": 0, "errors": 0, "curves": 0}
        self.compute_seconds: list[float] = []
        self.guard = False
        self.url_full: dict = {}  # the full-equation card's values from the address (card built late)
        self.url_problems: list[str] = []
        self._preset_values_cache: dict = {}
        self.controls = None  # the controls view (App sets it): this store's panel

    def __panel__(self):
        return self.controls

    def in_document(self, fn):
        """``fn`` wrapped to run with this session's document current and its changes held.

        Panel calls a watcher of a browser change outside the document lock; a plain Bokeh change
        there (an axis label, a source's data) raised "_pending_writes should be non-None" in
        Bokeh's server session and was lost.  Under ``pn.io.hold`` the changes are collected and
        sent the way Panel sends its own; inside a locked callback the hold is one batch.
        """
        @functools.wraps(fn)
        def held(*args, **kwargs):
            with set_curdoc(self.doc), pn.io.hold(self.doc):
                return fn(*args, **kwargs)

        return held

    @contextlib.contextmanager
    def guarded(self):
        """Changes made inside are the page's own: the watchers that act on a user's change skip them."""
        old, self.guard = self.guard, True
        try:
            yield
        finally:
            self.guard = old

    def request(self) -> svc.RunRequest:
        """The run the controls ask for (raises ``ParameterError``)."""
        return self.state.request()

    # ---- presets ----------------------------------------------------------------------------
    def preset_values(self, name, model) -> dict:
        key = (name, model)
        if key not in self._preset_values_cache:
            self._preset_values_cache[key] = LabState.values_from(make_preset(name, model, eps=None))
        return self._preset_values_cache[key]

    def load_preset(self, name: str):
        """Set every control from preset ``name`` tuned to the current model (one recompute)."""
        st = self.state
        if name == "custom" or name not in PRESETS:
            st.preset = "custom"
            return
        values = LabState.values_from(make_preset(name, st.model, eps=None))
        values.update(preset=name, resonance=PRESETS[name].resonance if PRESETS[name].resonance in
                      st.param.resonance.objects else st.resonance,
                      vary=PRESETS[name].curve_vary)  # the curve that shows the preset's physics
        st.param.update(**values)

    def retune(self, names: set, events) -> None:
        """After a change of ``names``: the newly active entry form starts from what the plots
        show, and a preset left untouched is re-tuned to a new model's frequencies."""
        st = self.state
        if "entry" in names and self.params is not None:
            with self.guarded():
                st.param.update(**LabState.values_from(self.params))
        if "model" in names and st.preset in PRESETS and self.params is not None:
            old = next(e.old for e in events if e.name == "model")
            try:
                untouched = make_preset(st.preset, old) == self.params
            except ParameterError:
                untouched = False
            if untouched:
                with self.guarded():
                    st.param.update(**LabState.values_from(make_preset(st.preset, st.model)))

    def sync_inactive_form(self, p):
        """Keep the hidden entry form equal to what the plots show (URL, switching forms)."""
        with self.guarded():
            inactive = PHYSICAL if self.state.entry == "scaled" else SCALED
            vals = LabState.values_from(p)
            self.state.param.update(**{k: vals[k] for k in inactive if getattr(self.state, k) != vals[k]})

    # ---- the page address ---------------------------------------------------------------------
    def url_query(self, full_opts=None) -> str:
        """The query (no ``?``) of the address that restores this page: the menus, the run, the
        full-equation card's choices (``full_opts``, its options once built), and every number
        that differs from the preset's own value (a preset's values come back exact, not as 12
        rounded digits)."""
        st = self.state
        full = dict(self.url_full)
        if full_opts is not None:
            codes = {v: k for k, v in FULL_METHODS.items()}
            full = {"full_method": codes.get(full_opts.method, "orbits")}
            full.update({k: getattr(full_opts, name) for k, (name, _rng) in FULL_NUMBERS.items()})
        q = state_query(st, full)
        if st.preset not in PRESETS:
            return q
        try:
            base = self.preset_values(st.preset, st.model)
        except ParameterError:
            return q
        keep = []
        for part in q.split("&"):
            k, _, v = part.partition("=")
            if k in NUMERIC and k in base and short(base[k]) == v:
                continue
            keep.append(part)
        return "&".join(keep)

    def apply_url(self, search: str) -> None:
        """Set the controls from a page address's query (before the page's first run).

        Every valid key is applied; each refused one is named, with what it allows, in
        :attr:`url_problems`.  ``preset=X`` applies preset X whole (tuned to the address's
        model), and explicit keys next to it override its values.  Values of the entry form the
        address does not use are refused with the reason; physical values alone select the
        physical form.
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
                upd.update(self.preset_values(name, model))
                upd["vary"] = PRESETS[name].curve_vary
                if PRESETS[name].resonance in st.param.resonance.objects:
                    upd["resonance"] = PRESETS[name].resonance
            except ParameterError as exc:
                problems.append(f"preset = {name!r} for model {model!r} ({param_words(exc)})")
                name = None
        if name is not None:
            upd["preset"] = name
        for k in ("resonance", "entry", "locked", "vary") + COMMON + SCALED + PHYSICAL + RUN:
            if k in values:
                upd[k] = values[k]
        if "order" in values:
            upd["order"] = values["order"]
        upd.update(values.get("ordering", {}))  # c1_order, c2_order
        self.url_full = {k: values[k] for k in ("full_method",) + tuple(FULL_NUMBERS) if k in values}
        st.param.update(**upd)
        try:
            st.request()
        except ParameterError as exc:  # each value in its range, but not together: keep the defaults
            st.param.update(**before)
            problems.append(f"the address's values taken together ({param_words(exc)}); the page shows its defaults")
        self.url_problems = problems
