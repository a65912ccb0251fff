"""The first screen's figures: φ(t) and u(t) − u_s, their difference, the amplitudes.

Source ``run``: one row per sample: ``t``; numerical ``phi, dphi, v, dv`` (v = u - u_s, the
absorber's offset from static equilibrium, comparable across models); MST ``phi_m, dphi_m, v_m,
dv_m``; differences ``phi_e, v_e``; numerical envelopes ``env1, env2`` and MST amplitudes ``A1,
A2`` (physical units); locked-absorber ``phi_l, v_l``.  The phase portraits draw from it too.
"""

from __future__ import annotations

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, Span

from ... import service as svc
from ..text import bokeh_pane
from .figures import ERR_COLOR, FULL_COLOR, LOCK_COLOR, MST_COLOR, PLOT_DTYPE, RUN_COLUMNS, empty_run, fig, lean, legend


def run_columns(req, chunk) -> dict:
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


class TimeHistories(pn.viewable.Viewer):
    """The four time figures of one session, drawn from its ``run`` source."""

    def __init__(self):
        super().__init__()
        self.run = ColumnDataSource(empty_run(), name="run")
        src = self.run
        cursor = dict(location=0.0, dimension="height", line_color="#2ca02c", line_width=1.5, line_dash="dotted")
        self.cursors = [Span(**cursor) for _ in range(4)]

        self.fig_phi = fig("Pendulum angle φ(t): numerical (blue) vs multiple scales (orange)", "t (s)", "φ (rad)")
        r1 = self.fig_phi.line("t", "phi", source=src, color=FULL_COLOR, line_width=1.4)
        r2 = self.fig_phi.line("t", "phi_m", source=src, color=MST_COLOR, line_width=1.4, line_dash="dashed")
        r3 = self.fig_phi.line("t", "phi_l", source=src, color=LOCK_COLOR, line_width=1.2, alpha=0.8)
        legend(self.fig_phi, [("numerical", [r1]), ("multiple scales", [r2]), ("absorber locked", [r3])])
        self.locked_renderers = [r3]

        self.fig_u = fig("Absorber offset u(t) − u_s: numerical vs multiple scales", "t (s)", "u − u_s (m)",
                         x_range=self.fig_phi.x_range)
        r1 = self.fig_u.line("t", "v", source=src, color=FULL_COLOR, line_width=1.4)
        r2 = self.fig_u.line("t", "v_m", source=src, color=MST_COLOR, line_width=1.4, line_dash="dashed")
        r3 = self.fig_u.line("t", "v_l", source=src, color=LOCK_COLOR, line_width=1.2, alpha=0.8)
        legend(self.fig_u, [("numerical", [r1]), ("multiple scales", [r2]), ("absorber locked", [r3])])
        self.locked_renderers.append(r3)

        self.fig_err = fig("Difference numerical − multiple scales", "t (s)", "difference (rad or m)",
                           x_range=self.fig_phi.x_range)
        r1 = self.fig_err.line("t", "phi_e", source=src, color=ERR_COLOR, line_width=1.2)
        r2 = self.fig_err.line("t", "v_e", source=src, color="#9467bd", line_width=1.2)
        legend(self.fig_err, [("φ error (rad)", [r1]), ("u error (m)", [r2])])

        self.fig_amp = fig("Amplitudes: MST a₁, a₂ (scaled back to φ, u) vs envelope of the numerical solution",
                           "t (s)", "amplitude (rad or m)", x_range=self.fig_phi.x_range)
        r1 = self.fig_amp.line("t", "env1", source=src, color=FULL_COLOR, line_width=1.2)
        r2 = self.fig_amp.line("t", "A1", source=src, color=MST_COLOR, line_width=2, line_dash="dashed")
        r3 = self.fig_amp.line("t", "env2", source=src, color="#17becf", line_width=1.2)
        r4 = self.fig_amp.line("t", "A2", source=src, color="#bcbd22", line_width=2, line_dash="dashed")
        legend(self.fig_amp, [("φ envelope", [r1]), ("ε a₁", [r2]), ("u envelope", [r3]), ("ε a₂", [r4])])

        for f, c in zip((self.fig_phi, self.fig_u, self.fig_err, self.fig_amp), self.cursors):
            f.add_layout(c)

        self.time_figures = [self.fig_phi, self.fig_u, self.fig_err, self.fig_amp]
        for f in self.time_figures:
            lean(f, like=self.fig_phi)
        self._layout = pn.Column(
            pn.Row(bokeh_pane(self.fig_phi), bokeh_pane(self.fig_u), sizing_mode="stretch_width"),
            pn.Row(bokeh_pane(self.fig_err), bokeh_pane(self.fig_amp), sizing_mode="stretch_width"),
            sizing_mode="stretch_width")

    def __panel__(self):
        return self._layout

    def apply_chunk(self, req, chunk, doc) -> None:
        """Show ``chunk`` of the run ``req``: the first replaces the data, later ones stream."""
        data = run_columns(req, chunk)
        with pn.io.hold(doc):
            if chunk.index == 0:
                self.run.data = data
            else:
                self.run.stream(data)

    def show_locked(self, locked: bool) -> None:
        for r in self.locked_renderers:
            r.visible = bool(locked)

    def overlay_locked(self, req, t) -> None:
        """Patch the locked-absorber columns of the run on screen (sampled at ``t``) in place."""
        if len(self.run.data["t"]) != len(t):
            return
        rows = svc.locked_response(req.params, req.model, t)
        us = req.params.u_s(req.model)
        self.run.patch({"phi_l": [(slice(None), rows[:, 0].astype(PLOT_DTYPE))],
                        "v_l": [(slice(None), (rows[:, 2] - us).astype(PLOT_DTYPE))]})

    def set_cursor(self, t: float) -> None:
        for c in self.cursors:
            c.location = t
