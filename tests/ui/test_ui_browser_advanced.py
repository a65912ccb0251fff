"""Browser tests of the "Advanced" card (order and ordering of damping) and "Watch it converge",
as a user drives them on the stress case of docs/physics.md §4: the primary preset with c2 = 0.05
held at eps = 0.05 (c2_hat = 20; tests/data/mst_order_c2.* is its sweep oracle).

Same server, browser and watch as tests/ui/test_ui_browser.py (tests/browser_support.py): a console
error, a failed or outside request, or a traceback / ERROR line in the server's log fails a test.
"""

from __future__ import annotations

import csv
from pathlib import Path
from urllib.parse import parse_qsl, urlencode, urlparse

import numpy as np
import pytest

from pendabsorb.model.presets import preset
from pendabsorb.ui.state import COMMON, PHYSICAL, LabState, short

pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")

from browser_support import _col, _text  # noqa: E402

# the preset's O(1) hatted values at eps = 0.05, with c2 = 0.05 (the page takes it in the physical form:
# c2_hat = 20 is beyond the scaled slider's range)
STRESS = preset("primary", "centered", eps=0.05).with_values(c2_hat=20.0)
ORACLE = Path(__file__).parents[1] / "data" / "mst_order_c2.csv"


def _oracle_peak() -> float:
    """The full equations' primary-resonance peak: the largest settled phi amplitude of the up/down sweeps."""
    with open(ORACLE, encoding="utf-8") as fh:
        return max(float(r["phi_amp"]) for r in csv.DictReader(fh))


def _stress_url(server) -> str:
    vals = LabState.values_from(STRESS)
    q = [("preset", "primary"), ("entry", "physical")] + [(k, short(vals[k])) for k in COMMON + PHYSICAL]
    return server + "?" + urlencode(q)


def _query(page) -> dict:
    return dict(parse_qsl(urlparse(page.evaluate("() => window.location.href")).query))


def _peak(page) -> float:
    ys = np.concatenate([_col(page, "y", k) for k in ("curve_s", "curve_u")])
    ys = ys[np.isfinite(ys)]
    return float(ys.max()) if ys.size else float("nan")


def _wait_peak_change(page, before, timeout=60_000):
    page.wait_for_function(
        "(b) => { const ys = ['curve_s', 'curve_u'].flatMap((k) => Array.from("
        "Bokeh.documents[0].get_model_by_name(k).data.y)).filter(Number.isFinite); "
        "return ys.length > 0 && Math.abs(Math.max(...ys) - b) > 1e-9 * Math.abs(b); }", arg=before, timeout=timeout)


def _wait_curve(page, timeout=60_000):
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('curve_s').data.y.length > 0", timeout=timeout)


def _pick(page, control, index):
    page.locator(f".ctl-{control} button").nth(index).click()


def test_order_4_and_c2_at_eps_change_the_peak_the_recommendation_and_the_share_link(open_page, server):
    page = open_page(_stress_url(server))
    _wait_curve(page)
    validity = _text(page, ".validity")
    assert "c2_hat = 20" in validity and "Order c2 at eps instead" in validity and "with order=4" in validity
    peak3 = _peak(page)
    page.locator(".card-advanced .card-header").first.click()
    assert "order 3: precomputed" in _text(page, ".case-note")
    _pick(page, "order", 1)  # order 4: the absorber's lagging response reaches the pendulum one order on
    page.wait_for_function("() => window.location.search.includes('order=4')", timeout=10_000)
    _pick(page, "c2-order", 1)  # c2 at eps: c2_hat = 1
    _wait_peak_change(page, peak3)
    page.wait_for_function("() => !window.__deepText().includes('c2_hat = 20')", timeout=60_000)
    peak4 = _peak(page)
    # the known answer (sweeps of the full equations): order 3 with c2 at eps^2 overshoots the peak by
    # several per cent (docs/physics.md §4); order 4 with c2 at eps is within 0.5 % (issue 22's acceptance)
    full = _oracle_peak()
    assert peak3 > 1.05 * full
    assert peak4 == pytest.approx(full, rel=5e-3)
    assert "c2_hat" not in _text(page, ".validity")  # the recommendation is followed: gone
    assert "order 4, c2 at ε: precomputed" in _text(page, ".case-note")
    q = _query(page)  # the share link carries them
    assert q["order"] == "4" and q["ordering"] == "c2=1"


def test_a_fresh_page_restores_order_and_ordering_from_its_address_and_refuses_a_case_not_precomputed(
        open_page, server):
    page = open_page(_stress_url(server) + "&order=4&ordering=c2%3D1")
    _wait_curve(page)
    page.locator(".card-advanced .card-header").first.click()
    assert "order 4, c2 at ε: precomputed" in _text(page, ".case-note")
    assert page.locator(".ctl-order button.bk-active").first.inner_text().strip() == "4"
    assert page.locator(".ctl-c2-order button.bk-active").first.inner_text().strip() == "ε"
    assert "c2_hat" not in _text(page, ".validity")
    assert _peak(page) == pytest.approx(_oracle_peak(), rel=5e-3)
    # order 5 with c2 at eps is not precomputed: said in words, no perturbation solution derived
    _pick(page, "order", 2)
    page.wait_for_function("() => window.__deepText().includes('order 5 with c2 at ε is not precomputed')",
                           timeout=30_000)
    assert _query(page)["order"] == "5"


def test_a_garbage_order_or_ordering_in_the_address_is_refused_by_name(open_page, server):
    page = open_page(server + "?order=7&ordering=c9%3D1")
    note = _text(page, ".url-note")
    assert "order = '7' (3, 4 or 5)" in note
    assert "ordering = 'c9=1' (c1=1, c2=1 or c1=1,c2=1" in note
    assert "order=" not in _query(page) or _query(page).get("order") != "7"


def test_watch_it_converge_shows_three_orders_closing_in_on_the_full_equations(open_page, server):
    page = open_page(_stress_url(server))
    page.locator(".ctl-convergence button").first.click()
    page.locator(".convergence-table tbody tr").nth(2).wait_for(timeout=60_000)
    rows = page.locator(".convergence-table tbody tr")
    assert rows.count() == 3
    cells = [[c.strip() for c in rows.nth(i).inner_text().split("\t")] for i in range(3)]
    assert [c[0] for c in cells] == ["3", "4", "5"]
    err = [float(c[1]) for c in cells]  # max |dphi| over the window (rad)
    assert err[1] < err[0] and err[2] < err[1]
    du = [float(c[3]) for c in cells]
    assert du[1] < du[0] / 5  # the absorber's error drops by an order of magnitude at order 4
    # the full equations' settled amplitude in the status line is the sweep oracle's at Omega1 = omega1
    status = _text(page, ".convergence-status")
    amp = float(status.split("steady φ amplitude ")[1].split(" rad")[0])
    with open(ORACLE, encoding="utf-8") as fh:
        at_tuning = [float(r["phi_amp"]) for r in csv.DictReader(fh)
                     if r["direction"] == "up" and float(r["ratio"]) == 1.0]
    assert amp == pytest.approx(at_tuning[0], rel=1e-3)
