"""Watch the perturbation series converge: MST error against the full equations at several orders.

For one parameter set, each order N of :data:`cases.ORDERS` gives

* the **time window**: the largest gap between the N-th order solution and the full equations
  (``pendabsorb.simulate`` at tight tolerance, same model and initial state) over the window,
  in phi (rad) and u (m), and relative to the full response's size;
* the **steady amplitude**: the settled half peak-to-peak of phi of the full equations
  (:func:`pendabsorb.dynamics.sweeps.settle` from the same initial state) against the nearest *stable*
  fixed point of the N-th order modulation equations.

The full equations are integrated once and shared by every order.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..model.parameters import Parameters
from .cases import check_order, get_case


@dataclass(frozen=True)
class ConvergenceRow:
    """One order's errors (physical units; ``*_rel`` relative to the full equations' size)."""

    order: int
    phi_error: float  # max |phi_mst - phi_full| over the window (rad)
    u_error: float  # max |u_mst - u_full| (m)
    phi_error_rel: float
    u_error_rel: float
    steady_phi_amp: float  # nearest stable MST steady state (rad); nan without one
    steady_error_rel: float  # |steady - full| / full; nan when not computed
    source: str  # where the case came from: generated, derived or cached
    seconds: float  # MST time (derivation included when it happened)


@dataclass(frozen=True)
class Convergence:
    """The table of :func:`convergence` (rows in the order asked)."""

    model: str
    resonance: str
    eps: float
    t_end: float
    full_phi_max: float
    full_u_max: float
    full_phi_amp: float  # settled amplitude of the full equations (rad); nan when not computed
    full_settled: bool
    rows: list = field(default_factory=list)

    def text(self) -> str:
        head = (f"model {self.model}, resonance {self.resonance}, eps = {self.eps:g}; time window 0..{self.t_end:.4g} s"
                + (f"; full steady phi amplitude {self.full_phi_amp:.6g} rad"
                   + ("" if self.full_settled else " (not settled)") if math.isfinite(self.full_phi_amp) else ""))
        lines = [head, f"{'order':>5} {'max|dphi| rad':>14} {'rel':>9} {'max|du| m':>12} {'rel':>9} "
                       f"{'steady phi':>11} {'steady rel':>10} {'source':>9}"]
        for r in self.rows:
            lines.append(f"{r.order:5d} {r.phi_error:14.4e} {r.phi_error_rel:9.2e} {r.u_error:12.4e} "
                         f"{r.u_error_rel:9.2e} {r.steady_phi_amp:11.6g} {r.steady_error_rel:10.2e} {r.source:>9}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("model", "resonance", "eps", "t_end", "full_phi_max", "full_u_max",
                                           "full_phi_amp", "full_settled")}
        d["rows"] = [dict(r.__dict__) for r in self.rows]
        return d


def convergence(params: Parameters, model: str = "centered", resonance: str = "primary", orders=(3, 4, 5), *,
                ordering=None, t_end: float | None = None, points: int = 1501, steady: bool = True) -> Convergence:
    """MST error against the full equations at each order in ``orders``.

    Parameters
    ----------
    params : Parameters
        Physical parameters and initial state.
    model, resonance : str
        As for :func:`pendabsorb.perturbation.solve`.
    orders : sequence of int
        Orders of the expansion (each 3, 4 or 5).  An order not committed for this case is
        derived once (tens of seconds at order 4, minutes at order 5) and cached.
    ordering : dict, optional
        eps exponents of small parameters (see :func:`resonance_curve`).
    t_end : float, optional
        Time window (s); default ten periods of omega1.
    points : int
        Samples of the window.
    steady : bool
        Also settle the full equations and compare steady amplitudes.

    Returns
    -------
    Convergence
    """
    from .. import simulate
    from .solution import solve
    from .steady import steady_states

    if not isinstance(params, Parameters):
        raise ParameterError("params", type(params).__name__, "a pendabsorb.Parameters instance")
    if isinstance(orders, (int, np.integer)):
        orders = (orders,)
    orders = tuple(check_order(o) for o in orders)
    if not orders:
        raise ParameterError("orders", orders, "one or more of 3, 4, 5")
    get_case(model, resonance, ordering)  # model, set and ordering errors before any integration
    w1 = params.omega_linear(model)[0]
    if t_end is None:
        t_end = 10 * 2 * math.pi / w1
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise ParameterError("t_end", t_end, "t_end > 0 s")
    if not (isinstance(points, (int, np.integer)) and 2 <= points <= 1_000_000):
        raise ParameterError("points", points, "an integer in [2, 1000000]")
    tr = simulate(params, model=model, t_end=float(t_end), points=int(points), rtol=1e-12, atol=1e-14)
    phi_max = float(np.max(np.abs(tr.phi))) or 1.0
    us = params.u_s(model)
    u_max = float(np.max(np.abs(tr.u - us))) or 1.0
    full_amp, settled = math.nan, False
    if steady:
        from ..dynamics.sweeps import SweepOptions, settle

        st = settle(params, model=model, options=SweepOptions(settle_tol=2e-6, min_periods=200, max_periods=100_000))
        full_amp, settled = float(st.get("phi_amp", math.nan)), bool(st["settled"])
    rows = []
    for n in orders:
        t0 = time.perf_counter()
        case = get_case(model, resonance, ordering, n)
        sol = solve(params, model=model, resonance=resonance, t=tr.t, ordering=ordering, order=n)
        ep, eu = float(np.max(np.abs(sol.phi - tr.phi))), float(np.max(np.abs(sol.u - tr.u)))
        amp, rel = math.nan, math.nan
        if steady and math.isfinite(full_amp):
            stable = [s for s in steady_states(params, model=model, resonance=resonance, ordering=ordering, order=n)
                      if s.stable]
            if stable:
                amp = min((s.phi_amp for s in stable), key=lambda a: abs(a - full_amp))
                rel = abs(amp - full_amp) / full_amp if full_amp > 0 else math.nan
        rows.append(ConvergenceRow(n, ep, eu, ep / phi_max, eu / u_max, float(amp), float(rel), case.source,
                                   time.perf_counter() - t0))
    return Convergence(model, get_case(model, resonance, ordering).resonance, params.eps, float(t_end), phi_max,
                       u_max, full_amp, settled, rows)
