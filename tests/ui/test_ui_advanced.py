"""The "Advanced" card's state and address, and "Watch it converge" against the CLI, without a
browser (a synchronous App; docs/physics.md §4's stress case: c2_hat = 20 at eps = 0.05)."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from pendabsorb.cli import main as cli_main
from pendabsorb.model.presets import preset
from pendabsorb.ui.app import App
from pendabsorb.ui.state import LabState, parse_url, url_query

STRESS = preset("primary", "centered", eps=0.05).with_values(c2_hat=20.0)


def test_the_address_holds_order_and_ordering_only_when_not_the_default_and_reads_them_back():
    st = LabState()
    assert "order" not in url_query(st) and "ordering" not in url_query(st)
    st.param.update(order=5, c1_order=1, c2_order=1)
    q = url_query(st)
    assert "order=5" in q and "ordering=c1%3D1%2Cc2%3D1" in q
    values, problems = parse_url(q)
    assert not problems and values["order"] == 5 and values["ordering"] == {"c1_order": 1, "c2_order": 1}
    assert st.ordering() == (("c1", 1), ("c2", 1)) and st.request().order == 5


@pytest.mark.parametrize("query, words", [
    ("order=7", "order = '7' (3, 4 or 5)"), ("order=4.0", "order = '4.0'"),
    ("ordering=c2%3D3", "ordering = 'c2=3' (c1=1, c2=1"), ("ordering=f%3D1", "ordering = 'f=1'"),
    ("ordering=c2%3D1%2Cc2%3D2", "ordering = 'c2=1,c2=2'"), ("ordering=c2", "ordering = 'c2'"),
])
def test_a_bad_order_or_ordering_in_the_address_is_refused_by_name_and_range(query, words):
    values, problems = parse_url(query)
    assert not values and len(problems) == 1 and problems[0].startswith(words)


def _cli_table():
    s = STRESS.scaled
    args = ["convergence", "--preset", "primary", "--set", "eps=0.05"]
    args += [a for k in ("c1_hat", "c2_hat", "f_hat", "gamma0") for a in ("--set", f"{k}={getattr(s, k)!r}")]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli_main(args + ["--json"]) == 0
    return json.loads(buf.getvalue())


def test_the_page_convergence_table_is_the_cli_table():
    app = App(sync=True)
    try:
        app.state.param.update(entry="physical")
        app.state.param.update(**LabState.values_from(STRESS))
        assert app.params == STRESS
        app.convergence.compute()
        res = app.convergence.result
        assert res.status == "ok", res.message
        cli = _cli_table()
        assert cli["full_phi_amp"] == pytest.approx(res.table.full_phi_amp, rel=1e-9)
        assert [r["order"] for r in cli["rows"]] == [r.order for r in res.table.rows] == [3, 4, 5]
        for r, c in zip(res.table.rows, cli["rows"]):
            for k in ("phi_error", "u_error", "steady_phi_amp"):
                assert getattr(r, k) == pytest.approx(c[k], rel=1e-9), (r.order, k)
        # and the view shows those numbers
        table = app.convergence.view.table.object
        assert f"{res.table.rows[1].phi_error:.3e}" in table and table.count("<tr>") == 4
    finally:
        app._shutdown()
