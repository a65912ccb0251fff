"""Browser tests of the page as a user drives it: the resonance curve's parameter, the share URL
after every kind of change, URLs typed or pasted by hand, the locked-absorber overlay.

Same server, browser and watch as tests/ui/test_ui_browser.py (tests/browser_support.py): a console
error, a failed or outside request, or a traceback / ERROR line in the server's log fails a test.
"""

from __future__ import annotations

import time
from urllib.parse import parse_qsl, urlparse

import numpy as np
import pytest

pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")

from browser_support import _col, _press_slider, _text, _wait_idle, _wait_new_run  # noqa: E402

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


def test_resonance_curve_vary_and_the_number_boxes_act_as_shown(open_page):
    """Choosing F then Omega under "resonance curve: vary": the axis says so and the curve is
    drawn over that parameter's range (the server logged a RuntimeError instead and the axis and
    the curve stayed on Ω₁; the fixture fails on any server-side traceback)."""
    page = open_page()
    assert page.evaluate(_CURVE_AXIS) == "Ω₁ (rad/s)"
    page.locator(".ctl-vary select").select_option("F")
    page.wait_for_function(f"() => ({_CURVE_AXIS})() == 'F* (N m)'", timeout=30_000)
    _wait_curve(page, "(xs) => Math.max(...xs) < 0.1")  # F* from 0 to 3 F* (F* is ~1e-3 N m)
    assert _curve_x(page).min() == pytest.approx(0.0, abs=1e-12)
    page.locator(".ctl-vary select").select_option("Omega")
    page.wait_for_function(f"() => ({_CURVE_AXIS})() == 'Ω (rad/s)'", timeout=30_000)
    _wait_curve(page, "(xs) => Math.min(...xs) > 1")
    assert _query(page).get("vary") == "Omega"
    _box_and_slider_share_one_range(page)


def _box_and_slider_share_one_range(page):
    """ε typed −1 said "Not applied" while the slider jumped to 0.01, and the slider ended at 0.3
    while the box took 0.5: now one range, shown under the slider, and a value outside it is
    refused in the control by name and range, leaving box, slider and plots as they were."""
    phi = _col(page, "phi")
    ctl = page.locator(".ctl-eps").first
    box, slider = ctl.locator("input.box"), ctl.locator("input[type=range]")
    assert (slider.get_attribute("min"), slider.get_attribute("max")) == ("0.01", "0.5")
    assert ctl.locator(".ends").inner_text().split() == ["0.01", "0.5"]
    box.fill("-1")
    box.press("Enter")
    note = ctl.locator(".note").inner_text()
    assert "ε" in note and "-1 is outside the allowed range, a number from 0.01 to 0.5" in note
    assert "value stays 0.1" in note and slider.input_value() == "0.1"
    time.sleep(0.5)  # had it been sent, the server would have answered by now
    assert "Not applied" not in page.evaluate("() => window.__deepText()")
    np.testing.assert_array_equal(_col(page, "phi"), phi)
    box.press("Escape")
    assert box.input_value() == "0.1" and ctl.locator(".note").inner_text() == ""
    box.fill("0.5")  # the slider's end is accepted by the box, and the slider follows
    box.press("Enter")
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('run').data.phi[0] != "
                           f"{float(phi[0])!r}", timeout=60_000)
    _wait_idle(page)
    assert slider.input_value() == "0.5" and _col(page, "phi")[0] == pytest.approx(0.5 * 0.5, rel=1e-6)
    assert _query(page)["eps"] == "0.5"


