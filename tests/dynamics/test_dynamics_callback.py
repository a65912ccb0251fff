"""The one progress-and-stop callback ``on_point(value, record)`` (pendabsorb.dynamics.callback):
returning False after the k-th kept point stops continuation, the orbit tracker, the orbit curves
and the sweeps there, with status "stopped" and exactly those k points kept."""

import numpy as np
import pytest

from pendabsorb.dynamics.continuation import ContinuationOptions, continuation
from pendabsorb.dynamics.orbits import follow_orbits, resonance_orbits
from pendabsorb.dynamics.sweeps import SweepOptions, sweep
from pendabsorb.model.presets import preset


def _stop_after(k, seen):
    def on_point(value, record):
        seen.append((value, record))
        return len(seen) < k  # False at the k-th point

    return on_point


def test_continuation_stops_after_k_points():
    seen = []
    br = continuation(lambda x, lam: np.array([x[0] ** 3 - x[0] - lam]), [-1.3], -1.0, 1.0,
                      ContinuationOptions(ds=0.05), on_point=_stop_after(4, seen))
    assert br.status == "stopped" and len(br) == 4 == len(seen)
    np.testing.assert_array_equal([v for v, _ in seen], br.lam)
    for v, r in seen:  # each record's solution solves x^3 - x = lam at its value
        assert r["x"][0] ** 3 - r["x"][0] == pytest.approx(v, abs=1e-9)


@pytest.fixture(scope="module")
def linear():
    p = preset("primary", "linear", eps=0.1)
    return p, p.Omega1


def test_orbit_tracker_stops_after_k_orbits(linear):
    p, w1 = linear
    seen = []
    br = follow_orbits(p, model="linear", vary="Omega1", start=0.9 * w1, stop=1.1 * w1, points=60,
                       on_point=_stop_after(3, seen))
    assert br.status == "stopped" and len(br) == 3 == len(seen)
    np.testing.assert_array_equal([v for v, _ in seen], br.lam)
    np.testing.assert_array_equal(np.array([r["x"] for _, r in seen]), br.x0)
    assert [r["index"] for _, r in seen] == [0, 1, 2]


def test_orbit_curve_stops_after_k_orbits_and_names_the_branch(linear):
    p, w1 = linear
    seen = []
    c = resonance_orbits(p, model="linear", vary="Omega1", start=0.9 * w1, stop=1.1 * w1, points=30,
                         on_point=_stop_after(3, seen))
    assert c.status == "stopped" and sum(len(b) for b in c.branches) == 3 == len(seen)
    assert [r["branch"] for _, r in seen] == [0, 0, 0]


def test_sweep_reports_every_value_and_stops_after_k():
    # heavy damping: each value settles in a few chunks
    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=20.0, c2_hat=20.0)
    values = p.Omega1 * np.array([0.99, 1.01])
    seen = []
    r = sweep(p, model="centered", vary="Omega1", values=values, options=SweepOptions(settle_tol=1e-4),
              on_point=_stop_after(3, seen))
    assert r.status == "stopped" and r.n_points == 3 == len(seen)
    assert [rec["direction"] for _, rec in seen] == ["up", "up", "down"]
    np.testing.assert_array_equal([v for v, _ in seen], [values[0], values[1], values[1]])
    assert len(r.up) == 2 and len(r.down) == 1
    np.testing.assert_array_equal([rec["phi_amp"] for _, rec in seen[:2]], r.up.phi_amp)
    assert [(rec["done"], rec["total"]) for _, rec in seen] == [(1, 4), (2, 4), (3, 4)]
    np.testing.assert_array_equal(seen[2][1]["x"], r.down.states[0])
