"""Display of a derived case: modulation equations and Routh-Hurwitz conditions (LaTeX, text)."""

from __future__ import annotations

from dataclasses import dataclass

from .cases import get_case


@dataclass(frozen=True)
class ModulationEquations:
    """The derived equations of one model and resonance set (strings only, no sympy needed)."""

    model: str
    resonance: str
    latex_blocks: dict
    text_lines: list
    k_names: list
    k_exprs: list

    def latex(self) -> str:
        """Expanded equations, complex and polar modulation equations, definitions, Routh-Hurwitz."""
        parts = []
        for title, key in (("Scaled equations", "expansion"), ("Modulation equations", "modulation"),
                           ("Definitions", "definitions"), ("Stability (Routh-Hurwitz)", "routh_hurwitz")):
            parts.append(f"% {title}")
            parts.extend(r"\[" + ln + r"\]" for ln in self.latex_blocks.get(key, []))
        return "\n".join(parts)

    def text(self) -> str:
        lines = [f"model {self.model}, resonance {self.resonance}"] + list(self.text_lines)
        lines.append("coefficients:")
        lines += [f"  {n} = {e}" for n, e in zip(self.k_names, self.k_exprs)]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"model": self.model, "resonance": self.resonance, "latex": self.latex_blocks,
                "text": list(self.text_lines), "coefficients": dict(zip(self.k_names, self.k_exprs))}


def modulation_equations(model: str = "centered", resonance: str = "primary", ordering=None,
                         order: int = 3) -> ModulationEquations:
    """The modulation equations of ``model`` under ``resonance`` (from the cached derivation).

    ``ordering`` (e.g. ``{"c2": 1}``): eps exponents of c1, c2, f, a, b, as in :func:`resonance_curve`.
    """
    c = get_case(model, resonance, ordering, order)
    return ModulationEquations(c.model, c.resonance, dict(c.LATEX), list(c.TEXT), list(c.K_NAMES), list(c.K_EXPRS))
