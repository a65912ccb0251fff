"""Resumable integrators: a run sampled chunk by chunk takes the steps of one run over the span.

Laid out as scipy's ``_ivp`` (docs/engine.md): the public :meth:`Stepper.step` validates its
output times, counts and words the outcome; each method's ``_step_impl`` only computes.  The
methods are registered in :data:`METHODS`:

* ``"compiled"`` -- the numba DOP853 kernel (:mod:`pendabsorb.integrate.kernel`); its state
  (time, step size, the last step's interpolant) is kept between calls in arrays.
* ``"scipy"`` -- ``scipy.integrate.DOP853`` stepped by hand on the same compiled right-hand side,
  a reference that owes nothing to our kernel's code (the same method, so it takes the same steps).

Every chunk's result is a :class:`StepResult`: rows, status, message and counts (the totals of
the run so far), the shape every run of the package reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..model import equations as models
from ..model.parameters import PHI_MAX, Parameters, _check_model
from . import kernel
from .kernel import MAX_STEPS_DEFAULT, STATUS_NAMES, Y_MAX
from .lowlevel import _check_tolerances, _finite, _message, check_bounds, check_state, check_times

__all__ = ["METHODS", "CompiledStepper", "ScipyStepper", "StepResult", "Stepper", "register", "stepper"]

METHODS: dict = {}


def register(cls):
    """Class decorator: make ``cls`` available as ``stepper(..., method=cls.name)``."""
    METHODS[cls.name] = cls
    return cls


@dataclass
class StepResult:
    """One chunk of a run: the rows at the output times reached, and how the run stands.

    Attributes
    ----------
    t : ndarray, shape (n_out,)
        The output times reached (s).
    y : ndarray, shape (n_out, n)
        The state at those times.
    status, message : str
        As ``Trajectory.status`` / ``message`` (``"success"`` while the run goes on).
    counts : dict
        ``n_steps, n_accepted, n_rejected, n_rhs`` of the run so far, and ``chunks``.
    """

    t: np.ndarray
    y: np.ndarray
    status: str
    message: str
    counts: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "success"


class Stepper:
    """A run from ``t_start`` to ``t_end`` sampled by successive :meth:`step` calls.

    Parameters
    ----------
    model_id : int
        Model id of :func:`pendabsorb.model.equations.rhs`.
    y0 : array_like, shape (n,)
        State at ``t_start``.
    p : ndarray
        Packed parameters (:func:`pendabsorb.model.equations.pack`).
    t_start, t_end : float
        The run's span (s); steps are sized for it, as one run over the whole span would be.
    rtol, atol, max_steps, phi_max, y_max
        As for :func:`pendabsorb.integrate.integrate_raw`.
    """

    name = ""

    def __init__(self, model_id: int, y0, p, t_start: float, t_end: float, *, rtol: float = 1e-9,
                 atol: float = 1e-11, max_steps: int = MAX_STEPS_DEFAULT, phi_max: float = PHI_MAX,
                 y_max: float = Y_MAX):
        self.rtol, self.atol, self.max_steps = _check_tolerances(rtol, atol, max_steps)
        self.y0 = check_state(y0)
        self.p = np.ascontiguousarray(p, dtype=np.float64)
        self.model_id = int(model_id)
        self.t_start = _finite("t_start", t_start)
        self.t_end = _finite("t_end", t_end)
        if not self.t_end > self.t_start:
            raise ParameterError("t_end", t_end, f"t_end > t_start = {self.t_start:g} s")
        self.phi_max, self.y_max, _ = check_bounds(phi_max, y_max, None)
        self.t_last = self.t_start  # the latest output time served
        self.chunks = 0
        self.code = kernel.ST_SUCCESS
        self.t_reached = self.t_start
        self.n_accepted = self.n_rejected = self.n_rhs = 0

    @property
    def counts(self) -> dict:
        return {"n_steps": self.n_accepted + self.n_rejected, "n_accepted": self.n_accepted,
                "n_rejected": self.n_rejected, "n_rhs": self.n_rhs, "chunks": self.chunks}

    @property
    def status(self) -> str:
        return STATUS_NAMES[self.code]

    def step(self, t_eval) -> StepResult:
        """The state at the output times ``t_eval`` (non-decreasing, in ``[t_last, t_end]``).

        A run that has stopped (diverged, step-size collapse, max_steps) returns no rows and its
        status again.  Never raises for a diverging run; raises ParameterError for bad times.
        """
        t_eval = check_times(t_eval, at_least=1)
        if t_eval[0] < self.t_last or t_eval[-1] > self.t_end:
            raise ParameterError("t_eval", f"[{t_eval[0]:g}, {t_eval[-1]:g}]",
                                 f"times in [{self.t_last:g}, {self.t_end:g}] s (after the last chunk's)")
        Y = np.full((t_eval.size, self.y0.size), np.nan)
        n_out = self._step_impl(t_eval, Y) if self.code == kernel.ST_SUCCESS else 0
        self.chunks += 1
        if n_out:
            self.t_last = float(t_eval[n_out - 1])
        msg = _message(self.code, self.t_reached, float(t_eval[-1]), self.n_accepted, self.n_rejected, self.n_rhs,
                       self.max_steps, self.phi_max)
        return StepResult(t_eval[:n_out], Y[:n_out], self.status, msg, self.counts)

    def _step_impl(self, t_eval: np.ndarray, Y: np.ndarray) -> int:
        """Fill ``Y[:n_out]`` at ``t_eval[:n_out]``; update ``code``, ``t_reached`` and the counts."""
        raise NotImplementedError


@register
class CompiledStepper(Stepper):
    """The numba DOP853 kernel, its state kept between chunks (the default)."""

    name = "compiled"

    def __init__(self, model_id, y0, p, t_start, t_end, **kw):
        super().__init__(model_id, y0, p, t_start, t_end, **kw)
        self._y, self._f, self._y_old, self._Fd, self._fs, self._ints = kernel.new_state(self.y0.size)
        kernel._start(self.model_id, self.y0, self.p, self.t_start, self.t_end, self.rtol, self.atol, 0.0,
                      self._y, self._f, self._fs, self._ints)
        self._sync()

    def _sync(self):
        ints = self._ints
        self.code = int(ints[kernel._STATUS])
        self.n_accepted, self.n_rejected, self.n_rhs = (int(ints[kernel._N_ACC]), int(ints[kernel._N_REJ]),
                                                        int(ints[kernel._N_RHS]))
        self.t_reached = float(self._fs[kernel._T])

    def _step_impl(self, t_eval, Y):
        n_out = kernel._advance(self.model_id, self.p, t_eval, self.rtol, self.atol, self.max_steps, self.phi_max,
                                self.y_max, 0.0, self._y, self._f, self._y_old, self._Fd, self._fs, self._ints, Y)
        self._sync()
        return int(n_out)


@register
class ScipyStepper(Stepper):
    """``scipy.integrate.DOP853`` stepped by hand, on the compiled right-hand side (a reference)."""

    name = "scipy"

    def __init__(self, model_id, y0, p, t_start, t_end, **kw):
        super().__init__(model_id, y0, p, t_start, t_end, **kw)
        from scipy.integrate import DOP853

        n, mid, pk = self.y0.size, self.model_id, self.p

        def fun(t, y):
            out = np.empty(n)
            models.rhs(mid, t, np.ascontiguousarray(y, dtype=np.float64), pk, out)
            return out

        self._solver = DOP853(fun, self.t_start, self.y0.copy(), self.t_end, rtol=self.rtol, atol=self.atol)
        self._dense = None  # the last accepted step's interpolant
        self._dense_calls = 0
        self.n_rhs = self._solver.nfev

    def _count(self):
        s = self._solver
        # scipy counts evaluations only: 2 to start, 12 per step attempt, 3 per interpolant
        self.n_rhs = int(s.nfev)
        attempts = (self.n_rhs - 2 - 3 * self._dense_calls) // 12
        self.n_rejected = max(attempts - self.n_accepted, 0)
        self.t_reached = float(s.t)

    def _step_impl(self, t_eval, Y):
        s = self._solver
        i = 0
        while i < t_eval.size:
            if self._dense is not None and t_eval[i] <= s.t:
                Y[i] = self._dense(t_eval[i])
                i += 1
                continue
            if self.code != kernel.ST_SUCCESS or s.status != "running":
                break
            if self.n_accepted + self.n_rejected >= self.max_steps:
                self.code = kernel.ST_MAX_STEPS
                break
            msg = s.step()
            if s.status == "failed":
                self.code = kernel.ST_NONFINITE if "finite" in str(msg) else kernel.ST_COLLAPSE
                self._count()
                break
            self.n_accepted += 1
            self._dense = None
            if t_eval[i] <= s.t:
                self._dense = s.dense_output()
                self._dense_calls += 1
            y = s.y
            if not np.all(np.isfinite(y)):
                self.code = kernel.ST_NONFINITE
            elif abs(y[0]) > self.phi_max:
                self.code = kernel.ST_PHI_BOUND
            elif np.any(np.abs(y) > self.y_max):
                self.code = kernel.ST_STATE_BOUND
            self._count()
        return i


def stepper(params: Parameters, model: str, t_start: float, t_end: float, y0=None, *, method: str = "compiled",
            rtol: float = 1e-9, atol: float = 1e-11, max_steps: int = MAX_STEPS_DEFAULT) -> Stepper:
    """A resumable run of the full equations of ``model`` from ``t_start`` to ``t_end``.

    Parameters
    ----------
    params : Parameters
    model : str
        One of :data:`pendabsorb.model.parameters.MODELS`.
    t_start, t_end : float
        The span (s).
    y0 : array_like of 4 floats, optional
        State at ``t_start``; default :func:`pendabsorb.model.equations.initial_state`.
    method : str
        A key of :data:`METHODS` (``"compiled"``, ``"scipy"``).
    rtol, atol, max_steps
        As for :func:`pendabsorb.integrate.simulate`.

    Returns
    -------
    Stepper
        Call ``.step(t_chunk)`` with successive chunks of the output times.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    if method not in METHODS:
        raise ParameterError("method", method, "one of " + ", ".join(METHODS))
    y0 = models.initial_state(params, model) if y0 is None else y0
    return METHODS[method](models.MODEL_ID[model], y0, models.pack(params, model), t_start, t_end, rtol=rtol,
                           atol=atol, max_steps=max_steps)
