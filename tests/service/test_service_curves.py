"""The service's curve and LaTeX jobs and its helper pool: one cache, cancellation, budget, error path.

Known answers: the engine's own resonance curve and modulation equations (called directly), and
fake futures standing in for the helper processes (so nothing here spawns an interpreter).
"""

from __future__ import annotations

import pickle
import threading
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import pytest

from pendabsorb import ParameterError, Parameters, perturbation
from pendabsorb.service import curves, limits, workers


def _request(**kw):
    p = kw.pop("params", Parameters.preset("primary", "centered"))
    args = dict(model="centered", resonance="primary", vary="Omega1", start=0.95 * p.Omega1, stop=1.05 * p.Omega1,
                points=40)
    args.update(kw)
    return curves.CurveRequest(p, **args)


def test_curve_is_the_engines_and_a_repeat_comes_from_the_cache():
    req = _request()
    service = curves.CurveService(sync=True)
    res = service.curve(req, None)
    ref = perturbation.resonance_curve(req.params, model="centered", resonance="primary", vary="Omega1",
                                       start=req.start, stop=req.stop, points=40)
    assert res.status == "ok" and res.message == "" and res.error is None
    assert [list(b.phi_amp) for b in res.curve.branches] == [list(b.phi_amp) for b in ref.branches]
    assert res.counts["branches"] == ref.counts["branches"] and res.counts["compute_seconds"] >= 0
    assert res.parameters == req.params.as_dict()
    assert service.curve(req, None) is res
    assert service.counts["curves_computed"] == 1 and service.counts["curve_cache_hits"] == 1


def test_no_curve_for_the_linear_model_or_nothing_driven():
    service = curves.CurveService(sync=True)
    assert service.curve(_request(model="linear"), None).status == "not_applicable"
    unforced = Parameters.preset("primary", "centered").with_values(F=0.0, a=0.0, b=0.0)
    res = service.curve(_request(params=unforced), None)
    assert (res.status, res.message, res.curve) == ("not_applicable", "unforced", None)
    assert service.counts["curves_computed"] == 0
    with pytest.raises(ParameterError, match="vary"):
        _request(vary="k1")


def test_a_refused_curve_carries_the_parameter_error_and_is_not_cached():
    req = _request(start=-1.0, stop=1.0)  # a negative forcing frequency: the engine refuses it by name
    service = curves.CurveService(sync=True)
    res = service.curve(req, None)
    assert res.status == "refused" and isinstance(res.error, ParameterError) and res.curve is None
    assert pickle.loads(pickle.dumps(res)).error.name == res.error.name  # it survives the helper process
    assert service.cached_curve(req) is None


def test_a_curve_over_the_compute_budget_says_so_in_its_counts(monkeypatch):
    """The engine's curve has no stop hook: the budget is measured, and the curve still shown."""
    ticks = iter(float(i) for i in range(10**6))  # every deadline read advances 1 s of "compute"
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "0.5")
    monkeypatch.setattr(limits.Limits, "deadline", lambda self, *_: limits.Deadline(self.compute_budget_s,
                                                                                    lambda: next(ticks)))
    res = curves.CurveService(sync=True).curve(_request(), None)
    assert res.status == "ok" and res.curve is not None and res.counts["over_budget"] is True
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "86400")
    assert curves.CurveService(sync=True).curve(_request(), None).counts["over_budget"] is False


def test_latex_blocks_are_the_engines_equations():
    res = curves.CurveService(sync=True).latex(curves.LatexRequest("centered", "primary"), None)
    tex = perturbation.modulation_equations("centered", "primary").latex()
    assert res.status == "ok" and res.blocks == curves.katex_blocks(tex)
    assert res.blocks[0] == "Scaled equations:" and all(b.startswith("$$") for b in res.blocks if not b.endswith(":"))
    failed = curves.CurveService(sync=True).latex(curves.LatexRequest("linear", "primary"), None)
    assert failed.status == "failed" and failed.blocks == [] and failed.error is not None
    assert curves.katex_blocks("% Title\n\\[a = b\\]\n\n") == ["Title:", "$$a = b$$"]


class _FakeTask:
    def __init__(self, fn, arg, on_done):
        self.fn, self.arg, self.on_done, self.cancelled = fn, arg, on_done, False

    def cancel(self):
        self.cancelled = True
        return True


def test_a_superseded_curve_is_dropped_and_never_reported(monkeypatch):
    sent = []

    def fake_submit(fn, arg, on_done):
        sent.append(_FakeTask(fn, arg, on_done))
        return sent[-1]

    monkeypatch.setattr(workers, "submit", fake_submit)
    shown = []
    service = curves.CurveService()
    old, new = _request(), _request(stop=1.1 * _request().params.Omega1)
    assert service.curve(old, shown.append) is None and service.curve(new, shown.append) is None
    assert sent[0].cancelled and not sent[1].cancelled  # the older job, not started, is dropped
    sent[1].on_done(sent[1].fn(sent[1].arg))
    sent[0].on_done(sent[0].fn(sent[0].arg))  # it ran anyway (already started): cached, not shown
    assert [r.request for r in shown] == [new]
    assert service.cached_curve(old) is not None
    # the helper pool itself failing is a result in words, not an exception of the page
    service.curve(_request(stop=1.2 * old.params.Omega1), shown.append)
    sent[2].on_done(RuntimeError("helper processes unavailable"))
    assert shown[-1].status == "failed" and "unavailable" in shown[-1].message


def test_a_job_whose_helper_died_is_sent_once_more(monkeypatch):
    futures = []

    def fake_pool_submit(fn, arg):
        futures.append(Future())
        return futures[-1]

    monkeypatch.setattr(workers, "_pool_submit", fake_pool_submit)
    got = []
    task = workers.submit(abs, -1, got.append)
    futures[0].set_exception(BrokenProcessPool("a helper died"))
    assert len(futures) == 2 and task.retried and got == []  # re-sent to a fresh pool, nothing shown yet
    futures[1].set_result(1)
    assert got == [1]
    again = workers.submit(abs, -2, got.append)
    futures[2].set_exception(BrokenProcessPool("died"))
    futures[3].set_exception(BrokenProcessPool("died again"))  # only once: then it is the outcome
    assert len(futures) == 4 and isinstance(got[-1], BrokenProcessPool) and again.done()
    n = len(got)
    cancelled = workers.submit(abs, -3, got.append)
    assert cancelled.cancel() and cancelled.cancelled() and cancelled.done()
    assert len(got) == n  # a cancelled job is never reported


class _Odd(Exception):
    """An exception that cannot cross a process boundary (it holds a lock)."""

    def __init__(self, a, b):
        super().__init__(f"{a} {b}")
        self.lock = threading.Lock()


def _raise_odd(_):
    raise _Odd(1, 2)


def test_an_unpicklable_exception_travels_as_its_type_and_text(monkeypatch):
    with pytest.raises(RuntimeError, match="_Odd: 1 2"):
        workers._helper_call(_raise_odd, None)
    with pytest.raises(ParameterError):
        workers._helper_call(lambda _: (_ for _ in ()).throw(ParameterError("eps", 9, "0 < eps <= 0.5")), None)
    for raw, n in (("3", 3), ("0", 1), ("99", 8), ("x", 1)):
        monkeypatch.setenv("PENDABSORB_HELPER_PROCS", raw)
        assert workers.helper_count() == n
