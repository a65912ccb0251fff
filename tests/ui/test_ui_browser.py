"""Browser tests of the dashboard: Playwright on Debian's chromium against `panel serve app/app.py`.

One server per module.  Every page records console errors, page errors, failed requests and any
request leaving 127.0.0.1 (the lab must work offline), and the server's log is captured; a test
fails on any of them, or on a traceback or ERROR line the server logged during it
(tests/browser_support.py).
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import browser_support
import numpy as np
import pytest

# the page helpers and fixtures live in tests/browser_support.py (the fixtures are registered for
# every module by tests/conftest.py); re-exported here for modules that import them from this one
from browser_support import (  # noqa: F401
    ARGS,
    ARTIFACTS,
    BELOW,
    CHROMIUM,
    DEEP_TEXT,
    FIRST_PAINT,
    READY,
    ROOT,
    _col,
    _press_slider,
    _text,
    _wait_idle,
    _wait_new_run,
)


def __getattr__(name):  # ``from test_ui_browser import server, browser, open_page`` still works
    if name in ("server", "browser", "open_page"):
        return getattr(browser_support, name)
    raise AttributeError(name)


pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")


def test_page_loads_offline_and_every_view_renders(open_page):
    page = open_page()
    assert len(_col(page, "t")) == 5000
    canvases = page.locator("canvas")
    boxes = [canvases.nth(i).bounding_box() for i in range(canvases.count())]
    big = [b for b in boxes if b and b["width"] > 150 and b["height"] > 150]
    assert len(big) >= 8, boxes  # phi, u, difference, amplitudes, 2 phase portraits, curve, mechanism
    # equations (LaTeX rendered by the locally served KaTeX) and the resonance curve come from the
    # session's helper process once the page is idle
    page.wait_for_selector(".katex", state="attached", timeout=120_000)
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('curve_s').data.x.length > 0",
                           timeout=120_000)
    assert "reduced parameter" in _text(page, ".info-table")
    assert _text(page, ".validity").strip()
    frame = _col(page, "y", "frame")
    assert np.all(np.isfinite(frame)) and frame[2] < frame[1] < 0  # absorber below bob below pivot
    page.screenshot(path=str(ARTIFACTS / "dashboard_default.png"), full_page=True)


def test_first_paint_holds_the_whole_first_run(open_page):
    """The browser pulls the page only once its first run is in (the server holds the document
    while the run is computed in the session's thread): the first screen is drawn with all of
    the run's samples, not with a first chunk that later chunks then re-lay out."""
    page = open_page()
    first = page.evaluate("() => window.__firstIdle")
    assert first is not None and "error" not in first, first
    assert first["samples"] == 5000
    assert first["phi1"] == pytest.approx(_col(page, "phi")[1])  # the same run, not a placeholder
    # and what the run's end sets in Panel widgets (Panel defers those until the page has loaded):
    # the busy spinner is drawn at rest
    assert "loader" in first["spinner"] and "spin" not in first["spinner"]


def test_first_screen_stylesheets_are_preloaded_by_the_page_head(open_page):
    """Panel's components link their CSS inside their shadow roots; the page's head preloads the
    first screen's files, so the browser fetches each once, with BokehJS, not while drawing."""
    page = open_page()
    preloaded = page.eval_on_selector_all('head link[rel="preload"][as="style"]', "els => els.map(e => e.href)")
    head_css = page.eval_on_selector_all('head link[rel="stylesheet"]', "els => els.map(e => e.href)")
    fetched = page.evaluate("() => window.__firstIdle.css")  # resource timing entries up to the first paint
    assert len(preloaded) >= 5 and len(set(preloaded)) == len(preloaded)
    assert sorted(fetched) == sorted(set(fetched))  # each file once: the shadow-root links hit the cache
    assert set(fetched) == set(preloaded) | set(head_css)  # and nothing the head did not ask for


def test_eps_slider_changes_numerical_and_mst_curves(open_page):
    page = open_page()
    phi, phi_m = _col(page, "phi"), _col(page, "phi_m")
    _press_slider(page, "eps")
    phi2, phi_m2 = _col(page, "phi"), _col(page, "phi_m")
    assert not np.allclose(phi, phi2)
    assert phi2[0] == pytest.approx(phi[0] * 0.105 / 0.1)  # scaled entry: phi(0) = eps gamma(0)
    assert np.all(np.isfinite(phi_m2)) and not np.allclose(phi_m, phi_m2)


def test_preset_and_model_switch_update_every_view(open_page):
    page = open_page()

    def snapshot():
        return dict(phi=_col(page, "phi"), v=_col(page, "v"), frame=_col(page, "y", "frame"),
                    op=_col(page, "x", "operating"), info=_text(page, ".info-table"),
                    note=_text(page, ".preset-note"), model=_text(page, ".model-note"))

    s0 = snapshot()
    page.locator(".ctl-preset select").select_option("internal-2to1")
    page.wait_for_function("() => window.__deepText().includes('autoparametric')", timeout=30_000)
    _wait_new_run(page, float(s0["phi"][1]))
    s1 = snapshot()
    for k in ("phi", "v", "frame"):
        assert not np.allclose(s0[k], s1[k]), k
    assert s1["info"] != s0["info"] and s1["note"] != s0["note"]
    page.locator(".ctl-model select").select_option("exact")
    page.wait_for_function("() => window.__deepText().includes('Lagrange')", timeout=30_000)
    _wait_new_run(page, float(s1["phi"][1]))
    page.wait_for_function("() => window.__deepText().includes('exact ← in use')", timeout=30_000)
    s2 = snapshot()
    for k in ("phi", "v", "frame", "op"):
        assert not np.allclose(s1[k], s2[k]), k
    assert s2["info"] != s1["info"] and "exact ← in use" in s2["info"]


def test_url_round_trip_restores_state(open_page):
    page = open_page()
    _press_slider(page, "eps")
    before = float(_col(page, "phi")[1])
    page.locator(".ctl-model select").select_option("printed")
    page.wait_for_function("() => window.__deepText().includes('as printed')", timeout=30_000)
    _wait_new_run(page, before)
    # the address a user copies (Playwright's page.url can trail a history.pushState by an event)
    url = page.evaluate("() => window.location.href")
    assert "eps=0.105" in url and "model=printed" in url
    phi = _col(page, "phi")
    other = open_page(url)
    assert other.locator(".ctl-model select").input_value() == "printed"
    assert float(other.locator(".ctl-eps input").first.input_value()) == pytest.approx(0.105)
    # the address holds every number to 12 significant digits (no float noise in a shared link),
    # so the reopened run may differ from the original in the last digits of the float32 columns
    np.testing.assert_allclose(_col(other, "phi"), phi, rtol=1e-6, atol=1e-9)


def test_downloads_are_well_formed(open_page):
    from PIL import Image

    from pendabsorb.model.parameters import load_parameters

    page = open_page()

    def download(css):
        with page.expect_download(timeout=30_000) as d:
            page.locator(f"{css} button").first.click()
        return Path(d.value.path()).read_bytes()

    csv = download(".dl-csv").decode()
    header = csv.splitlines()[0].split(",")
    arr = np.loadtxt(io.StringIO(csv), delimiter=",", skiprows=1)
    assert header[:5] == ["t", "phi", "dphi", "u", "du"] and arr.shape == (5000, len(header))
    # the CSV carries the float64 results (10 digits); the plots the same numbers in float32
    np.testing.assert_allclose(arr[:, 1], _col(page, "phi"), rtol=2e-7, atol=1e-7 * np.max(np.abs(arr[:, 1])))
    p, model = load_parameters(json.loads(download(".dl-json")))
    assert model == "centered" and p.eps == 0.1
    png = download(".dl-png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert Image.open(io.BytesIO(png)).size == (900, 620)


def test_text_that_is_no_number_is_flagged_in_its_control_and_never_sent(open_page):
    page = open_page()
    phi = _col(page, "phi")
    box = page.locator(".ctl-eps input").first
    box.fill("0.1O")  # a letter O for a zero
    box.press("Enter")
    note = page.locator(".ctl-eps .note").first
    assert "not a number" in note.inner_text() and "0.1O" in note.inner_text()
    assert "bad" in box.get_attribute("class")
    time.sleep(0.5)  # had it been sent, the server would have answered by now
    assert page.evaluate("() => Bokeh.documents[0].get_model_by_name('run').data.phi[1]") == float(phi[1])
    assert "Not applied" not in page.evaluate("() => window.__deepText()")
    box.press("Escape")  # restores the committed value
    assert box.input_value() == "0.1" and note.inner_text() == ""
    box.fill("0,12")  # a decimal comma is read as a point
    box.press("Enter")
    page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('run').data.phi[0] != "
                           f"{float(phi[0])!r}", timeout=30_000)
    _wait_idle(page)
    assert _col(page, "phi")[0] == pytest.approx(0.12 * 0.5)  # gamma0 = 0.5 in the default preset
    assert box.input_value() == "0.12"
    # Omega1 is held to 12 digits and shown to 6: Enter on the text the box shows keeps the value
    held = ("() => [...Bokeh.documents[0].all_models].find((m) => (m.css_classes || []).includes('ctl-Omega1'))"
            ".value")
    omega1 = page.evaluate(held)
    om = page.locator(".ctl-Omega1 input").first
    assert float(om.input_value()) != omega1  # the preset's tuned value has more digits than the box shows
    om.fill(om.input_value())
    om.press("Enter")
    time.sleep(0.5)
    assert page.evaluate(held) == omega1


def test_invalid_value_shows_error_and_page_stays_usable(open_page):
    page = open_page()
    phi = _col(page, "phi")
    box = page.locator(".ctl-eps input").first
    # outside the control's own range: refused in the control, by name and range, never sent
    box.fill("0.9")
    box.press("Enter")
    page.wait_for_function("() => window.__deepText().includes('outside the allowed range')", timeout=30_000)
    note = next(line for line in page.evaluate("() => window.__deepText()").splitlines()
                if "outside the allowed range" in line)
    assert "ε" in note and "0.9" in note and "0.5" in note and "0.1" in note
    assert float(box.input_value()) != 0.9 or "stays" in note
    np.testing.assert_array_equal(_col(page, "phi"), phi)  # the last good plots stay
    box.fill("0.08")
    box.press("Enter")
    page.wait_for_function("() => !window.__deepText().includes('outside the allowed range')", timeout=30_000)
    _wait_idle(page)
    assert _col(page, "phi")[0] == pytest.approx(0.08 * 0.5)  # gamma0 = 0.5 in the default preset


# ---- the server-log check itself (no browser) -----------------------------------------------
_TRACEBACK = """2026-12-17 11:00:00,000 error handling message
Traceback (most recent call last):
  File "/x/app.py", line 10, in _update_curve
    self.fig.xaxis.axis_label = v
RuntimeError: _pending_writes should be non-None when we have a document lock
"""


def test_server_log_check_fails_a_test_on_a_traceback_or_error_line_logged_during_it(tmp_path):
    path = tmp_path / "server.log"
    path.write_text("ERROR:tornado.general: logged before the test started\n")
    url = browser_support.ServerURL("http://127.0.0.1:1/app")
    url.log = browser_support.ServerLog(path)
    with browser_support.watched_pages(None, url):  # a test that opens no page and logs nothing
        with open(path, "a") as f:
            f.write("2026-12-17 11:00:00,000 Starting Bokeh server\nWARNING:bokeh: a warning only\n")
    with pytest.raises(pytest.fail.Exception) as exc:
        with browser_support.watched_pages(None, url):
            with open(path, "a") as f:
                f.write(_TRACEBACK + "2026-12-17 11:00:01,000 WebSocket connection closed\n")
    msg = str(exc.value)
    assert "Traceback (most recent call last)" in msg and "RuntimeError: _pending_writes" in msg
    assert "in _update_curve" in msg
    assert "before the test started" not in msg and "WebSocket connection closed" not in msg
    with pytest.raises(pytest.fail.Exception, match="ERROR:bokeh.server.protocol_handler"):
        with browser_support.watched_pages(None, url):
            with open(path, "a") as f:
                f.write("ERROR:bokeh.server.protocol_handler:error handling message\n")
