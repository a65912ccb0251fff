"""Words about the run: validity of the perturbation solution, the parameters and linear
frequencies, the model's and preset's notes, the other entry form's values.

The validity rules are the service's (docs/physics.md §6); this view only shows their words.
"""

from __future__ import annotations

import html

import panel as pn

from ... import service as svc
from ...model.parameters import MODEL_NOTES, MODELS
from ..text import LINEAR_NO_MST, TABLE_CSS, Text, html_table, set_text

RELIABLE = ("The perturbation solution should be reliable here: hatted values are O(1), "
            "amplitudes are of order ε and the detunings are moderate.")


class Info(pn.viewable.Viewer):
    """Validity alert, parameter tables and the notes next to the controls."""

    def __init__(self):
        super().__init__()
        self.model_note = Text("model-note", styles={"font-size": "12px"}, margin=(0, 10))
        self.preset_note = Text("preset-note", styles={"font-size": "12px"}, margin=(0, 10))
        # the texts rewritten on every move are plain Bokeh Divs (Text), not Panel panes: a pane
        # update re-resolves the pane's whole styling (and markdown-it parsed Markdown) -- ~15 % of
        # a loaded server's CPU per move went there (py-spy, bench/load.py)
        self.other_form = Text("other-form", styles={"font-size": "12px"})
        self.validity = pn.pane.Alert("", alert_type="success", css_classes=["validity"], sizing_mode="stretch_width")
        self.table = Text("info-table", stylesheets=[TABLE_CSS], sizing_mode="stretch_width")

    def panel(self, equations):
        """The info column: validity, the modulation ``equations`` view, the parameter tables."""
        heading = lambda text: pn.pane.Markdown(f"### {text}", margin=(0, 10))
        return pn.Column(heading("Validity of the perturbation solution"), self.validity,
                         heading("Modulation equations and stability"), equations,
                         heading("Parameters and linear frequencies"), self.table, sizing_mode="stretch_width")

    def __panel__(self):
        return pn.Column(self.validity, self.table, sizing_mode="stretch_width")

    def show_notes(self, model: str, preset_note: str) -> None:
        set_text(self.model_note, f"<i>{html.escape(MODEL_NOTES[model])}</i>")
        set_text(self.preset_note, html.escape(preset_note))

    def show_parameters(self, p, model: str, entry: str) -> None:
        """The other entry form's values and the tables of ``p``."""
        s = p.scaled
        if entry == "scaled":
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
        set_text(self.other_form, other)
        set_text(self.table, info_html(p, model))

    def show_validity(self, words: list[str]) -> None:
        """The validity alert: each warning as a bullet, or the all-clear sentence."""
        kind = "warning" if words else "success"
        if self.validity.alert_type != kind:
            self.validity.alert_type = kind
        set_text(self.validity, "\n".join(f"- {w}" for w in words) if words else RELIABLE)


def info_html(p, model) -> str:
    """Tables of the reduced parameters, the linear frequencies of every model and the detunings."""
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
    return (html_table(("reduced parameter (Eq. 5)", "value"), reduced)
            + html_table(("model", "u_s (m)", "ω₁ (rad/s)", "ω₂ (rad/s)"), freqs)
            + html_table(("resonance", "relation", "detuning σ"), detunings))


def validity_words(res, model: str) -> list[str]:
    """The warnings about run ``res`` (empty: the perturbation solution should be reliable).

    The service's findings (the rules of docs/physics.md §6, one threshold each), then what the
    page adds: a numerical solution that stopped early, a perturbation solution that is missing.
    """
    words = [str(f) for f in svc.page_findings(res)]
    if res.status != "ok":
        words.append(f"The numerical solution stopped early: {res.message}.")
    if res.mst is None:
        why = res.mst_message or ""
        words.append(LINEAR_NO_MST if model == "linear" else
                     "The perturbation solution is not available for these values: "
                     + (why.replace(" is not allowed: ", ": allowed is ") if " is not allowed: " in why
                        else "a numerical failure."))
    return words
