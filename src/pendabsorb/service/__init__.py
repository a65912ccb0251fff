"""The dashboard's service: the only path from the page to a computation (docs/architecture.md).

One public face over private modules:

* :mod:`~pendabsorb.service.runs` -- :class:`RunRequest` in, :class:`Chunk` objects out of a
  :class:`Job` of the per-session :class:`SimulationService` (chunking, the cache, cancellation
  by generation, the compute budget); each run's numerical part is a resumable
  :func:`pendabsorb.integrate.stepper`, its MST part :mod:`~pendabsorb.service.mst`, its
  locked-absorber part :mod:`~pendabsorb.service.locked`;
* :mod:`~pendabsorb.service.curves` -- the MST resonance curve and the modulation equations'
  LaTeX as jobs with the same cache, cancellation, budget and error path;
* :mod:`~pendabsorb.service.workers` -- the helper processes those jobs run in;
* :mod:`~pendabsorb.service.derived` -- envelopes, detunings and the validity findings of a run
  (rules of :mod:`pendabsorb.perturbation.validity`);
* :mod:`~pendabsorb.service.limits` -- the operator's caps and the compute budget;
  :mod:`~pendabsorb.service.distributed` -- maps over a Dask cluster.

This package imports numpy/scipy/numba and the pendabsorb core only -- never panel or bokeh.
"""

from __future__ import annotations

from ..errors import ParameterError
from . import limits
from .curves import routh_hurwitz_latex
from .derived import detunings, envelope, hat_warnings, page_findings
from .locked import locked_response
from .runs import Chunk, Job, RunRequest, RunResult, ServiceOptions, SimulationService

# the combined resonance sets the page offers beside the engine's single ones (docs/physics.md §5)
PAGE_COMBINED_RESONANCES = ("primary,internal-1to1", "primary,internal-2to1", "pivot-absorber,internal-2to1")


def resonance_names() -> tuple[str, ...]:
    """The resonance sets the page offers: the engine's single sets, then the combined ones."""
    from ..perturbation import RESONANCES

    names = tuple(RESONANCES)
    return names + tuple(n for n in PAGE_COMBINED_RESONANCES if n not in names)


__all__ = ["PAGE_COMBINED_RESONANCES", "Chunk", "Job", "ParameterError", "RunRequest", "RunResult", "ServiceOptions",
           "SimulationService", "detunings", "envelope", "hat_warnings", "limits", "locked_response", "page_findings",
           "resonance_names", "routh_hurwitz_latex"]
