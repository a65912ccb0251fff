"""Browser tests of the page as a user drives it: the resonance curve's parameter, the share URL
after every kind of change, URLs typed or pasted by hand, the locked-absorber overlay.

Same server, browser and watch as tests/test_ui_browser.py (tests/browser_support.py): a console
error, a failed or outside request, or a traceback / ERROR line in the server's log fails a test.
"""

from __future__ import annotations

from urllib.parse import parse_qsl, urlparse

import numpy as np
import pytest

pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")

from browser_support import _col, _mst_available  # noqa: E402

_CURVE_AXIS = ("() => [...Bokeh.documents[0].all_models].find((m) => m.title && m.title.text "
               "&& m.title.text.startsWith('Resonance curve')).below[0].axis_label")


def _finite(a):
    return a[np.isfinite(a)]


def _curve_x(page):
    return _finite(_col(page, "x", "curve_s"))


def _wait_curve(page, test, timeout=120_000):
    """Wait until the MST curve's x values satisfy the JS predicate ``test(xs)`` (xs: finite x)."""
    page.wait_for_function(
        "() => { const xs = Array.from(Bokeh.documents[0].get_model_by_name('curve_s').data.x)"
        f".filter(Number.isFinite); return xs.length > 0 && ({test})(xs); }}", timeout=timeout)


def _query(page) -> dict:
    return dict(parse_qsl(urlparse(page.evaluate("() => window.location.href")).query))


def test_resonance_curve_vary_changes_label_and_range_without_server_error(open_page):
    """Choosing F then Omega under "resonance curve: vary": the axis says so and the curve is
    drawn over that parameter's range (the server logged a RuntimeError instead and the axis and
    the curve stayed on Ω₁; the fixture fails on any server-side traceback)."""
    if not _mst_available():
        pytest.skip("no perturbation engine: no MST curve to draw")
    page = open_page()
    _wait_curve(page, "(xs) => Math.min(...xs) > 1")  # Ω₁ around ω₁ ≈ 2.6 rad/s
    assert page.evaluate(_CURVE_AXIS) == "Ω₁ (rad/s)"
    page.locator(".ctl-vary select").select_option("F")
    page.wait_for_function(f"() => ({_CURVE_AXIS})() == 'F* (N m)'", timeout=30_000)
    _wait_curve(page, "(xs) => Math.max(...xs) < 0.1")  # F* from 0 to 3 F* (F* is ~1e-3 N m)
    assert _curve_x(page).min() == pytest.approx(0.0, abs=1e-12)
    page.locator(".ctl-vary select").select_option("Omega")
    page.wait_for_function(f"() => ({_CURVE_AXIS})() == 'Ω (rad/s)'", timeout=30_000)
    _wait_curve(page, "(xs) => Math.min(...xs) > 1")
    assert _query(page).get("vary") == "Omega"
