"""Multiple scales, to order 3, 4 or 5, for the elliptic-pivot pendulum with a sliding absorber.

Public API: :func:`solve` (time solution), :func:`modulate` (its slow flow, solved once, for a
consumer that evaluates the series chunk by chunk), :func:`modulation_equations` (LaTeX/text),
:func:`steady_states`, :func:`resonance_curve` (every branch, branch points labelled),
:func:`bifurcation_diagram`, :func:`convergence` (error against the full equations per order),
:data:`RESONANCES`, and the validity rules (:mod:`validity`: :class:`Finding`,
:data:`AMPLITUDE_RANGE`; docs/physics.md §6).  Every entry point takes ``order=`` (3, 4, 5) and
``ordering=`` (e.g. ``{"c2": 1}``; docs/physics.md §4).  The modules behind this face are
private; docs/engine.md describes the pipeline.
This package imports numpy, scipy, numba and sympy only (sympy only when deriving).
"""

from .convergence import Convergence, ConvergenceRow, convergence
from .curve_result import ResonanceBranch, ResonanceCurve
from .curves import bifurcation_diagram, resonance_curve
from .equations import ModulationEquations, modulation_equations
from .sets import RESONANCES
from .solution import Modulation, MSTSolution, modulate, solve
from .steady import SteadyState, steady_states
from .validity import AMPLITUDE_RANGE, Finding

__all__ = ["AMPLITUDE_RANGE", "RESONANCES", "Convergence", "ConvergenceRow", "Finding", "Modulation",
           "ModulationEquations", "MSTSolution", "ResonanceBranch", "ResonanceCurve", "SteadyState",
           "bifurcation_diagram", "convergence", "modulate", "modulation_equations", "resonance_curve", "solve",
           "steady_states"]
