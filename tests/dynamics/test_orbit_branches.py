"""Branch points, branch switching and step control of periodic-orbit curves; the sweep oracles.

Known answers: the linear model's closed-form peaks (computed here from the reduced parameters),
a multiplier at +1 at each branch point, and the settled states of up/down sweeps of the full
equations (tests/data/oracle_*.csv, made by scripts/make_oracle.py; see its .json).
"""

import csv
import functools
import math
from pathlib import Path

import numpy as np
import pytest

from pendabsorb.dynamics import orbits
from pendabsorb.dynamics.orbits import follow_orbits, params_with, periodic_orbit, resonance_orbits
from pendabsorb.model.presets import preset

DATA = Path(__file__).parents[1] / "data"


def _linear_peaks(p):
    """Closed form of the linear model's peaks, from the reduced parameters alone:
    I0 phi'' + c1 phi' + k phi = f cos(w t) has |phi| = f/|k - I0 w^2 + i c1 w|, largest at
    w^2 = (2 k I0 - c1^2)/(2 I0^2); v'' + c2 v' + w2^2 v = W^2 a cos(W t) is maximised on a grid."""
    r = p.reduced
    us = r.u_s["linear"]
    I0 = p.M / (p.M + p.m) + r.beta * (p.ell + p.ell0 + us) ** 2
    k = p.g * (1.0 / r.ellc + r.beta * us)
    wp2 = (2 * k * I0 - r.c1**2) / (2 * I0**2)
    return I0, k, math.sqrt(wp2), r


# ---- step control ------------------------------------------------------------------------------
def test_low_points_still_resolves_the_narrow_peak():
    # a narrow linear peak: the old step control at --points 60 stepped over it (0.078 high, largest row 0.0032)
    p = preset("primary", "linear", eps=0.05).with_values(c1_hat=0.5, c2_hat=0.5, f_hat=2)
    I0, k, wp, r = _linear_peaks(p)
    peak = r.f / abs(k - I0 * wp * wp + 1j * r.c1 * wp)
    c = resonance_orbits(p, model="linear", vary="Omega1", start=2.4883, stop=2.6483, points=60)
    assert c.status == "ok" and len(c.branches) == 1
    rows = c.rows()
    got = max(row["phi_amp"] for row in rows)
    assert got == pytest.approx(peak, rel=0.01)
    assert 40 <= len(rows) <= 80  # about --points rows, the peak kept
    # the output density does not make the tracking coarser
    b60 = follow_orbits(p, model="linear", vary="Omega1", start=2.4883, stop=2.6483, points=60)
    assert b60.phi_amp.max() == pytest.approx(peak, rel=0.01)


def test_curve_covers_the_range_through_both_peaks():
    # two pivot-driven peaks: the old step control hit its 10 000-step cap at Omega = 2.569
    p = preset("pivot", "linear", eps=0.05).with_values(c1_hat=0.5, c2_hat=0.5, a_hat=0.5, b_hat=1)
    c = resonance_orbits(p, model="linear", vary="Omega", start=1.5, stop=5.5, points=200)
    assert c.status == "ok", c.message
    B = c.branches[0]
    assert B.status == "done" and B.lam[-1] == pytest.approx(5.5, rel=1e-12) and len(B) < 1000
    I0, k, wp, r = _linear_peaks(p)
    G0 = 1.0 / r.ellc + r.beta * r.u_s["linear"]
    W = np.linspace(1.5, 5.5, 400_001)
    phi_pk = np.max(W**2 * G0 * p.b / np.abs(k - I0 * W**2 + 1j * r.c1 * W))
    w2 = r.omega2_lin["linear"]
    Wu = w2 * (1 + np.linspace(-2e-3, 2e-3, 400_001))
    u_pk = np.max(Wu**2 * p.a / np.abs(w2**2 - Wu**2 + 1j * r.c2 * Wu))
    assert B.phi_amp.max() == pytest.approx(phi_pk, rel=0.01)
    assert B.u_amp.max() == pytest.approx(u_pk, rel=0.01)


