"""The page's first run goes into the document its browser pulls, and nowhere else
(``ui.bokeh.pull.before_pull``): Panel applies widget changes at once, and the browser's
websocket, subscribed before it pulls, is set aside so no patch is serialized for it."""

from __future__ import annotations

from types import SimpleNamespace

import panel as pn
import pytest
from bokeh.document import Document
from bokeh.models import Div
from bokeh.server.session import ServerSession

from pendabsorb.ui.bokeh.pull import before_pull as _before_pull


def test_the_internals_it_relies_on_are_there():
    # a Bokeh or Panel upgrade that renames these turns _before_pull into a no-op (or worse):
    # notice it here, not as a slower first page
    import inspect
    from weakref import WeakKeyDictionary

    assert isinstance(pn.state._connected, WeakKeyDictionary)
    assert "_connected" in inspect.getsource(type(pn.state)._unblocked)
    assert "_subscribed_connections" in ServerSession.__init__.__code__.co_names
    assert "_subscribed_connections" in ServerSession._document_patched.__code__.co_names


def _doc_with_session(connections):
    doc = Document()
    session = SimpleNamespace(_subscribed_connections=connections)
    doc._session_context = lambda: SimpleNamespace(session=session)  # Document holds a weak reference
    return doc, session


def test_connections_are_set_aside_and_restored_with_any_new_ones():
    old = object()
    conns = {old}
    doc, session = _doc_with_session(conns)
    assert doc.session_context.session is session
    with _before_pull(doc):
        assert session._subscribed_connections == set()  # nothing to write a patch to
        assert pn.state._connected.get(doc) is True  # Panel applies changes now, not on a later tick
        new = object()
        session._subscribed_connections.add(new)  # a connection subscribing meanwhile is kept
    assert session._subscribed_connections is conns and conns == {old, new}
    assert doc not in pn.state._connected


def test_state_is_restored_when_the_body_fails():
    conns = {object()}
    doc, session = _doc_with_session(conns)
    pn.state._connected[doc] = False
    with pytest.raises(RuntimeError), _before_pull(doc):
        raise RuntimeError("boom")
    assert session._subscribed_connections is conns and pn.state._connected[doc] is False
    del pn.state._connected[doc]


def test_changes_made_inside_reach_the_document():
    doc, _ = _doc_with_session(set())
    div = Div(text="before")
    doc.add_root(div)
    with _before_pull(doc):
        div.text = "after"
    assert doc.get_model_by_id(div.id).text == "after"
