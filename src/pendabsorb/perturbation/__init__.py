"""Third-order multiple scales for the elliptic-pivot pendulum with a sliding absorber.

Public API: :func:`solve` (time solution), :func:`modulation_equations` (LaTeX/text),
:func:`steady_states`, :func:`resonance_curve`, :data:`RESONANCES`.
This package imports numpy, scipy, numba and sympy only (sympy only when deriving).
"""

from .sets import RESONANCES
from .solution import MSTSolution, solve

__all__ = ["RESONANCES", "MSTSolution", "solve"]
