"""'Watch it converge': the table of the multiple-scales error against the full equations at
orders 3, 4, 5 on the page's values (docs/physics.md §4), computed when asked (a button)."""

from __future__ import annotations

import html
import math

import panel as pn

from ..text import TABLE_CSS, Text, html_table, set_text

HEAD = ("order", "max |Δφ| (rad)", "relative", "max |Δu| (m)", "relative", "steady φ amplitude (rad)",
        "steady relative error", "case")
INTRO = ("The perturbation series on this run, order by order: the largest gap to the full equations over the "
         "time window (ten periods of ω₁, from the page's initial state) and the steady amplitude of φ against "
         "the settled full equations. The same table as `pendabsorb convergence` with the page's values.")


def _g(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}e}" if math.isfinite(x) else "—"


class ConvergenceView(pn.viewable.Viewer):
    """A button, a status line and the table; ``on_compute()`` is called on a click."""

    def __init__(self, on_compute):
        super().__init__()
        self.button = pn.widgets.Button(label="compute orders 3, 4, 5", color="primary",
                                        css_classes=["ctl-convergence"])
        self.button.on_click(lambda _e: on_compute())
        self.status = Text("convergence-status", styles={"font-size": "12px"}, margin=(5, 10),
                           text="Not computed yet: press the button (a few seconds).")
        self.table = Text("convergence-table", stylesheets=[TABLE_CSS], sizing_mode="stretch_width")
        self._layout = pn.Column(pn.pane.Markdown("### Watch it converge", margin=(0, 10)),
                                 Text("convergence-intro", styles={"font-size": "12px"}, margin=(0, 10), text=INTRO),
                                 self.button, self.status, self.table, sizing_mode="stretch_width")

    def __panel__(self):
        return self._layout

    def show_status(self, text: str) -> None:
        set_text(self.status, html.escape(text))

    def show(self, table, note: str = "") -> None:
        """The rows of a :class:`pendabsorb.perturbation.Convergence` (``note``: orders left out)."""
        rows = [(r.order, _g(r.phi_error), _g(r.phi_error_rel, 2), _g(r.u_error), _g(r.u_error_rel, 2),
                 f"{r.steady_phi_amp:.6g}" if math.isfinite(r.steady_phi_amp) else "—", _g(r.steady_error_rel, 2),
                 r.source) for r in table.rows]
        settled = "" if table.full_settled else " (not settled)"
        full = (f"; full equations' steady φ amplitude {table.full_phi_amp:.6g} rad{settled}"
                if math.isfinite(table.full_phi_amp) else "")
        self.show_status(f"{table.model}, {table.resonance}, ε = {table.eps:g}, window 0…{table.t_end:.4g} s{full}."
                         + (f" {note}" if note else ""))
        set_text(self.table, html_table(HEAD, rows))

    def clear(self, text: str) -> None:
        self.show_status(text)
        set_text(self.table, "")
