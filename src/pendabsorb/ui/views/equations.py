"""The modulation equations and the stability conditions, as KaTeX (the LaTeX job runs in the
service's helper pool; this view only shows its answer)."""

from __future__ import annotations

import panel as pn

from ... import service as svc
from ..text import EQUATIONS_FAILED, in_words, set_text

LINEAR_NO_EQUATIONS = r"$$\text{No modulation equations: the linear model has no nonlinear terms.}$$"


class Equations(pn.viewable.Viewer):
    """The modulation equations of one (model, resonance set), remembered per session."""

    def __init__(self):
        super().__init__()
        self.latex = pn.pane.LaTeX("", css_classes=["equations"], sizing_mode="stretch_width",
                                   styles={"font-size": "12px", "overflow-x": "auto", "max-width": "100%"})
        self.cache: dict = {}  # one entry per (model, resonance set): bounded by the menus

    def __panel__(self):
        return self.latex

    def show_linear(self) -> None:
        set_text(self.latex, LINEAR_NO_EQUATIONS)

    def show(self, parts) -> None:
        """Show KaTeX blocks ``parts`` (an exception: the failure sentence), then Routh–Hurwitz."""
        if isinstance(parts, Exception):
            in_words(parts)  # logged
            parts = [EQUATIONS_FAILED]
        rh = svc.routh_hurwitz_latex(4)
        set_text(self.latex, "\n\n".join(parts) + "\n\nStability of a steady state (Routh–Hurwitz conditions "
                 f"on the characteristic polynomial of the Jacobian): $${rh}$$")
