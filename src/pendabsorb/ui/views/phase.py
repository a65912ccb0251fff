"""Phase portraits (φ, φ′) and (u − u_s, u′), drawn from the time histories' ``run`` source."""

from __future__ import annotations

import panel as pn

from ..text import bokeh_pane
from .figures import FULL_COLOR, MST_COLOR, fig, lean, legend


class PhasePortraits(pn.viewable.Viewer):
    """Both phase portraits; built on first use (below the first screen), sharing ``run``."""

    def __init__(self, run, like):
        super().__init__()
        self._run, self._like = run, like
        self._figs = None

    @property
    def figures(self) -> tuple:
        if self._figs is None:
            src = self._run
            pp1 = fig("Phase portrait of the pendulum (φ, φ′)", "φ (rad)", "φ′ (rad/s)")
            r1 = pp1.line("phi", "dphi", source=src, color=FULL_COLOR, line_width=1, alpha=0.8)
            r2 = pp1.line("phi_m", "dphi_m", source=src, color=MST_COLOR, line_width=1, alpha=0.8,
                          line_dash="dashed")
            legend(pp1, [("numerical", [r1]), ("multiple scales", [r2])])
            pp2 = fig("Phase portrait of the absorber (u − u_s, u′)", "u − u_s (m)", "u′ (m/s)")
            r1 = pp2.line("v", "dv", source=src, color=FULL_COLOR, line_width=1, alpha=0.8)
            r2 = pp2.line("v_m", "dv_m", source=src, color=MST_COLOR, line_width=1, alpha=0.8,
                          line_dash="dashed")
            legend(pp2, [("numerical", [r1]), ("multiple scales", [r2])])
            for f in (pp1, pp2):
                lean(f, like=self._like)
            self._figs = (pp1, pp2)
        return self._figs

    def __panel__(self):
        pp1, pp2 = self.figures
        return pn.Row(bokeh_pane(pp1), bokeh_pane(pp2), sizing_mode="stretch_width")
