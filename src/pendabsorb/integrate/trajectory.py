"""The public face of a run: :class:`SimulationOptions`, :class:`Trajectory`, :func:`simulate`, :func:`samples`.

A :class:`~pendabsorb.model.parameters.Parameters` set and a model name in; arrays, energy,
Cartesian positions, a status, a message, the counts and the provenance out (docs/engine.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ParameterError
from ..model import equations as models
from ..model.parameters import PHI_MAX, Parameters, _check_model
from .kernel import MAX_STEPS_DEFAULT, STATUS_NAMES, Y_MAX, _energy_impl
from .lowlevel import _check_tolerances, _finite, _integrate_checked, _message


@dataclass(frozen=True)
class SimulationOptions:
    """Options of one run, validated on creation.

    Parameters
    ----------
    t_end : float
        End time (s), ``t_start < t_end <= t_start + 1e7``.
    points : int
        Uniform output samples on ``[t_start, t_end]``, in [2, 10_000_000].
    rtol, atol : float
        Local error tolerances, ``1e-14 <= rtol <= 1e-2``, ``1e-30 <= atol <= 1``.
    max_steps : int
        Cap on step attempts, in [1, 1e9].
    t_start : float
        Start time (s), finite, ``|t_start| <= 1e9`` (a chunked run continues from here).
    """

    t_end: float = 100.0
    points: int = 2001
    rtol: float = 1e-9
    atol: float = 1e-11
    max_steps: int = MAX_STEPS_DEFAULT
    t_start: float = 0.0

    def __post_init__(self):
        t_start = _finite("t_start", self.t_start)
        if abs(t_start) > 1e9:
            raise ParameterError("t_start", self.t_start, "|t_start| <= 1e9 s")
        t_end = _finite("t_end", self.t_end)
        if not (t_end > t_start):
            raise ParameterError("t_end", self.t_end, f"t_end > t_start = {t_start:g} s")
        if t_end - t_start > 1e7:
            raise ParameterError("t_end", self.t_end, f"t_end - t_start <= 1e7 s (t_start = {t_start:g})")
        pts = self.points
        if isinstance(pts, bool) or not isinstance(pts, (int, np.integer)) or not (2 <= pts <= 10_000_000):
            raise ParameterError("points", pts, "an integer in [2, 10000000]")
        rtol, atol, max_steps = _check_tolerances(self.rtol, self.atol, self.max_steps)
        object.__setattr__(self, "t_start", t_start)
        object.__setattr__(self, "t_end", t_end)
        object.__setattr__(self, "points", int(pts))
        object.__setattr__(self, "rtol", rtol)
        object.__setattr__(self, "atol", atol)
        object.__setattr__(self, "max_steps", max_steps)

    def t_eval(self) -> np.ndarray:
        """The uniform output grid ``linspace(t_start, t_end, points)`` (s)."""
        return np.linspace(self.t_start, self.t_end, self.points)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Trajectory:
    """One integrated run of a model: samples, derived quantities, status and provenance.

    Attributes
    ----------
    t : ndarray
        Output times (s), the uniform grid truncated to the samples reached.
    phi, dphi : ndarray
        Pendulum angle (rad) and angular velocity (rad/s).
    u, du : ndarray
        Absorber coordinate (m; the model's own: spring stretch, or offset from equilibrium
        for ``centered``) and its velocity (m/s).
    energy : ndarray or None
        ``T + V`` (J) of the exact model (:func:`pendabsorb.model.equations.energy_exact`, fixed pivot);
        None for the other models.
    positions : dict
        Cartesian positions (m) of pivot, bob and absorber: ``pivot_x, pivot_y, bob_x, bob_y,
        absorber_x, absorber_y`` (x vertical downward).
    status, message : str
        ``"success"``, ``"diverged"``, ``"step_size_collapse"`` or ``"max_steps"``, and a
        human-readable explanation.
    n_steps, n_accepted, n_rejected, n_rhs : int
        Step attempts, accepted and rejected steps, RHS evaluations.
    params : Parameters
    model : str
    options : SimulationOptions
    """

    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    u: np.ndarray
    du: np.ndarray
    energy: np.ndarray | None
    positions: dict
    status: str
    message: str
    n_steps: int
    n_accepted: int
    n_rejected: int
    n_rhs: int
    params: Parameters
    model: str
    options: SimulationOptions
    y0: np.ndarray = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def state(self) -> np.ndarray:
        """The last state ``[phi, dphi, u, du]`` reached (to continue a run with ``y0=``)."""
        return np.array([self.phi[-1], self.dphi[-1], self.u[-1], self.du[-1]]) if len(self.t) else self.y0

    def columns(self) -> dict:
        """``{"t", "phi", "dphi", "u", "du"}`` arrays, in this order (the CSV columns)."""
        return {"t": self.t, "phi": self.phi, "dphi": self.dphi, "u": self.u, "du": self.du}

    def summary(self) -> dict:
        """JSON-able description: status, message, counts, model, options, parameters."""
        return {
            "status": self.status, "message": self.message, "success": self.success,
            "samples": int(len(self.t)), "n_steps": self.n_steps, "n_accepted": self.n_accepted,
            "n_rejected": self.n_rejected, "n_rhs": self.n_rhs, "model": self.model,
            "options": self.options.as_dict(), "parameters": self.params.as_dict(),
            "y0": [float(v) for v in self.y0] if self.y0 is not None else None,
        }


def _start_state(params: Parameters, model: str, y0) -> np.ndarray:
    """``y0`` checked as 4 finite floats, or the model's initial state (``u = u_s + u0``) when None."""
    if y0 is None:
        return models.initial_state(params, model)
    y0 = np.array(y0, dtype=np.float64).ravel()
    if y0.shape != (4,) or not np.all(np.isfinite(y0)):
        raise ParameterError("y0", y0.tolist(), "4 finite values [phi, dphi, u, du]")
    return y0


