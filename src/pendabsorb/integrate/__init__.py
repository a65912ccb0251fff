"""Compiled adaptive DOP853 integrator with 7th-order dense output; :func:`simulate`.

The kernel (:mod:`~pendabsorb.integrate.kernel`) is a numba transcription of scipy's ``DOP853``:
it takes the same steps as ``solve_ivp(method="DOP853")`` and evaluates the same dense
interpolant at the output times (docs/engine.md).

Layers (problem / algorithm / options / result kept apart):

* :func:`integrate_raw` -- low level, for other engineers (shooting, sweeps): model id,
  state, packed parameters and output times in; arrays and integer counts out.  The state
  dimension is ``len(y0)``; the right-hand side is always :func:`pendabsorb.model.equations.rhs`
  dispatched on the integer model id, so variational systems added there (any ``n``) work
  unchanged.
* :class:`SimulationOptions` -- validated, frozen options of a run.
* :func:`simulate` -- the public entry point: a :class:`Parameters` set and a model name
  in, a :class:`Trajectory` (arrays, energy, Cartesian positions, status, counts, the
  parameters and options that made it) out; :func:`samples` is its lean twin (rows only).
* :func:`stepper` -- a resumable run sampled chunk by chunk (the dashboard's service), one of
  the registered :data:`METHODS` (``"compiled"``, ``"scipy"``), each chunk a :class:`StepResult`.

No run ends in an exception or a hang: a non-finite state or ``|phi| > PHI_MAX``
(``"diverged"``), a step below ten units in the last place of ``t``
(``"step_size_collapse"``) and the step cap (``"max_steps"``) all stop the run with a status
and a message, and the output is truncated to the samples reached.

This package imports numpy, numba (and scipy's coefficient file) only; the ``"scipy"`` method
imports scipy when used.
"""

from __future__ import annotations

from ..model.parameters import PHI_MAX
from .cache_guard import guard_numba_cache
from .kernel import MAX_STEPS_DEFAULT, STATUS_NAMES, Y_MAX
from .lowlevel import integrate_raw
from .steppers import METHODS, CompiledStepper, ScipyStepper, Stepper, StepResult, stepper
from .trajectory import SimulationOptions, Trajectory, samples, simulate

__all__ = ["MAX_STEPS_DEFAULT", "METHODS", "PHI_MAX", "STATUS_NAMES", "Y_MAX", "CompiledStepper", "ScipyStepper",
           "SimulationOptions", "StepResult", "Stepper", "Trajectory", "guard_numba_cache", "integrate_raw",
           "samples", "simulate", "stepper"]
