"""The progressive page shell (pendabsorb.ui.shell) without a server: the lab replaces the shell,
and a lab that cannot be built leaves a message instead of a spinner forever."""

from __future__ import annotations

import panel as pn
import pytest
from bokeh.document import Document

from pendabsorb.ui import App, shell


class _Doc(Document):
    """A document whose next-tick callbacks run at once (as the event loop would, later)."""

    def add_next_tick_callback(self, callback):
        callback()


@pytest.fixture
def loaded(monkeypatch):
    # the page has reported itself rendered: onload callbacks run at once
    monkeypatch.setattr(pn.state, "onload", lambda fn, threaded=False: fn())


def _shell():
    return pn.Column(pn.pane.Markdown(shell._LOADING))


def test_built_lab_replaces_the_shell_and_adds_the_views_below(loaded):
    doc, page = _Doc(), _shell()
    lab = shell._build(doc, page, {"t_end": 20.0, "points": 201})
    assert isinstance(lab, App) and lab.state.t_end == 20.0
    assert page.objects == [lab.__panel__()]
    assert lab._below.objects == lab._below_views  # the second step of the progressive load ran
    lab._shutdown()


def test_a_lab_that_cannot_be_built_shows_why(loaded, monkeypatch):
    import pendabsorb.ui.app as app_module

    def broken(*a, **k):
        raise RuntimeError("no numba cache directory")

    monkeypatch.setattr(app_module, "App", broken)
    doc, page = _Doc(), _shell()
    assert shell._build(doc, page, {}) is None
    (alert,) = page.objects
    assert isinstance(alert, pn.pane.Alert) and "no numba cache directory" in alert.object


def test_without_a_server_session_the_lab_is_built_in_place():
    lab = shell.servable_lab(t_end=20.0, points=201)
    assert isinstance(lab, App)
