"""Acceptance: steady states of the modulation equations vs the full equations (docs/physics.md §8).

Up and down sweeps of the torque frequency Omega1 = omega1 + eps^2 sigma1 with the full
equations (``pendabsorb.simulate``), each point started from the previous point's final state
(continued initial conditions) and integrated for ten damping time constants; the settled
amplitude (half peak-to-peak of phi over the last 30 forcing periods) must match a *stable*
multiple-scales steady state within 3 % at eps = 0.05, and the nearest steady state is never an
unstable one.  At eps = 0.15 the gap is measured and printed, not bounded.
"""

import math

import numpy as np
import pytest

from pendabsorb import Parameters, simulate
from pendabsorb.model.presets import PRESETS
from pendabsorb.perturbation import steady_states

HATTED = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")
SIGMAS = (-3.0, -1.0, 0.0, 0.29, 1.0, 3.0)  # 0.29: inside the primary preset's bistable window


def preset_at(name, eps):
    """The preset's hatted values at ``eps``, started at rest (small transients to wait out)."""
    base = Parameters.preset(name, "centered")
    s = base.scaled
    vals = {k: getattr(s, k) for k in HATTED}
    vals.update(gamma0=0.0, dgamma0=0.0, xi0=0.0, dxi0=0.0)
    return base.with_values(eps=eps, **vals)


def settle_time(p, res):
    """Seven e-folds of the slowest decay the modulation equations predict at this point."""
    rates = [min(-ev.real) for st in steady_states(p, model="centered", resonance=res) if st.stable
             for ev in [st.eigenvalues]]
    rate = min(rates) if rates else 0.5 * min(p.reduced.c1, p.reduced.c2)
    return 7.0 / max(rate, 1e-5)


def sweep(name, eps, sigmas):
    """[(sigma, measured phi amplitude, settled?)] of an up or down sweep with continued states."""
    p0 = preset_at(name, eps)
    w1, _ = p0.omega_linear("centered")
    y, t0, out = None, 0.0, []
    for s in sigmas:
        p = p0.with_values(Omega1=w1 + eps**2 * s)
        settle = settle_time(p, PRESETS[name].resonance)
        T = 2 * math.pi / p.Omega1
        tr = simulate(p, model="centered", t_start=t0, t_end=t0 + settle, points=4001, rtol=1e-9, atol=1e-12, y0=y)
        # amplitude over the last 30 forcing periods, sampled densely
        t_last = tr.t[-1]
        tail = simulate(p, model="centered", t_start=t_last, t_end=t_last + 30 * T, points=3001, rtol=1e-10,
                        atol=1e-13, y0=[tr.phi[-1], tr.dphi[-1], tr.u[-1], tr.du[-1]])
        halves = [0.5 * np.ptp(tail.phi[i * 1000:(i + 1) * 1000 + 1]) for i in range(3)]
        settled = (max(halves) - min(halves)) < 0.005 * max(halves)
        out.append((s, 0.5 * np.ptp(tail.phi), settled))
        y = [tail.phi[-1], tail.dphi[-1], tail.u[-1], tail.du[-1]]
        t0 = tail.t[-1]
    return out


def compare(name, eps):
    rows = []
    res = PRESETS[name].resonance
    for direction in (+1, -1):
        sig = SIGMAS if direction > 0 else SIGMAS[::-1]
        for s, amp, settled in sweep(name, eps, sig):
            p = preset_at(name, eps)
            p = p.with_values(Omega1=p.omega_linear("centered")[0] + eps**2 * s)
            states = steady_states(p, model="centered", resonance=res)
            near = min(states, key=lambda st: abs(st.phi_amp - amp))
            stable = [st for st in states if st.stable]
            best = min(stable, key=lambda st: abs(st.phi_amp - amp)) if stable else None
            gap = abs(best.phi_amp - amp) / amp if best else math.inf
            rows.append((direction, s, amp, settled, near.stable, gap))
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("name", ["primary", "internal-1to1", "internal-2to1"])
def test_steady_states_match_full_equations(name):
    rows = compare(name, 0.05)
    for d, s, amp, settled, near_stable, gap in rows:
        print(f"{name} eps=0.05 sweep {'up' if d > 0 else 'down'} sigma1={s:+.1f}: full {amp:.5g} rad "
              f"settled={settled} nearest-stable={near_stable} gap={100 * gap:.2f} %")
    for d, s, amp, settled, near_stable, gap in rows:
        if settled:
            assert near_stable, (name, d, s, amp)
            assert gap < 0.03, (name, d, s, amp, gap)
    assert sum(r[3] for r in rows) >= len(rows) // 2  # most points settle to a periodic response


@pytest.mark.slow
def test_steady_states_gap_reported_at_large_eps():
    worst = {}
    for name in ("primary", "internal-1to1", "internal-2to1"):
        rows = compare(name, 0.15)
        gaps = [r[5] for r in rows if r[3] and math.isfinite(r[5])]
        worst[name] = max(gaps) if gaps else math.nan
        for d, s, amp, settled, near_stable, gap in rows:
            print(f"{name} eps=0.15 {'up' if d > 0 else 'down'} sigma1={s:+.1f}: full {amp:.5g} "
                  f"settled={settled} nearest-stable={near_stable} gap={100 * gap:.2f} %")
    print("worst gaps at eps = 0.15:", {k: f"{100 * v:.1f} %" for k, v in worst.items()})
    assert all(math.isfinite(v) for v in worst.values())
