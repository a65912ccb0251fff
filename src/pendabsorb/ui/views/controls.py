"""The controls column: preset, model and resonance menus, the entry forms, the numeric controls
(each built on first use), the time window, and the "Share and export" card."""

from __future__ import annotations

import html
import math
from functools import partial

import panel as pn

from ...errors import ParameterError
from ...model.presets import PRESETS
from .. import widgets as undebounced
from ..state import PHYSICAL, SCALED, doc, label, page_range, short
from ..text import Text, set_text, trace

MECHANISM = ("M", "m", "ell", "ell0", "k1", "k2")
# the orderings are docs/physics.md §4's (default c_j = eps^2 c_j_hat); the precomputed cases docs/engine.md's
CASE_HELP = ("The multiple-scales solution's order N (corrections to O(ε^(N−1))) and the power of ε each damping "
             "is scaled by: ε² is the default; ε suits a damping far from O(1), e.g. ĉ₂ = 20 at "
             "ε². Every combination can be chosen; one that is not precomputed is refused, not derived (that takes "
             "seconds to minutes): the page then shows no perturbation solution and says why.")
N_EFFECTS = 5  # SCALED / PHYSICAL: damping, forcing and ellipse first, then the initial state


class LazyWidgets(dict):
    """``name -> widget``, each built on first access by ``make(name)``."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, name):
        w = self[name] = self._make(name)
        return w


class Controls(pn.viewable.Viewer):
    """Every control of one session, bound to ``store.state`` both ways.

    ``on_refused(exc)`` shows a value the page refuses (a :class:`ParameterError`).
    """

    def __init__(self, store, downloads, preset_note, model_note, other_form, on_refused):
        super().__init__()
        self._store, self._on_refused = store, on_refused
        st = store.state
        # numeric sliders are built on first use: the inactive entry form and the collapsed
        # "Mechanism" card stay out of the page until shown, so a session starts with about
        # half the sliders (each ~10 Bokeh models) -- a lighter page to build, send and lay out
        self.widgets = LazyWidgets(self._make_slider)
        self.w_preset = undebounced.Select(label="preset", options=list(PRESETS) + ["custom"], value=st.preset,
                                           description="named parameter set, tuned to the chosen model",
                                           css_classes=["ctl-preset"])
        self.w_preset.param.watch(store.in_document(self._on_preset_widget), ["value"])
        self.w_model = undebounced.Select.from_param(st.param.model, label="model (equation set)",
                                                     css_classes=["ctl-model"])
        self.w_resonance = undebounced.Select.from_param(st.param.resonance, label="resonance set (multiple scales)",
                                                         css_classes=["ctl-resonance"])
        self.w_entry = undebounced.RadioButtonGroup.from_param(st.param.entry, color="primary",
                                                               variant="outline", css_classes=["ctl-entry"])
        self.w_locked = undebounced.Checkbox.from_param(st.param.locked, css_classes=["ctl-locked"])
        self.w_vary = undebounced.Select.from_param(st.param.vary, css_classes=["ctl-vary"])
        # the multiple-scales case (docs/physics.md §4): order and ordering of the damping
        self.w_order = undebounced.RadioButtonGroup.from_param(st.param.order, css_classes=["ctl-order"])
        self.w_c1_order = undebounced.RadioButtonGroup.from_param(st.param.c1_order, css_classes=["ctl-c1-order"])
        self.w_c2_order = undebounced.RadioButtonGroup.from_param(st.param.c2_order, css_classes=["ctl-c2-order"])
        self.case_note = Text("case-note", styles={"font-size": "12px"}, margin=(5, 10))
        self._layout = self._build(downloads, preset_note, model_note, other_form)

    def __panel__(self):
        return self._layout

    def _make_slider(self, name):
        st = self._store.state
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

    def _widget_to_state(self, name, event):
        if event.new is None:
            return
        w, v = self.widgets[name], event.new
        if not (isinstance(v, (int, float)) and math.isfinite(v) and w.start <= v <= w.end):
            # the control refuses such a number itself; one sent by other means changes nothing either
            kind = "a whole number" if name == "points" else "a number"
            self._on_refused(ParameterError(name, v, f"{kind} from {short(w.start)} to {short(w.end)}"))
            with self._store.guarded():
                w.value = getattr(self._store.state, name)
            return
        trace(f"widget {name}")
        setattr(self._store.state, name, event.new)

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

    def show_case(self, why: str) -> None:
        """The Advanced card's note: ``why`` the chosen case is refused, or that it is precomputed."""
        st = self._store.state
        text = html.escape(why) if why else (
            f"order {st.order}" + "".join(f", {k} at ε" for k, _e in st.ordering()) + ": precomputed, used at once.")
        set_text(self.case_note, ("<b>Not used:</b> " if why else "") + text)

    def _on_preset_widget(self, event):
        if self._store.guard:
            return
        self._store.load_preset(event.new)

    def show_preset(self, name: str) -> None:
        """The preset menu shows ``name`` (set by the page, not a choice to act on)."""
        with self._store.guarded():
            self.w_preset.value = name

    def _show_lazy(self, column, names):
        if not column.objects:
            column.objects = [self.widgets[k] for k in names]

    def show_entry_form(self):
        """Show the active entry form; build its rows on first use: its small effects, and its
        initial state once the "Initial state" card is opened (collapsed at start: ~40 Bokeh models
        fewer to build, send and lay out in every new session; the other-form text shows those
        values meanwhile)."""
        scaled = self._store.state.entry == "scaled"
        self._scaled_col.visible = self._scaled_init.visible = scaled
        self._physical_col.visible = self._physical_init.visible = not scaled
        names = SCALED if scaled else PHYSICAL
        self._show_lazy(self._scaled_col if scaled else self._physical_col, names[:N_EFFECTS])
        if not self._initial_card.collapsed:
            self._show_lazy(self._scaled_init if scaled else self._physical_init, names[N_EFFECTS:])

    def _build(self, downloads, preset_note, model_note, other_form):
        w = self.widgets
        card = lambda title, *objs, **kw: pn.Card(*objs, title=title, sizing_mode="stretch_width",
                                                  header_background="#eef3f8", **kw)
        scaled = self._store.state.entry == "scaled"
        self._scaled_col = pn.Column(sizing_mode="stretch_width")
        self._physical_col = pn.Column(sizing_mode="stretch_width")
        self._scaled_init = pn.Column(sizing_mode="stretch_width", visible=scaled)
        self._physical_init = pn.Column(sizing_mode="stretch_width", visible=not scaled)
        self._initial_card = card("3. Initial state", self._scaled_init, self._physical_init, collapsed=True,
                                  css_classes=["card-initial"])
        self._initial_card.param.watch(lambda e: e.new or self.show_entry_form(), ["collapsed"])
        self.show_entry_form()
        self._mechanism = pn.Column(sizing_mode="stretch_width")
        mechanism = card("5. Mechanism", self._mechanism, collapsed=True, css_classes=["card-mechanism"])
        mechanism.param.watch(lambda e: e.new or self._show_lazy(self._mechanism, MECHANISM), ["collapsed"])
        return pn.Column(
            card("1. Start from a preset", self.w_preset, preset_note, self.w_model, model_note,
                 self.w_resonance),
            card("2. Small effects", self.w_entry, w["eps"], self._scaled_col, self._physical_col, other_form),
            self._initial_card,
            card("4. Forcing frequencies", w["Omega1"], w["Omega"]),
            mechanism,
            card("6. Time window", w["t_end"], w["points"], self.w_locked),
            card("Advanced: order and ordering", Text("case-help", styles={"font-size": "12px"}, margin=(5, 10),
                                                      text=CASE_HELP),
                 Text("case-label", margin=(0, 10), text="order of the expansion"), self.w_order,
                 Text("case-label", margin=(0, 10), text="ordering of damping c₁"), self.w_c1_order,
                 Text("case-label", margin=(0, 10), text="ordering of damping c₂"), self.w_c2_order,
                 self.case_note, collapsed=True, css_classes=["card-advanced"]),
            card("Share and export", Text("share-note", styles={"font-size": "12px"}, margin=(5, 10),
                                          text="The page address holds the full state: copy it to share."),
                 downloads.dl_csv, downloads.dl_json, downloads.dl_png),
            width=330, scroll=False,
        )
