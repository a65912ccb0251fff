"""The Poincaré section and spectrum card of the full-equation views (collapsed until opened).

Whenever the trajectory is recomputed (and when ``periods`` or ``skip`` change) while the card is
open, :func:`pendabsorb.service.fullcurves.section` samples the run once per forcing period,
says in words what the section shows and gives the run's spectrum (docs/physics.md §7,
docs/user-guide.md, the dashboard); the card updates its two ColumnDataSources in place.
"""

from __future__ import annotations

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, Legend, Range1d, Span
from panel.viewable import Viewer

from .. import widgets as undebounced
from .figures import fig, lean

PHI_COLOR = "#1f77b4"  # the page's colour of phi
U_COLOR = "#ff7f0e"    # ... and of u


class PoincareCard(Viewer):
    """The card: (φ, φ′) and (u − u_s, u′) at t = kT, the verdict in words, the run's spectrum.

    Parameters
    ----------
    opts : FullOptions
        Its ``periods`` and ``skip`` are this card's controls.
    runner : pendabsorb.service.fullcurves.Runner
        Where the section is computed.
    post, hold : callable
        ``post(fn, *args)`` runs ``fn`` on the document's thread; ``hold()`` batches updates.
    like : bokeh figure
        A figure of the same session whose shared helper models the card's figures reuse.
    counts : dict
        The session's counters; ``sections`` and ``spectra`` are counted here.

    Attributes
    ----------
    section, spec : ColumnDataSource
        ``k, phi, dphi, v, dv`` (v = u - u_s) and ``omega, phi, u``.
    panel : pn.Card
    """

    def __init__(self, opts, runner, post, hold, like=None, counts=None):
        super().__init__()
        self.opts, self.runner, self._post, self._hold, self._like = opts, runner, post, hold, like
        self.counts = counts if counts is not None else {"sections": 0, "spectra": 0}
        self._gen = 0
        self._args = None
        self.section = ColumnDataSource({k: np.zeros(0) for k in ("k", "phi", "dphi", "v", "dv")}, name="poincare")
        self.spec = ColumnDataSource({k: np.zeros(0) for k in ("omega", "phi", "u")}, name="spectrum")
        self.opts.param.watch(lambda e: self._recompute(), ["periods", "skip"])
        # collapsed and empty until opened: its figures are built then, so a page load has three
        # figures fewer to build, send and lay out, and no run integrates a section nobody looks at
        self.panel = pn.Card(title="Poincaré section and spectrum (full equations)", collapsed=True,
                             sizing_mode="stretch_width", header_background="#eef3f8", css_classes=["poincare-card"])
        self.panel.param.watch(self._on_card, ["collapsed"])

    def __panel__(self):
        return self.panel

    def _on_card(self, event):
        if event.new:
            return
        if not self.panel.objects:
            self.panel.objects = self._build_body()
        self._recompute()

    def _build_body(self) -> list:
        self.fig_sec_phi = fig("Poincaré section of the pendulum: (φ, φ′) at t = kT", "φ (rad)", "φ′ (rad/s)",
                               height=280)
        self.fig_sec_phi.scatter("phi", "dphi", source=self.section, size=4, color=PHI_COLOR, alpha=0.7)
        self.fig_sec_u = fig("Poincaré section of the absorber: (u − u_s, u′) at t = kT", "u − u_s (m)",
                             "u′ (m/s)", height=280)
        self.fig_sec_u.scatter("v", "dv", source=self.section, size=4, color=U_COLOR, alpha=0.7)
        self.fig_spec = fig("Amplitude spectrum of the run (Hann window)", "ω (rad/s)",
                            "amplitude (rad for φ, m for u)", y_axis_type="log", x_range=Range1d(0, 10), height=280)
        r1 = self.fig_spec.line("omega", "phi", source=self.spec, color=PHI_COLOR, line_width=1.3)
        r2 = self.fig_spec.line("omega", "u", source=self.spec, color=U_COLOR, line_width=1.3)
        self.fig_spec.add_layout(Legend(items=[("φ", [r1]), ("u", [r2])], location="top_right",
                                        label_text_font_size="11px", background_fill_alpha=0.6))
        span = lambda color, dash: Span(location=0.0, dimension="height", line_color=color, line_dash=dash,
                                        line_width=1.5, visible=False)
        self.marks = {"Omega1": span("#d62728", "dashed"), "Omega": span("#9467bd", "dashed"),
                      "omega1": span("#2ca02c", "dotted"), "omega2": span("#7f7f7f", "dotted")}
        for s in self.marks.values():
            self.fig_spec.add_layout(s)
        for f in (self.fig_sec_phi, self.fig_sec_u, self.fig_spec):
            lean(f, like=self._like)
        o = self.opts
        self.w_periods = undebounced.IntInput.from_param(o.param.periods, css_classes=["ctl-sec-periods"], width=120)
        self.w_skip = undebounced.IntInput.from_param(o.param.skip, css_classes=["ctl-sec-skip"], width=120)
        self.kind = pn.pane.Markdown("", css_classes=["section-kind"], styles={"font-size": "13px"},
                                     sizing_mode="stretch_width")
        caption = pn.pane.Markdown(
            "Stroboscopic section: the state sampled once per forcing period T from the run's initial state. "
            "One point: a periodic response; a closed curve: quasi-periodic; a spiral: a decaying transient. "
            "Spectrum of the whole run: red dashed Ω₁ (torque), purple dashed Ω (pivot), green dotted ω₁ and "
            "grey dotted ω₂ (linear natural frequencies of the model).", styles={"font-size": "12px"},
            sizing_mode="stretch_width")
        bk = lambda f: pn.pane.Bokeh(f, sizing_mode="stretch_width")
        return [pn.Row(self.w_periods, self.w_skip, self.kind, sizing_mode="stretch_width"),
                pn.Row(bk(self.fig_sec_phi), bk(self.fig_sec_u), bk(self.fig_spec), sizing_mode="stretch_width"),
                caption]

    def trajectory_changed(self, params, model, full: dict) -> None:
        """A run finished; ``full`` holds ``t, phi, u`` (uniform samples) of the full equations."""
        self._args = (params, model, full)
        self._recompute()

    def _recompute(self):
        if self._args is None or self.panel.collapsed:
            return
        self._gen += 1
        gen = self._gen
        params, model, full = self._args
        self.runner.section(lambda out: self._post(self._apply, gen, params, model, out), params, model, full,
                            int(self.opts.periods), int(self.opts.skip))

    def _apply(self, gen, params, model, out):
        if gen != self._gen:
            return  # a newer section is on its way
        if isinstance(out, Exception):
            self.kind.object = f"**Section not available:** {out}"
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
                self.kind.object = f"**Section:** {out['kind']}."
            else:
                self.kind.object = (f"**Section ({len(out['section']['k'])} points, T = {out['period']:.5g} s):** "
                                    f"{out['kind']}{out['note']}")
