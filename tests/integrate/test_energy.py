"""Energy of the exact model along integrated trajectories.

Without pivot motion, forcing and damping the exact model conserves T + V (Eq. 2); with
viscous damping only, dE/dt = -C1 phi'^2 - C2 u'^2 exactly, so E(t) - E(0) must equal that
integral (computed here by quadrature of the integrated velocities).  Both are properties
of the equations, not numbers taken from the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import simpson

from pendabsorb import Parameters, simulate


def _conservative(**kw) -> Parameters:
    base = dict(a=0.0, b=0.0, F=0.0, C1=0.0, C2=0.0, Omega=0.0, Omega1=0.0)
    base.update(kw)
    return Parameters(**base)


@pytest.mark.parametrize("state", [dict(phi0=0.1, u0=0.05), dict(phi0=1.0, u0=0.2, dphi0=0.5),
                                   dict(phi0=2.5, u0=-0.1, du0=0.3, k2=5.0)])
def test_energy_drift_over_1000_periods(state):
    params = _conservative(**state)
    w1 = params.omega_linear("exact")[0]
    t_end = 1000 * 2 * math.pi / w1
    traj = simulate(params, model="exact", t_end=t_end, points=20001, rtol=1e-12, atol=1e-14)
    assert traj.success, traj.message
    E = traj.energy
    drift = np.max(np.abs(E - E[0])) / abs(E[0])
    print(f"state {state}: 1000 periods = {t_end:.1f} s, relative energy drift {drift:.3e}")
    assert drift <= 1e-8
    # the motion is not trivial: kinetic and potential energy trade places
    assert np.ptp(traj.phi) > 0.1 and np.ptp(traj.u) > 1e-3


def test_energy_drift_shrinks_with_tolerance():
    """The drift is integration error, not a modelling error: it falls as rtol does."""
    params = _conservative(phi0=1.0, u0=0.2)
    drifts = []
    for rtol in (1e-8, 1e-10, 1e-12):
        traj = simulate(params, model="exact", t_end=500.0, points=5001, rtol=rtol, atol=rtol * 1e-2)
        drifts.append(np.max(np.abs(traj.energy - traj.energy[0])) / abs(traj.energy[0]))
    assert drifts[0] > 10 * drifts[1] > 100 * drifts[2], drifts


def test_damped_energy_loss_equals_dissipation_integral():
    params = dataclasses.replace(_conservative(phi0=0.8, u0=0.1), C1=0.3, C2=0.4)
    traj = simulate(params, model="exact", t_end=20.0, points=40001, rtol=1e-12, atol=1e-14)
    assert traj.success
    power = params.C1 * traj.dphi**2 + params.C2 * traj.du**2
    dissipated = simpson(power, x=traj.t)
    loss = traj.energy[0] - traj.energy[-1]
    assert loss > 0.1  # a real loss, not a rounding artefact
    assert loss == pytest.approx(dissipated, rel=1e-7)
    assert np.all(np.diff(traj.energy) <= 1e-10)  # never gains energy


def test_energy_only_for_exact_model():
    params = _conservative()
    for model in ("printed", "centered", "linear"):
        assert simulate(params, model=model, t_end=1.0, points=11).energy is None