def test_a_curve_that_stops_short_says_where_and_why(monkeypatch, capsys):
    p = preset("primary", "linear", eps=0.05).with_values(f_hat=2)
    c = resonance_orbits(p, model="linear", vary="Omega1", start=2.4883, stop=2.6483, points=60, max_steps=5)
    assert c.status == "incomplete" and c.branches[0].status == "max_steps"
    assert "branch 0 stopped at Omega1 = " in c.message and "max_steps = 5" in c.message
    from pendabsorb import cli

    monkeypatch.setattr(orbits, "resonance_orbits", functools.partial(orbits.resonance_orbits, max_steps=5))
    rc = cli.main(["resonance", "--preset", "primary", "--model", "linear", "--set", "eps=0.05", "--set", "f_hat=2",
                   "--vary", "Omega1", "--from", "2.4883", "--to", "2.6483", "--points", "60", "--method", "orbits"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 0 and len(err) == 1 and err[0].startswith("pendabsorb: warning:") and "stopped at" in err[0]


# ---- branch points and switching ---------------------------------------------------------------
@pytest.fixture(scope="module")
def one_to_one():
    p = preset("internal-1to1", "centered", eps=0.05).with_values(f_hat=6.0, c1_hat=0.5, c2_hat=0.5)
    w1 = p.omega_linear("centered")[0]
    return p, w1, resonance_orbits(p, model="centered", vary="Omega1", start=0.9975 * w1, stop=1.0005 * w1,
                                   points=200)


def test_symmetry_breaking_branch_points_are_found_and_switched(one_to_one):
    p, w1, c = one_to_one
    assert c.status == "ok", c.message
    B0 = c.branches[0]
    bps = B0.indices("BP")
    assert len(bps) == 2
    for i in bps:
        # a multiplier at +1 (to the continuation's tolerance) where the tangent does not turn
        assert np.min(np.abs(B0.multipliers[i] - 1.0)) < 1e-6
        assert not any(abs(j - i) <= 0 for j in B0.indices("fold"))
    # branch 0 keeps the symmetry (u from phi^2: mm); branch 1 is the absorber-active branch
    assert B0.u_amp.max() < 0.03
    assert len(c.branches) >= 2 and c.parents[1]["branch"] == 0
    B1 = c.branches[1]
    assert B1.u_amp.max() > 0.1 and B1.stable.any()
    assert any(r["children"] for r in c.branch_points)
    rows = c.rows()
    assert {r["branch"] for r in rows} == set(range(len(c.branches)))
    assert sum(r["label"] == "BP" for r in rows) >= 2


def _read_oracle(name):
    with open(DATA / f"oracle_{name}.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _stable_match(c, lam, phi, u):
    """(smallest max(relative phi gap, relative u gap) to a stable stretch of any branch at lam,
    largest |multiplier| on that stretch)."""
    best, mu = math.inf, 0.0
    for B in c.branches:
        for i in range(len(B) - 1):
            if not (B.stable[i] and B.stable[i + 1]):
                continue
            l0, l1 = B.lam[i], B.lam[i + 1]
            if l0 != l1 and min(l0, l1) <= lam <= max(l0, l1):
                w = (lam - l0) / (l1 - l0)
                ph = B.phi_amp[i] + w * (B.phi_amp[i + 1] - B.phi_amp[i])
                uu = B.u_amp[i] + w * (B.u_amp[i + 1] - B.u_amp[i])
                g = max(abs(ph - phi) / phi, abs(uu - u) / u)
                if g < best:
                    best, mu, seg = g, float(np.max(np.abs(B.multipliers[i:i + 2]))), (B, i, w)
    if best < 0.5:
        # the orbit itself at lam (shot from the interpolated state): no interpolation error
        B, i, w = seg
        orb = periodic_orbit(params_with(B.params, B.vary, float(lam)), model=B.model,
                             x0=B.x0[i] + w * (B.x0[i + 1] - B.x0[i]))
        if orb.success and orb.stable:
            best = max(abs(orb.stats["phi_amp"] - phi) / phi, abs(orb.stats["u_amp"] - u) / u)
    return best, mu


def _check_oracle(c, rows):
    """Every settled state on a stable branch within 1 %, every unsettled one on none.

    A settled state whose matching orbit has a multiplier within 1e-4 of the unit circle (a
    branch point or fold a grid step away) is counted apart: there the sweep's transient decays
    by less than 1e-4 per period, and its settled amplitudes are not converged to 1 %."""
    n = critical = 0
    for r in rows:
        lam, phi, u = float(r["Omega1"]), float(r["phi_amp"]), float(r["u_amp"])
        gap, mu = _stable_match(c, lam, phi, u)
        if r["settled"] == "1":
            if gap > 0.01 and gap < 0.05 and mu > 1 - 1e-4:
                critical += 1
                continue
            assert gap <= 0.01, (r, gap)
            n += 1
        else:  # the sweep did not settle there: no stable periodic orbit carries it
            assert not gap <= 0.01, (r, gap)
    assert critical <= 2
    return n + critical


def test_every_settled_sweep_state_of_the_1to1_oracle_is_on_a_stable_branch(one_to_one):
    p, w1, c = one_to_one
    rows = _read_oracle("1to1")
    assert _check_oracle(c, rows) == sum(r["settled"] == "1" for r in rows) > 60
    # the oracle holds the absorber-active state (u of several cm)
    assert max(float(r["u_amp"]) for r in rows) > 0.1


def test_every_settled_sweep_state_of_the_2to1_oracle_is_on_a_stable_branch():
    p = preset("internal-2to1", "centered", eps=0.05).with_values(f_hat=1.0, c1_hat=0.5, c2_hat=0.5)
    w1 = p.omega_linear("centered")[0]
    c = resonance_orbits(p, model="centered", vary="Omega1", start=0.994 * w1, stop=1.006 * w1, points=200)
    assert c.status == "ok", c.message
    rows = _read_oracle("2to1")
    assert _check_oracle(c, rows) == sum(r["settled"] == "1" for r in rows) > 60


def test_params_with_range():
    p = preset("internal-1to1", "centered", eps=0.05)
    assert params_with(p, "Omega1", 2.5).Omega1 == 2.5


def test_branch_zero_keeps_the_half_period_symmetry_and_the_switched_branch_breaks_it(one_to_one):
    # (phi, u)(t) -> (-phi, u)(t + T/2): x(T/2) = S x(0), S = diag(-1, -1, 1, 1), on the
    # absorber-at-rest branch; not on the absorber-active one
    from pendabsorb.integrate import integrate_raw
    from pendabsorb.model import equations as models

    p, w1, c = one_to_one
    S = np.array([-1.0, -1.0, 1.0, 1.0])

    def asym(B, i):
        P = params_with(p, "Omega1", float(B.lam[i]))
        T = 2 * math.pi / B.lam[i]
        Y, n_out, status, *_ = integrate_raw(models.model_id("centered"), B.x0[i].copy(), models.pack(P, "centered"),
                                             np.array([0.0, 0.5 * T]), 1e-11, 1e-13)
        assert status == 0
        scale = np.array([B.phi_amp[i], B.phi_amp[i] * B.lam[i], B.u_amp[i], B.u_amp[i] * B.lam[i]])
        return float(np.max(np.abs(Y[-1] - S * B.x0[i]) / scale))

    B0, B1 = c.branches[0], c.branches[1]
    assert max(asym(B0, i) for i in range(0, len(B0), 40)) < 1e-6
    i1 = int(np.argmax(B1.u_amp))
    assert asym(B1, i1) > 0.1
    assert any("mirror image" in r["note"] for r in c.branch_points)


def test_a_branch_that_folds_back_to_the_start_is_joined_by_one_from_the_stop():
    # forcing high enough that the peak's fold lies below the range: the branch from the start
    # (lower, then middle branch) folds back and leaves through the start; the upper branch
    # crosses the whole range and is only reached from the stop
    p = preset("internal-1to1", "centered", eps=0.05).with_values(f_hat=14.0, c1_hat=0.5, c2_hat=0.5)
    w1 = p.omega_linear("centered")[0]
    lo, hi = 0.994 * w1, 1.002 * w1
    c = resonance_orbits(p, model="centered", vary="Omega1", start=lo, stop=hi, points=100, switch=False)
    assert c.status == "ok", c.message
    B0, B1 = c.branches[:2]
    assert B0.lam[-1] == pytest.approx(lo, rel=1e-12) and B0.indices("fold")
    assert c.parents[1] is None and B1.lam[0] == pytest.approx(hi, rel=1e-12)
    assert B1.lam[-1] == pytest.approx(lo, rel=1e-12)
    # at the start: branch 0 returns on the (unstable) middle branch, below the stable upper one
    assert not B0.stable[-1] and B1.stable[-1] and B1.phi_amp[-1] > B0.phi_amp[-1]
    assert B1.stable.all() and not B1.indices("fold")
