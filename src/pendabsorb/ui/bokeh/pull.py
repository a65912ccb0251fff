"""Write the page's first run into the document its browser is about to pull, and nothing else.

Off switch: ``PENDABSORB_BEFORE_PULL=0`` (the run is then written the way Panel writes any change:
deferred until the browser reports the page loaded, and as patches to its websocket).
"""

from __future__ import annotations

import contextlib

import panel as pn

from . import enabled

SWITCH = "PENDABSORB_BEFORE_PULL"


@contextlib.contextmanager
def before_pull(doc):
    """Write changes into ``doc`` as the document its browser is about to pull, and nothing else.

    For the page's first run, applied holding the document lock while the browser's pull waits
    for that lock (:meth:`pendabsorb.ui.runner.Runner.first_run_locked`):

    * Panel defers every widget and pane update of a session whose browser has not reported the
      page loaded to a next-tick callback (``state._unblocked``), which would queue behind the
      pull: those changes (the busy spinner stopping, ...) came as patches after it, and the
      browser laid the page out again while drawing it (~0.2 s, Chromium trace).  Marked as
      connected here, Panel writes them into the document at once (under ``pn.io.hold`` nothing
      goes to the socket directly).
    * The browser's websocket is subscribed to the session before it pulls, so each change would
      also be written to it as a patch that BokehJS drops unread (the pulled document has it):
      ~60 ms of serializing the run before the pull could be answered.  The session's subscribed
      connections are set aside meanwhile.
    """
    if not enabled(SWITCH):
        yield
        return
    connected = pn.state._connected
    was = connected.get(doc)
    connected[doc] = True
    session = getattr(doc.session_context, "session", None)
    subscribed = getattr(session, "_subscribed_connections", None)
    if isinstance(subscribed, set):
        session._subscribed_connections = set()
    try:
        yield
    finally:
        if isinstance(subscribed, set):
            subscribed |= session._subscribed_connections
            session._subscribed_connections = subscribed
        if was is None:
            connected.pop(doc, None)
        else:
            connected[doc] = was
