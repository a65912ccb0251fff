"""The service's convergence job and the MST case fields of its requests (docs/physics.md §4):
one hashable spelling per case, and a case not precomputed refused in words, never derived.
(The page's table against ``pendabsorb convergence``: tests/ui/test_ui_advanced.py.)"""

from __future__ import annotations

import pytest

from pendabsorb.errors import ParameterError
from pendabsorb.model.parameters import Parameters
from pendabsorb.service import RunRequest
from pendabsorb.service.convergence import ConvergenceRequest, convergence_job
from pendabsorb.service.curves import CurveRequest, LatexRequest, latex_job

# the stress case of docs/physics.md §4: c2 = 0.05 held at eps = 0.05 (c2_hat = 20)
STRESS = Parameters.preset("primary").with_values(eps=0.05, C2=0.05)


def test_requests_carry_order_and_ordering_in_one_hashable_spelling():
    a = RunRequest(STRESS, order=4, ordering={"c2": 1})
    b = RunRequest(STRESS, order=4, ordering=(("c2", 1),))
    assert a == b and hash(a) == hash(b) and a.ordering == (("c2", 1),)
    assert RunRequest(STRESS) != a  # a different cache entry
    assert RunRequest(STRESS, ordering={"c2": 2}).ordering == ()  # the default spelled out is the default
    c = CurveRequest(STRESS, "centered", "primary", "Omega1", 2.5, 2.6, order=4, ordering={"c2": 1})
    assert c.ordering == (("c2", 1),) and c != CurveRequest(STRESS, "centered", "primary", "Omega1", 2.5, 2.6)
    for bad in ({"order": 7}, {"ordering": {"c9": 1}}, {"ordering": {"f": 1}}):
        with pytest.raises(ParameterError) as err:
            RunRequest(STRESS, **bad)
        assert err.value.name in ("order", "ordering")


def test_a_case_not_precomputed_is_refused_in_words_not_derived():
    out = latex_job(LatexRequest("centered", "primary", order=5, ordering={"c2": 1}))
    assert out.status == "failed" and "a precomputed case" in out.message and out.blocks == []
    out = convergence_job(ConvergenceRequest(STRESS, ordering={"c2": 1}, orders=(5,), steady=False))
    assert out.status == "refused" and "order 5 with c2 at ε is not precomputed" in out.message
