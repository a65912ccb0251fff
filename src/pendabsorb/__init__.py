"""pendabsorb: an elliptic-pivot pendulum with a sliding nonlinear tuned absorber.

Public API: :class:`Parameters`, :func:`simulate` and the result types.
"""

from .errors import ParameterError, PendabsorbError
from .integrate import SimulationOptions, Trajectory, simulate
from .parameters import MODEL_NOTES, MODELS, Parameters, Reduced, Scaled

__all__ = ["MODELS", "MODEL_NOTES", "ParameterError", "PendabsorbError", "Parameters", "Reduced", "Scaled"]
__all__ += ["SimulationOptions", "Trajectory", "simulate"]
__version__ = "0.1.0"
