"""Acceptance: order of accuracy of the third-order multiple-scales solution (docs/physics.md §8).

Scaled entry: the hatted values of each preset are held fixed while eps shrinks, so every
small effect shrinks with eps as the expansion assumes.  The error of gamma and xi against the
full equations (pendabsorb.simulate at tight tolerance, same model) over ten periods of omega1
must fall like eps^3: a least-squares order >= 2.5 over eps = 0.1, 0.05, 0.025.
"""

import numpy as np
import pytest

from pendabsorb import Parameters, simulate
from pendabsorb.model.presets import PRESETS
from pendabsorb.perturbation import solve

EPSILONS = (0.1, 0.05, 0.025)
HATTED = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")


def scaled_at(name, model, eps, **physical):
    base = Parameters.preset(name, model)
    s = base.scaled
    if physical:  # retune the torque to the new linear frequency
        base = base.with_values(**physical)
        base = base.with_values(Omega1=base.omega_linear(model)[0])
    return base.with_values(eps=eps, **{k: getattr(s, k) for k in HATTED})


def errors(name, model, eps, **physical):
    p = scaled_at(name, model, eps, **physical)
    w1, _ = p.omega_linear(model)
    tr = simulate(p, model=model, t_end=10 * 2 * np.pi / w1, points=1501, rtol=1e-12, atol=1e-14)
    sol = solve(p, model=model, resonance=PRESETS[name].resonance, t=tr.t)
    us = p.u_s(model)
    eg = np.max(np.abs(tr.phi / eps - sol.gamma))
    ex = np.max(np.abs((tr.u - us) / eps - sol.xi))
    return eg, ex


def fitted_order(errs):
    return np.polyfit(np.log(EPSILONS), np.log(errs), 1)[0]


@pytest.mark.parametrize("name", ["primary", "internal-1to1", "internal-2to1"])
def test_order_of_accuracy_centered(name):
    e = np.array([errors(name, "centered", eps) for eps in EPSILONS])
    og, ox = fitted_order(e[:, 0]), fitted_order(e[:, 1])
    print(f"{name}: gamma errors {e[:, 0]}, order {og:.2f}; xi errors {e[:, 1]}, order {ox:.2f}")
    assert og >= 2.5, (name, e[:, 0], og)
    assert ox >= 2.5, (name, e[:, 1], ox)


@pytest.mark.parametrize("model", ["printed", "exact"])
def test_order_of_accuracy_other_models(model):
    # the default spring puts the printed model 3 % from omega2 = 2 omega1 (a small divisor of
    # the plain primary set); k1 = 12 N/m moves it to omega2/omega1 = 1.72
    extra = {"k1": 12.0} if model == "printed" else {}
    e = np.array([errors("primary", model, eps, **extra) for eps in EPSILONS])
    og, ox = fitted_order(e[:, 0]), fitted_order(e[:, 1])
    print(f"primary/{model}: gamma order {og:.2f}, xi order {ox:.2f}")
    assert og >= 2.5 and ox >= 2.5, (e, og, ox)
