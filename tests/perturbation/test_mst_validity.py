"""The validity rules of the multiple-scales solution, one threshold each (docs/physics.md §6)."""

import numpy as np
import pytest

from pendabsorb import perturbation as P
from pendabsorb.model.parameters import Parameters
from pendabsorb.perturbation import validity as V


@pytest.fixture(scope="module")
def primary():
    return Parameters.preset("primary", "centered")


def test_c2_hat_20_recommends_c2_at_eps(primary):
    # the ordering stress of docs/physics.md §4: c2 = 0.05 held at eps = 0.05
    p = primary.with_values(eps=0.05, C2=0.05 * primary.m, F=0.0)
    c2_hat = (0.05 * primary.m / primary.m) / 0.05**2  # c2 = C2/m, c2_hat = c2/eps^2
    found = V.hatted(p)
    assert [(f.rule, f.parameter) for f in found] == [("hatted", "c2_hat")]
    f = found[0]
    assert f.value == pytest.approx(c2_hat, rel=1e-12) and f.threshold == V.HATTED_MAX
    assert f.ordering == {"c2": 1} and f.order == 4
    assert "Order c2 at eps instead" in f.words and "ordering={'c2': 1}" in f.words and "absorber damping" in f.words
    # the remedy taken: no finding left for c2 (c2_hat = c2/eps = 1)
    assert V.hatted(p, ordering=f.ordering, order=f.order) == []


def test_recommendation_goes_as_low_as_needed(primary):
    # c1_hat = 200 at eps^2 is 10 at eps^1 (still > 5): eps is the lowest a damping may take
    e = 0.05
    p = primary.with_values(eps=e, c1_hat=200.0, c2_hat=1.0, f_hat=1.0)
    (f,) = V.hatted(p)
    assert f.parameter == "c1_hat" and f.ordering == {"c1": 1} and f.order is None
    # a drive gets no ordering (one at a lower power can be refused as non-uniform)
    (g,) = V.hatted(primary.with_values(f_hat=7.0))
    assert g.parameter == "f_hat" and g.ordering is None and "Lower the value" in g.words


def test_inside_every_threshold_no_finding(primary):
    p = primary  # the preset is built inside the expansion's assumptions
    assert V.hatted(p) == [] and V.detunings(p, "centered", "primary") == []
    s = P.solve(p, model="centered", resonance="primary", t_end=20.0, points=401)
    assert s.status == "ok" and s.findings == () and s.validity == []
    assert V.amplitudes(p.eps, float(np.max(s.a1)), float(np.max(s.a2))) == []
    assert V.mismatch(0.01, 1.0) == []


def test_thresholds_at_their_boundary(primary):
    up = 1 + 1e-12
    # hatted: eps = 0.5 and c2_hat = 5 are exact in binary
    p = primary.with_values(eps=0.5, c2_hat=5.0, phi0=0.5)
    assert V.hatted_values(p)["c2_hat"] == 5.0 and V.hatted(p) == []
    assert [f.parameter for f in V.hatted(p.with_values(c2_hat=5.0 * up))] == ["c2_hat"]
    # detuning, both signs
    assert V.detuning("sigma1", 5.0) == [] and V.detuning("sigma1", -5.0) == []
    assert [f.value for f in V.detuning("sigma1", -5.0 * up)] == [-5.0 * up]
    # amplitudes: the measured range a1 <= 2.5, a2 <= 5; the angle eps*a1 <= 0.5 rad
    assert V.amplitudes(0.1, 2.5, 5.0) == []
    assert [(f.rule, f.parameter) for f in V.amplitudes(0.1, 2.5 * up, 5.0 * up)] == [("amplitude", "a1"),
                                                                                     ("amplitude", "a2")]
    assert [f.rule for f in V.amplitudes(0.2, 2.5)] == [] and [f.rule for f in V.amplitudes(0.2, 2.5 * up)] == [
        "angle", "amplitude"]
    # mismatch of the page's two solutions: 20 % of the amplitude
    assert V.mismatch(0.2, 1.0) == [] and [f.value for f in V.mismatch(0.2 * up, 1.0)] == [0.2 * up]
    assert V.mismatch(float("nan"), 1.0) == [] and V.mismatch(1.0, 0.0) == []


def test_detunings_as_the_resonance_relations_scale_them(primary):
    w1, w2 = primary.omega_linear("centered")
    e = primary.eps
    p = primary.with_values(Omega1=w1 + 6.0 * e**2, Omega=w2 - 7.0 * e**2)
    (f,) = V.detunings(p, "centered", "primary")
    assert f.parameter == "sigma1" and f.value == pytest.approx(6.0, rel=1e-9)
    (g,) = V.detunings(p, "centered", "pivot-absorber")
    assert g.parameter == "sigma2" and g.value == pytest.approx(-7.0, rel=1e-9)
    # the 2:1 relation's detuning is scaled by eps, not eps^2
    s3 = (w2 - 2 * w1) / e
    assert abs(s3) > 5  # the primary preset is not tuned 2:1
    got = {f.parameter: f.value for f in V.detunings(p, "centered", "internal-2to1")}
    assert got == {"sigma3": pytest.approx(s3, rel=1e-9)}


def test_each_rule_once_and_the_engine_shows_its_words(primary):
    p = primary.with_values(eps=0.05, C2=0.05 * primary.m)
    s = P.solve(p, model="centered", resonance="primary", t_end=5.0, points=101)
    keys = [(f.rule, f.parameter) for f in s.findings]
    assert len(keys) == len(set(keys)) and ("hatted", "c2_hat") in keys
    assert s.validity == [f.words for f in s.findings]
    # a caller adding the same rule again (the service's hatted check) shows it once
    assert V.words(list(s.findings) + V.hatted(p)) == s.validity


def test_a_time_solution_beyond_the_measured_amplitude_range_is_flagged(primary):
    # gamma0 = 3: the scaled amplitude starts near 3, inside every O(1) bound of 5 but beyond the
    # measured a1 <= 2.5 of steady states -- one range for curves and time solutions now
    p = primary.with_values(phi0=3.0 * primary.eps, dphi0=0.0)
    s = P.solve(p, model="centered", resonance="primary", t_end=10.0, points=201)
    a1 = float(np.max(s.a1))
    assert 2.5 < a1 < 5.0 and primary.eps * a1 < V.ANGLE_MAX
    assert [(f.rule, f.parameter) for f in s.findings] == [("amplitude", "a1")]
    assert s.status == "warning" and "a1 \u2272 2.5" in s.validity[0]


@pytest.mark.parametrize("order", [4, 5])
def test_a_drive_that_is_off_raises_no_small_divisor(primary, order):
    """With the pivot at rest (a = b = 0, Omega = 0) every omega1 +- Omega combination of the order-4
    and order-5 series equals omega1 exactly, but its term carries the pivot's amplitude: zero, so
    nothing was dropped and the page must not say so.  Set the pivot's amplitude and the same
    combination is a real dropped resonant term (a static tilt at Omega = 0): it is reported."""
    sol = P.solve(primary, resonance="primary", t_end=5, points=11, order=order)
    assert [f for f in sol.findings if f.rule == "small_divisor"] == []
    tilted = primary.with_values(a=1e-3)
    sol = P.solve(tilted, resonance="primary", t_end=5, points=11, order=order)
    small = [f for f in sol.findings if f.rule == "small_divisor"]
    assert small and all(f.value < V.SMALL_DIVISOR_TOL for f in small)
