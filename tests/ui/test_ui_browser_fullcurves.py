"""Browser test of the full-equation overlay: Compute streams points and the progress reaches done;
Cancel stops a second (longer) run and keeps its points.  Same server, browser and page watch as
tests/ui/test_ui_browser.py (no console errors, no failed or outside requests)."""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")

from browser_support import ARTIFACTS, _text  # noqa: E402  (the fixtures come from conftest.py)

_N = "() => Bokeh.documents[0].get_model_by_name('full_points').data.x.length"


def test_compute_streams_points_then_cancel_stops_a_second_run(open_page):
    page = open_page()
    assert page.evaluate(_N) == 0
    page.locator(".full-compute button").first.click()
    page.wait_for_function(f"() => ({_N})() > 0", timeout=180_000)
    page.wait_for_function("() => window.__deepText().includes('s elapsed — done')", timeout=180_000)
    n = page.evaluate(_N)
    assert n > 20
    prog = _text(page, ".full-progress-text")
    assert f"{n} periodic orbits" in prog and "done" in prog and " / " not in prog  # orbits, not "of 120"
    assert "reached the end of the range at Ω₁ = " in _text(page, ".full-msg")  # in words, not "lam = …"
    fills = page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name('full_points').data.fill)")
    assert set(fills) <= {0.0, 1.0} and 1.0 in fills  # stable points filled
    labels = page.evaluate("() => Array.from(Bokeh.documents[0].get_model_by_name('full_labels').data.text)")
    assert "fold" in labels
    page.locator(".full-discrepancy").first.scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "dashboard_fullcurves.png"), full_page=True)

    # second run: the settled sweep (slow: settling every value), cancelled once points stream
    page.locator(".ctl-full-method select").select_option("settled up/down sweep")
    time.sleep(0.5)
    page.locator(".full-compute button").first.click()
    page.wait_for_function(f"() => ({_N})() > 0 && ({_N})() < {n}", timeout=180_000)  # cleared, then streaming
    page.locator(".full-cancel button").first.click()
    page.wait_for_function("() => window.__deepText().includes('s elapsed — cancelled')", timeout=180_000)
    k = page.evaluate(_N)
    assert 1 <= k < 48  # 24 values up and down (the sweep's default): stopped early, the points shown are kept
    assert f"{k} of 48 sweep values" in _text(page, ".full-msg")  # the summary counts what is shown
    time.sleep(1.0)
    assert page.evaluate(_N) == k  # nothing arrives after the cancel
    assert "kept" in _text(page, ".full-msg")


def test_poincare_card_renders_its_section_when_opened(open_page):
    page = open_page()
    sec = "() => Bokeh.documents[0].get_model_by_name('poincare')"
    assert page.evaluate(sec) is None  # collapsed and empty: its figures are not in the page yet
    page.locator(".poincare-card .card-header").first.click()
    page.wait_for_function(f"() => ({sec})() && ({sec})().data.phi.length > 0", timeout=180_000)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('spectrum').data.omega.length > 0",
                           timeout=180_000)
    assert "periodic" in _text(page, ".section-kind") or "transient" in _text(page, ".section-kind")
    canvases = page.locator(".poincare-card canvas")
    boxes = [canvases.nth(i).bounding_box() for i in range(canvases.count())]
    assert len([b for b in boxes if b and b["width"] > 150 and b["height"] > 150]) >= 3, boxes
