"""The MST resonance curve and the modulation equations of the page: asked of the service
(:class:`~pendabsorb.service.curves.CurveService`: cached, cancellable, in helper processes) and
shown in the resonance and equations views when the answer comes."""

from __future__ import annotations

import html

import numpy as np
import panel as pn

from ..errors import ParameterError
from ..service.curves import CurveRequest, CurveService, LatexRequest
from .fullcurves import Target
from .text import CURVE_FAILED, LINEAR_NO_MST, UNFORCED_NO_CURVE, in_words, trace
from .views.resonance import curve_range

CURVES_KEPT = 6  # resonance curves remembered per session (going back and forth between values)


class MstCurves:
    """The session's MST curve and equations: requests to the service, answers to the views.

    Parameters
    ----------
    store : DataStore
    runner : Runner
        Answers from the helper processes are applied on the event loop through it.
    resonance, equations : ResonanceView, Equations
    full : callable
        ``full() -> FullCurves``: the full-equation overlay (told when the target or the curve changes).
    """

    def __init__(self, store, runner, resonance, equations, full):
        self.store, self.runner, self.resonance, self.equations, self._full = store, runner, resonance, equations, full
        self.service = CurveService(curves_kept=CURVES_KEPT, sync=runner.sync)

    def target(self):
        """The MST curve's problem now on the page (None: no valid parameter set)."""
        p, st = self.store.params, self.store.state
        if p is None:
            return None
        start, stop = curve_range(p, st.vary, st.preset, st.resonance, st.model)
        return Target(p, st.model, st.vary, float(start), float(stop))

    def update_curve(self):
        """Ask for the resonance curve of the page's values; mark the numerical operating point."""
        p, st, view = self.store.params, self.store.state, self.resonance
        if p is None:
            return
        vary = st.vary
        view.set_axis(vary)
        start, stop = curve_range(p, vary, st.preset, st.resonance, st.model)
        self._full().target_changed()
        res = self.store.result
        if res is not None:
            phi = res.full["phi"]
            tail = phi[int(0.75 * len(phi)):]
            amp = float(np.nanmax(np.abs(tail))) if np.any(np.isfinite(tail)) else float("nan")
            view.set_operating(getattr(p, vary), amp)
        try:
            req = CurveRequest(p, st.model, st.resonance, vary, start, stop, order=st.order, ordering=st.ordering())
        except ParameterError as exc:
            view.clear(f"<b>Resonance curve not available:</b> {html.escape(in_words(exc))}")
            return
        if not req.not_applicable() and self.service.cached_curve(req) is None:
            view.curve_msg.object = "Resonance curve: computing steady states…"
        now = self.service.curve(req, lambda out: self.runner.post(self.apply_curve, out))
        if now is not None:
            self.apply_curve(now)

    def apply_curve(self, out):
        """Show the service's answer ``out`` (a CurveResult), in words when there is no curve."""
        trace("curve ready")
        view = self.resonance
        if out.status == "not_applicable":
            view.clear(html.escape(LINEAR_NO_MST if out.message == "linear" else UNFORCED_NO_CURVE))
            return
        if out.curve is None:
            view.clear(f"<b>Resonance curve not available:</b> {html.escape(in_words(out.error))}"
                       if isinstance(out.error, ParameterError) else html.escape(CURVE_FAILED))
            if not isinstance(out.error, ParameterError):
                in_words(out.error or RuntimeError(out.message))  # logged
            return
        if out.request.params != self.store.params:  # a newer parameter set arrived meanwhile: its own curve follows
            return
        self.store.curve = out.curve
        self.store.counts["curves"] += 1
        with pn.io.hold(self.store.doc):
            view.show(out.curve, self.store.doc)
            if out.status == "budget_exceeded":
                view.curve_msg.object += html.escape(out.message)
            self._full().curve_changed()

    def update_latex(self):
        """Ask for the modulation equations of the page's model and resonance set."""
        st = self.store.state
        if st.model == "linear":
            self.equations.show_linear()
            return
        try:
            req = LatexRequest(st.model, st.resonance, st.order, st.ordering())
        except ParameterError as exc:
            self.equations.show(exc)
            return
        now = self.service.latex(req, lambda out: self.runner.post(self.apply_latex, out))
        if now is not None:
            self.apply_latex(now)

    def apply_latex(self, out):
        st = self.store.state
        req = out.request
        if (req.model, req.resonance, req.order, req.ordering) != (st.model, st.resonance, st.order, st.ordering()):
            return
        self.equations.show(out.blocks if out.status == "ok" else out.error or RuntimeError(out.message))

    def cancel(self):
        self.service.cancel()