_TAP_POINT = """(frac) => {
  const fig = [...Bokeh.documents[0].all_models].find((m) => m.title && m.title.text
                                                      && m.title.text.startsWith('Resonance curve'));
  const roots = Bokeh.index instanceof Map ? [...Bokeh.index.values()] : Object.values(Bokeh.index);
  let v = null;
  for (const root of roots) { v = root.owner.find_one(fig); if (v) break; }
  v.canvas_view.el.scrollIntoView({block: 'center'});
  const r = v.canvas_view.el.getBoundingClientRect(), f = v.frame.bbox, px = f.x + frac * f.width;
  return {x: r.left + px, y: r.top + f.y + 0.85 * f.height, value: v.frame.x_scale.invert(px)};
}"""
_SELECTS = ("preset", "model", "resonance", "vary", "full-method")
_BOXES = ("eps", "Omega1", "Omega", "c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "t_end", "points")


def _controls(page) -> dict:
    """What the page's controls show: the menus, the locked box, the number boxes on screen."""
    out = {k: page.locator(f".ctl-{k} select").first.input_value() for k in _SELECTS}
    out["locked"] = page.locator(".ctl-locked input").first.is_checked()
    for k in _BOXES:
        out[k] = float(page.locator(f".ctl-{k} input.box").first.input_value())
    return out


def _assert_same_page(a, b):
    ca, cb = _controls(a), _controls(b)
    words = [k for k, v in ca.items() if not isinstance(v, float)]
    assert {k: ca[k] for k in words} == {k: cb[k] for k in words}
    assert {k: ca[k] for k in ca if k not in words} == pytest.approx({k: cb[k] for k in cb if k not in words},
                                                                    rel=1e-9)
    for col in ("phi", "v", "phi_m", "phi_l"):
        np.testing.assert_allclose(_col(b, col), _col(a, col), rtol=1e-5, atol=1e-7, equal_nan=True)


def _href(page) -> str:
    return page.evaluate("() => window.location.href")


def test_share_url_holds_the_state_after_every_kind_of_change(open_page):
    """After a slider release, a preset switch, a click on the resonance curve, a model switch, the
    locked box, a typed box in a card and the full-equation method, the address (read from
    window.location at once) holds the whole state; opened in a fresh page it shows the same
    controls and the same plotted data.  (The address lagged, or held only the last changed key,
    and the method was not in it.)"""
    page = open_page()
    q = _query(page)
    assert q["preset"] == "primary" and q["model"] == "centered" and q["points"] == "5000"  # whole, at load
    _press_slider(page, "eps")
    assert _query(page)["eps"] == "0.105"
    before = float(_col(page, "phi")[1])
    page.locator(".ctl-preset select").select_option("internal-2to1")
    _wait_new_run(page, before)
    q = _query(page)
    assert q["preset"] == "internal-2to1" and q["resonance"] == "primary,internal-2to1"
    assert "eps" not in q and "Omega1" not in q  # the preset's own values: its name restores them exactly
    # the preset's own curve is drawn (Omega1 within omega1 -+ 5 eps for a 2:1 tuning, not the
    # primary's -+ 8 eps^2), and its text above the figure no longer moves it
    _wait_curve(page, "(xs) => Math.max(...xs) - Math.min(...xs) > 0.5")
    page.wait_for_function("() => !window.__deepText().includes('computing steady states')", timeout=120_000)
    time.sleep(0.5)
    tap = page.evaluate(_TAP_POINT, 0.3)
    before = float(_col(page, "phi")[-1])  # the forcing frequency shows late in the run, not at t = 0.04 s
    page.mouse.click(tap["x"], tap["y"])
    page.wait_for_function(f"() => Bokeh.documents[0].get_model_by_name('run').data.phi.at(-1) != {before!r}",
                           timeout=60_000)
    _wait_idle(page)
    omega1 = float(_query(page)["Omega1"])
    assert omega1 == pytest.approx(tap["value"], abs=0.01)
    assert float(page.locator(".ctl-Omega1 input.box").first.input_value()) == pytest.approx(omega1, abs=1e-5)
    before = float(_col(page, "phi")[1])
    page.locator(".ctl-model select").select_option("exact")
    _wait_new_run(page, before)
    assert _query(page)["model"] == "exact"
    before = float(_col(page, "phi")[1])
    page.locator(".ctl-locked input").first.check()
    page.wait_for_function("() => Number.isFinite(Bokeh.documents[0].get_model_by_name('run').data.phi_l[1])",
                           timeout=60_000)
    assert _query(page)["locked"] == "true"
    box = page.locator(".ctl-t_end input.box").first
    box.fill("150")
    box.press("Enter")
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('run').data.t.at(-1) == 150", timeout=60_000)
    _wait_idle(page)
    assert _query(page)["t_end"] == "150"
    page.locator(".ctl-full-method select").select_option("settled up/down sweep")
    page.wait_for_function("() => window.location.search.includes('full_method=sweep')", timeout=10_000)
    _assert_same_page(page, open_page(_href(page)))


def test_bare_preset_url_applies_the_preset_and_explicit_keys_override_it(open_page, server):
    """``?preset=internal-2to1`` alone sets the preset's parameters and resonance set (the menu
    said internal-2to1 while the parameters and the resonance set stayed primary's)."""
    # and a 5000-digit value next to it (an empty page: Panel's parser ran int() beyond 4300 digits)
    # is refused by name, the rest of the address applied
    page = open_page(server + "?preset=internal-2to1&eps=" + "9" * 5000)
    note = _text(page, ".url-note")
    assert "Not applied from the page address" in note and "eps (a value of 5000 characters" in note
    assert "9999" not in _href(page)
    assert page.locator(".ctl-preset select").first.input_value() == "internal-2to1"
    assert page.locator(".ctl-resonance select").first.input_value() == "primary,internal-2to1"
    assert "autoparametric" in _text(page, ".preset-note")
    # the preset's k1 tunes omega2 = 2 omega1: the info table's linear frequencies say so
    info = _text(page, ".info-table")
    row = next(line for line in info.splitlines() if line.startswith("centered ← in use"))
    w1, w2 = (float(x) for x in row.split()[-2:])
    assert w2 == pytest.approx(2 * w1, rel=1e-5)
    assert _col(page, "phi")[0] == pytest.approx(0.1 * 0.5, rel=1e-6)  # eps gamma(0) of the preset
    other = open_page(server + "?preset=internal-2to1&eps=0.2")
    assert float(other.locator(".ctl-eps input.box").first.input_value()) == 0.2
    assert _col(other, "phi")[0] == pytest.approx(0.2 * 0.5, rel=1e-6)  # the explicit eps wins
    assert other.locator(".ctl-resonance select").first.input_value() == "primary,internal-2to1"
