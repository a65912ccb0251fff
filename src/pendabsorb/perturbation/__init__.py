"""Third-order multiple scales for the elliptic-pivot pendulum with a sliding absorber.

Public API: :func:`solve` (time solution), :func:`modulate` (its slow flow, solved once, for a
consumer that evaluates the series chunk by chunk), :func:`modulation_equations` (LaTeX/text),
:func:`steady_states`, :func:`resonance_curve` (every branch, branch points labelled),
:func:`bifurcation_diagram`, :func:`convergence` (error against the full equations per order),
:data:`RESONANCES`.  Every entry point takes ``order=`` (3, 4, 5) and ``ordering=`` (e.g.
``{"c2": 1}``).
This package imports numpy, scipy, numba and sympy only (sympy only when deriving).
"""

from .sets import RESONANCES
from .solution import Modulation, MSTSolution, modulate, solve

__all__ = ["RESONANCES", "MSTSolution", "Modulation", "modulate", "solve"]
from .steady import (  # noqa: E402
    ResonanceBranch,
    ResonanceCurve,
    SteadyState,
    bifurcation_diagram,
    resonance_curve,
    steady_states,
)

__all__ += ["AMPLITUDE_RANGE", "ResonanceBranch", "ResonanceCurve", "SteadyState", "bifurcation_diagram",
            "resonance_curve", "steady_states"]
from .validity import AMPLITUDE_RANGE, Finding  # noqa: E402

__all__ += ["Finding"]
from .equations import ModulationEquations, modulation_equations  # noqa: E402

__all__ += ["ModulationEquations", "modulation_equations"]
from .convergence import Convergence, ConvergenceRow, convergence  # noqa: E402

__all__ += ["Convergence", "ConvergenceRow", "convergence"]
