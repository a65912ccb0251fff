"""pendabsorb: an elliptic-pivot pendulum with a sliding nonlinear tuned absorber.

Public API: :class:`Parameters`, :func:`simulate` and the result types.

The integrator (and with it numba, ~0.15-0.3 s to import) loads on first use of
:func:`simulate`, :class:`SimulationOptions` or :class:`Trajectory` (PEP 562): the command line
-- ``pendabsorb serve`` above all, whose port should open at once -- starts without it.
"""

from .numba_cache import ensure_writable_cache

# before any module imports numba: with no writable cache directory every cached kernel fails to
# compile ("no locator available"); fall back to a private temporary cache (pendabsorb.numba_cache)
ensure_writable_cache()

from .errors import ParameterError, PendabsorbError  # noqa: E402
from .model.parameters import MODEL_NOTES, MODELS, Parameters, Reduced, Scaled  # noqa: E402

_LAZY = {"SimulationOptions": "integrate", "Trajectory": "integrate", "simulate": "integrate"}

__all__ = ["MODELS", "MODEL_NOTES", "ParameterError", "PendabsorbError", "Parameters", "Reduced", "Scaled"]
__all__ += ["SimulationOptions", "Trajectory", "simulate"]
__version__ = "0.1.0"


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value  # once: later lookups are plain module attributes
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