def samples(params: Parameters, model: str, t_eval, y0=None, *, rtol: float = 1e-9, atol: float = 1e-11,
            max_steps: int = MAX_STEPS_DEFAULT):
    """The full equations of ``model`` sampled at ``t_eval``: the lean twin of :func:`simulate`.

    For a consumer that streams a run in chunks (the dashboard's service): the output times are
    taken as given (a slice of the run's grid, not a ``linspace`` rebuilt from its ends) and
    no :class:`Trajectory` is built -- no energy, no Cartesian positions, no copies of the
    columns.  The same kernel, tolerances, checks and messages as :func:`simulate`.

    Parameters
    ----------
    params : Parameters
    model : str
        One of :data:`pendabsorb.model.parameters.MODELS`.
    t_eval : array_like
        Non-decreasing output times (s), at least 2, ``t_eval[-1] > t_eval[0]``; the run starts
        at ``t_eval[0]``.
    y0 : array_like of 4 floats, optional
        State at ``t_eval[0]``; default :func:`pendabsorb.model.equations.initial_state`.
    rtol, atol, max_steps
        As for :func:`simulate`.

    Returns
    -------
    Y : ndarray, shape (n_out, 4)
        ``[phi, dphi, u, du]`` at ``t_eval[:n_out]`` (fewer rows when the run stopped early).
    status : str
        As ``Trajectory.status``.
    message : str
        As ``Trajectory.message``.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    y0 = _start_state(params, model, y0)
    Y, n_out, status, _, n_acc, n_rej, n_rhs, t_reached = _integrate_checked(
        models.MODEL_ID[model], y0, models.pack(params, model), t_eval, rtol, atol, max_steps, PHI_MAX, Y_MAX, None)
    t_end = float(t_eval[-1])
    return (Y[:n_out], STATUS_NAMES[status],
            _message(status, t_reached, t_end, n_acc, n_rej, n_rhs, int(max_steps), PHI_MAX))


def simulate(params: Parameters, *, model: str = "centered", t_end: float = 100.0, points: int = 2001,
             rtol: float = 1e-9, atol: float = 1e-11, max_steps: int = MAX_STEPS_DEFAULT, y0=None,
             t_start: float = 0.0) -> Trajectory:
    """Integrate the full equations of ``model`` with the compiled DOP853.

    Parameters
    ----------
    params : Parameters
        Physical parameters and initial state.
    model : {"printed", "centered", "exact", "linear"}
        Equation set (docs/physics.md §2).
    t_end, points, rtol, atol, max_steps, t_start
        See :class:`SimulationOptions`.
    y0 : array_like of 4 floats, optional
        State ``[phi, dphi, u, du]`` at ``t_start`` in the model's own coordinates; default
        :func:`pendabsorb.model.equations.initial_state` (``u = u_s + u0``).  Pass ``traj.state`` and
        ``t_start=traj.t[-1]`` to continue a run in chunks.

    Returns
    -------
    Trajectory
        Never raises for a diverging run: see ``status`` and ``message``.

    Raises
    ------
    ParameterError
        For an unknown model, bad options or a bad ``y0``.
    """
    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    _check_model(model)
    opts = SimulationOptions(t_end=t_end, points=points, rtol=rtol, atol=atol, max_steps=max_steps,
                             t_start=t_start)
    y0 = _start_state(params, model, y0)
    p = models.pack(params, model)
    t_eval = opts.t_eval()
    Y, n_out, status, n_steps, n_acc, n_rej, n_rhs, t_reached = _integrate_checked(
        models.MODEL_ID[model], y0, p, t_eval, opts.rtol, opts.atol, opts.max_steps, PHI_MAX, Y_MAX, None)
    Y = Y[:n_out]
    t = t_eval[:n_out]
    energy = None
    if model == "exact":
        energy = np.empty(n_out)
        _energy_impl(np.ascontiguousarray(Y), n_out, p, energy)
    phi, dphi, u, du = (np.ascontiguousarray(Y[:, k]) for k in range(4))
    return Trajectory(
        t=t, phi=phi, dphi=dphi, u=u, du=du, energy=energy,
        positions=models.positions(t, phi, u, params, model), status=STATUS_NAMES[status],
        message=_message(status, t_reached, opts.t_end, n_acc, n_rej, n_rhs, opts.max_steps, PHI_MAX),
        n_steps=n_steps, n_accepted=n_acc, n_rejected=n_rej, n_rhs=n_rhs, params=params, model=model,
        options=opts, y0=np.array(y0))
