"""Errors cross process boundaries intact: pickling, and a ProcessPoolExecutor that carries them."""

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from pendabsorb.errors import ParameterError, PendabsorbError
from pendabsorb.service.limits import BudgetExceeded, Limits

CASES = [
    lambda: PendabsorbError("something went wrong"),
    lambda: ParameterError("k1", -3.0, "k1 > 0 N/m"),
    lambda: ParameterError("--out", "/nonexistent/x.csv", "a writable path", "No such file or directory"),
    lambda: ParameterError("model", "linear", "one of printed, centered, exact"),
    lambda: ParameterError("x\ny", {"nested": [1, 2]}, "a name"),
    lambda: BudgetExceeded(30.0, 31.5, "the sweep"),
]


def _fields(e):
    return {k: getattr(e, k, None) for k in ("name", "value", "allowed", "hint", "elapsed_s")}


def _raise(k):
    raise CASES[k]()


def _every_error_class():
    out, todo = set(), [PendabsorbError]
    while todo:
        c = todo.pop()
        out.add(c)
        todo += c.__subclasses__()
    return out


@pytest.mark.parametrize("k", range(len(CASES)))
def test_errors_round_trip_through_pickle(k):
    e = CASES[k]()
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is type(e)
    assert str(back) == str(e) and back.args == e.args
    assert _fields(back) == _fields(e)


def test_every_error_class_is_covered():
    import pendabsorb.service.limits  # noqa: F401 - defines BudgetExceeded

    ours = {c for c in _every_error_class() if c.__module__ in ("pendabsorb.errors", "pendabsorb.service.limits")}
    assert {type(c()) for c in CASES} >= ours


def test_an_unpicklable_value_travels_as_its_repr():
    e = ParameterError("f", lambda: 0, "a number")
    back = pickle.loads(pickle.dumps(e))
    assert str(back) == str(e) and isinstance(back.value, str) and "lambda" in back.value


def test_errors_raised_in_a_process_pool_reach_the_caller_and_leave_the_pool_working():
    with ProcessPoolExecutor(max_workers=1) as pool:
        for k in range(len(CASES)):
            fut = pool.submit(_raise, k)
            with pytest.raises(type(CASES[k]())) as info:
                fut.result(timeout=60)
            assert str(info.value) == str(CASES[k]())
            assert _fields(info.value) == _fields(CASES[k]())
        # the pool is not broken: later work still runs
        assert pool.submit(Limits().describe).result(timeout=60) == Limits().describe()
