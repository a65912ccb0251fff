"""Every Panel/Bokeh internal the dashboard relies on (``pendabsorb.ui.bokeh.INTERNALS``) exists
on the installed versions; an upgrade that moves one fails here, naming it, instead of turning a
hook into a no-op (a slower page) or a broken one.  Plus each hook's off switch."""

from __future__ import annotations

import importlib
import inspect

import pytest

from pendabsorb.ui.bokeh import INTERNALS, enabled

# instance attributes: set in __init__, so looked for in the code that sets or reads them
_INSTANCE = {("panel.io.location", "Location._syncing"): ("_update_synced",)}


@pytest.mark.parametrize(("module", "path"), INTERNALS, ids=[f"{m}:{p}" for m, p in INTERNALS])
def test_internal_exists(module, path):
    obj = importlib.import_module(module)
    cls_path, _, attr = path.rpartition(".")
    owner = obj
    for part in [p for p in cls_path.split(".") if p]:
        assert hasattr(owner, part), f"{module}.{cls_path} is gone: pendabsorb.ui.bokeh relies on it"
        owner = getattr(owner, part)
    if (module, path) in _INSTANCE:
        readers = [getattr(owner, name) for name in _INSTANCE[(module, path)]]
        assert any(attr in inspect.getsource(r) for r in readers), (
            f"{module}.{path} is no longer read by {owner.__name__}: pendabsorb.ui.bokeh.location relies on it")
        return
    assert hasattr(owner, attr), (f"{module}.{path} is gone (Panel/Bokeh upgraded?): pendabsorb.ui.bokeh relies "
                                  "on it; adapt the hook or pin the older version")


def test_the_session_internals_before_pull_relies_on_are_read_where_it_expects():
    from bokeh.server.session import ServerSession
    from panel.io.state import _state

    assert "_connected" in inspect.getsource(_state._unblocked)
    assert "_subscribed_connections" in ServerSession.__init__.__code__.co_names
    assert "_subscribed_connections" in ServerSession._document_patched.__code__.co_names


def test_off_switches(monkeypatch):
    from bokeh.document import Document

    from pendabsorb.ui.bokeh import preload, pull

    monkeypatch.setenv(pull.SWITCH, "0")
    assert not enabled(pull.SWITCH)
    doc = Document()
    import panel as pn

    with pull.before_pull(doc):  # off: Panel's connection map is left alone
        assert doc not in pn.state._connected
    monkeypatch.setenv(preload.SWITCH, "0")
    preload.preload_stylesheets(doc)
    assert "pendabsorb_stylesheets" not in doc.template_variables
    monkeypatch.delenv(preload.SWITCH)
    preload.preload_stylesheets(doc)
    assert "pendabsorb_stylesheets" in doc.template_variables


def _doc_with_request(uri):
    from types import SimpleNamespace

    from bokeh.document import Document

    doc = Document()
    ctx = SimpleNamespace(request=SimpleNamespace(uri=uri), session=None)
    doc._session_context = lambda: ctx  # Document holds a weak reference to its context
    return doc


def test_location_holds_the_raw_query_without_panel_reading_it():
    """Panel's reader int()s a long digit string (it raises beyond 4300 digits); the hook's Location
    holds the query as sent, unread, and is the session's one Location."""
    import panel as pn

    from pendabsorb.ui.bokeh.location import session_location

    query = "eps=" + "9" * 5000
    doc = _doc_with_request("/app?" + query)
    try:
        loc = session_location(doc)
        assert loc.search == "?" + query and loc.pathname == "/app"
        assert session_location(doc) is loc and pn.state._locations[doc] is loc
    finally:
        pn.state._locations.pop(doc, None)


def test_location_off_switch_gives_panels_own(monkeypatch):
    import panel as pn
    from panel.io.state import set_curdoc

    from pendabsorb.ui.bokeh import location

    monkeypatch.setenv(location.SWITCH, "0")
    doc = _doc_with_request("/app?eps=0.1")
    try:
        loc = location.session_location(doc)
        with set_curdoc(doc):
            assert loc is pn.state.location
    finally:
        pn.state._locations.pop(doc, None)
