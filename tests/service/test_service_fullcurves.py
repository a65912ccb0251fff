"""The full-equation curve service without a page: requests, refusals as types, cancel, budget.

Known answers: a request's refusal names its field (``ParameterError.name``); a job stopped at a
known point (its point callback holds it there while Cancel is pressed, as a student would) has
exactly the points it reported and says so; the same sweep run by ``sweeps.sweep`` directly gives
the same points (the service's one-call sweep streams, it does not recompute).
"""

from __future__ import annotations

import math
import pickle
import threading

import numpy as np
import pytest

from pendabsorb import Parameters
from pendabsorb.dynamics.sweeps import sweep
from pendabsorb.errors import ParameterError
from pendabsorb.service.fullcurves import (
    SYMBOL,
    FullCurveJob,
    FullCurveRequest,
    NotComputed,
    NotForced,
    OverCap,
    Runner,
)
from pendabsorb.service.limits import Limits


def _primary(method="sweep", points=10, **kw):
    p = Parameters.preset("primary", "centered")
    return FullCurveRequest(p, "centered", "Omega1", p.Omega1 - 0.08, p.Omega1 + 0.08, method, points, **kw)


@pytest.mark.parametrize("field, value", [("points", 5), ("points", 401), ("points", 12.0), ("points", True),
                                          ("method", "euler"), ("vary", "eps"), ("model", "rigid"),
                                          ("start", math.nan), ("stop", math.inf)])
def test_a_bad_request_names_its_field(field, value):
    p = Parameters.preset("primary", "centered")
    args = {"params": p, "model": "centered", "vary": "Omega1", "start": 2.4, "stop": 2.7, "method": "sweep",
            "points": 24, field: value}
    with pytest.raises(ParameterError) as err:
        FullCurveRequest(**args)
    assert err.value.name == field and repr(value) in str(err.value) and err.value.allowed
    with pytest.raises(ParameterError) as err:
        FullCurveRequest(**{**args, field: args[field], "params": "primary"})
    assert err.value.name == "params"


def test_refusals_are_types_with_their_fields():
    free = Parameters.preset("free", "centered")
    with pytest.raises(NotForced) as err:
        FullCurveJob(FullCurveRequest(free, "centered", "Omega1", 2.4, 2.7, "orbits", 20))
    assert err.value.vary == "Omega1" and err.value.value == 2.4 and "nothing drives" in err.value.words
    with pytest.raises(OverCap) as err:
        FullCurveJob(_primary(points=11), lim=Limits(max_sweep_points=10))
    e = err.value
    assert (e.name, e.value, e.cap, e.limit, e.env) == ("points", 11, 10, "max_sweep_points",
                                                         "PENDABSORB_MAX_SWEEP_POINTS")
    assert isinstance(e, NotComputed) and "at most 10 values per sweep direction" in e.words
    again = pickle.loads(pickle.dumps(e))  # from a helper process it arrives as itself
    assert type(again) is OverCap and (again.cap, again.env, again.words) == (e.cap, e.env, e.words)
    # an amplitude range from zero starts just inside it, where the torque drives the motion
    p = Parameters.preset("saturation", "centered")
    req = FullCurveRequest(p, "centered", "a", 0.0, 3 * p.a, "orbits", 20)
    lo, hi = req.computed_range()
    assert 0 < lo < 0.01 * hi and hi == 3 * p.a


def test_sweep_streams_every_value_of_one_call_and_cancel_stops_at_the_next_value():
    """Cancel pressed while the worker reports its third value: the job stops there, keeps the
    three, and they are the values sweeps.sweep computes for the same problem."""
    req = _primary(points=10)
    held, go = threading.Event(), threading.Event()
    seen = []

    def on_point(value, record):
        seen.append((value, record))
        if len(seen) == 3:
            held.set()
            go.wait(60)  # the student presses Cancel now

    runner = Runner(sync=False)
    job = runner.start(FullCurveJob(req, on_point=on_point))
    try:
        assert held.wait(120)
        job.cancel()
        go.set()
        assert job.wait(120)
    finally:
        go.set()
        runner.shutdown()
    res = job.result
    assert res.status == "cancelled" and res.stop == "cancelled" and len(job.points) == len(seen) == 3
    assert res.counts["points"] == 3 and res.message.startswith("3 of 20 sweep values (up, then down)")
    assert "no jump is marked" in res.message and not [t for *_, t in res.labels if "jump" in t]
    ref = sweep(req.params, model=req.model, vary=req.vary, values=np.linspace(req.start, req.stop, 10)[:3],
                direction="up")
    np.testing.assert_allclose([v for v, _ in seen], ref.up.values, rtol=0, atol=1e-15)
    np.testing.assert_allclose([r["phi"] for _, r in seen], ref.up.phi_amp, rtol=1e-9)
    assert [r["branch"] for _, r in seen] == [0, 0, 0]  # the up pass


def test_orbits_cancel_from_the_callback_keeps_what_was_done():
    req = _primary("orbits", 40)
    job = FullCurveJob(req, on_point=lambda v, r: None if len(job.points) < 5 else job.cancel())
    res = job.run()
    assert res.status == "cancelled" and len(job.points) == 5 and res.counts["orbits"] >= 5
    last = job.points[-1][0]
    assert f"cancelled on branch 0 at {SYMBOL['Omega1']} = {last:.4g}" in res.message
    assert res.parameters["method"] == "orbits" and res.parameters["Omega1"] == req.params.Omega1


def test_budget_stops_with_the_points_so_far():
    job = FullCurveJob(_primary(points=10), lim=Limits(compute_budget_s=0.01))
    res = job.run()
    assert res.status == "capped" and res.stop == "budget" and res.budget_s == 0.01
    assert 1 <= len(job.points) < 20 and res.message.startswith(f"{len(job.points)} of 20 sweep values")
