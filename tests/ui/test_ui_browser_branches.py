"""Browser test: the resonance figure as a user sees it holds every branch, its stability, the BP
and the out-of-range stretch; the full-equation overlay streams the switched branches too, and
Cancel still keeps the points so far (the overlay's oracle check: tests/ui/test_ui_branches.py).
Read from the page's Bokeh document (named sources, the legend's items).  Same server, browser
and page watch as tests/ui/test_ui_browser.py (no console errors, no failed or outside requests, no
traceback or ERROR in the server's log).

Known answers: ``tests/data/oracle_1to1.csv`` (settled sweeps of the full equations: the
absorber-active state, u ≈ 0.157 m, for Ω1/ω1 in 0.99936 … 0.99957) and the documented range of
the expansion (a1 ≲ 2.5, docs/physics.md §6; the scaled amplitude is about φ/ε)."""

from __future__ import annotations

import time
from urllib.parse import urlencode

import numpy as np
import pytest

pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")

from browser_support import ARTIFACTS, _col, _text  # noqa: E402  (the fixtures come from conftest.py)

W1 = 2.5573423705088847  # ω1 of the centered internal-1to1 preset (tests/data/oracle_1to1.json)
_N = "() => Bokeh.documents[0].get_model_by_name('full_points').data.x.length"
# the resonance figure's legend: label -> shown (a LegendItem has no name; found by its properties)
_LEGEND = """() => Object.fromEntries(Array.from(Bokeh.documents[0]._all_models.values())
    .filter(m => m.type === 'LegendItem').map(m => [m.label.value, m.visible]))"""


def _url(server, **q):
    return server + "?" + urlencode(q)


def _branches(page, *sources):
    b = np.concatenate([_col(page, "branch", s) for s in sources])
    return set(b[np.isfinite(b)].astype(int))


def test_one_to_one_branches_bp_and_the_full_equation_overlay(open_page, server):
    page = open_page(_url(server, preset="internal-1to1", model="centered", resonance="primary,internal-1to1",
                          eps=0.05, c1_hat=0.5, c2_hat=0.5, f_hat=6, Omega1=round(0.9994 * W1, 6), full_points=40))
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('branch_points').data.x.length > 0",
                           timeout=120_000)
    assert len(_branches(page, "curve_s", "curve_u")) >= 2
    labels = page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name('branch_points').data.label)")
    assert labels and set(labels) == {"BP"}
    # the absorber-active state on a stable stretch of the u curve, inside the oracle's window
    x, y = _col(page, "x", "curve_s2"), _col(page, "y", "curve_s2")
    r = x / W1
    inside = (r > 0.99937) & (r < 0.99956) & np.isfinite(y)
    # (other stable states there too: the up sweep's other branch has u of a few mm)
    assert np.sum(np.abs(y[inside] - 0.157) < 0.03 * 0.157) >= 5, y[inside]
    leg = page.evaluate(_LEGEND)
    assert leg["BP: branch point (another branch starts)"] and leg["fold (jump)"]
    assert not any(v for k, v in leg.items() if k.startswith("full eqs"))  # nothing of them drawn yet
    msg = _text(page, ".curve-msg")
    assert "branch point" in msg
    # the stretch beyond the expansion's range (a1 ≈ 4.7 on the symmetric branch at f̂ = 6) is
    # banded and its reason said (the pivot case of tests/ui/test_ui_branches.py)
    yo = _col(page, "y", "curve_out")
    yo = yo[np.isfinite(yo)] / 0.05
    assert len(yo) > 0 and np.sum(yo > 2.5) >= 0.8 * len(yo)
    assert leg["grey band: outside the expansion's range"]
    assert "outside the expansion" in msg and "not reliable" in msg and "for Ω₁ from" in msg

    # the full equations: every branch streams, the BP is marked
    page.locator(".full-compute button").first.click()
    page.wait_for_function(f"() => ({_N})() > 0", timeout=120_000)
    page.wait_for_function("() => window.__deepText().includes('s elapsed — done')", timeout=120_000)
    n = page.evaluate(_N)
    assert len(_branches(page, "full_points")) >= 2
    texts = page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name('full_labels').data.text)")
    assert "BP" in texts and "fold" in texts
    msg = _text(page, ".full-msg")
    assert "branches" in msg and "branch point" in msg
    page.locator(".full-msg").first.scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "dashboard_branches.png"))
    assert all(v for k, v in page.evaluate(_LEGEND).items() if k.startswith("full eqs"))

    # Cancel a second, denser run once its points stream: the points so far stay
    box = page.locator(".ctl-full-points input").first
    box.fill("400")
    box.press("Enter")
    time.sleep(0.5)
    page.locator(".full-compute button").first.click()
    page.wait_for_function(f"() => ({_N})() > 0 && ({_N})() < {n}", timeout=120_000)  # cleared, then streaming
    page.locator(".full-cancel button").first.click()
    page.wait_for_function("() => window.__deepText().includes('s elapsed — cancelled')", timeout=120_000)
    k = page.evaluate(_N)
    assert k >= 1
    time.sleep(1.0)
    assert page.evaluate(_N) == k  # nothing arrives after the cancel
    msg = _text(page, ".full-msg")
    assert "cancelled on branch" in msg and "kept" in msg
