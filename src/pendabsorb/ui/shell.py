"""Serve one session's lab page progressively: the page first, the lab built meanwhile.

A Bokeh server answers the page's GET only once the session's document is built, and the
browser starts parsing its ~3 MB of JavaScript only after that answer.  Building the lab
(:class:`~pendabsorb.ui.app.App`: about 700 Bokeh models, and in a fresh server process the
import of the dashboard and its numerical core) takes about as long as that parse, so done in
turn they add up.  :func:`servable_lab` makes the session's document a small shell (a spinner
and one line of text), returns the page at once, and builds the lab in a worker thread while the
browser is busy with the JavaScript; the lab replaces the shell's content on the event loop when
it is ready.  Without a server session (tests, notebooks) the lab is built in place.
"""

from __future__ import annotations

import threading
from functools import partial

import panel as pn
from panel.io.state import set_curdoc

_LOADING = "Building the lab: controls, time histories, phase portraits, resonance curve…"


def servable_lab(title: str = "pendabsorb lab", **values):
    """Mark the lab servable in the current session.

    Returns the shell (a ``pn.Column``) in a server session, else the :class:`App` itself.

    Parameters
    ----------
    title : str
        Browser tab title.
    **values
        Initial control values (names of :class:`~pendabsorb.ui.state.LabState`).
    """
    doc = pn.state.curdoc
    if doc is None or getattr(doc, "session_context", None) is None:
        from .app import App

        lab = App(**values)
        lab.servable(title=title)
        return lab
    # the session's Location model joins the document here, on the event loop: a document is
    # changed only there (the build thread reads it, and hands the lab over by a tick callback)
    pn.state.location  # noqa: B018
    spinner = pn.indicators.LoadingSpinner(value=True, size=28, css_classes=["lab-loading"])
    note = pn.pane.Markdown(_LOADING, css_classes=["lab-loading-note"], margin=(8, 10))
    shell = pn.Column(pn.Row(spinner, note), sizing_mode="stretch_width", css_classes=["lab-shell"])
    shell.servable(title=title)
    threading.Thread(target=_build, args=(doc, shell, values), name="pendabsorb-build", daemon=True).start()
    return shell


def _build(doc, shell, values):
    """Worker thread: import and build the lab, then hand it to the event loop; returns the lab."""
    lab = None
    try:
        with set_curdoc(doc):  # pn.state.location / onload of *this* session
            from .app import App

            lab = App(doc=doc, progressive=False, **values)
        done = lambda: _when_loaded(doc, partial(_swap, shell, lab))  # noqa: E731
    except Exception as exc:  # shown in the page instead of a spinner forever
        msg = f"**The lab could not be built:** {type(exc).__name__}: {exc}"
        done = lambda: _when_loaded(doc, partial(_fail, shell, msg))  # noqa: E731
    try:
        doc.add_next_tick_callback(done)  # the one Document method safe from another thread
    except Exception:  # the session went away meanwhile
        pass
    return lab


def _when_loaded(doc, fn):
    """Run ``fn`` on the event loop once the browser has reported the shell rendered.

    Panel drops a document's change events made before the page reports itself ready, counting on
    the document being sent whole when the client connects; a change landing after the client
    pulled the document but before it reported ready would be lost (seen: about 1 page in 5
    never received the lab).  ``pn.state.onload`` runs ``fn`` at once if the page is ready.
    """
    with set_curdoc(doc):
        pn.state.onload(fn)


def _swap(shell, lab):
    shell.objects = [lab]  # the first screen goes out in this callback's patch...
    lab._doc.add_next_tick_callback(lab.show_below)  # ...the views below it in the next one


def _fail(shell, msg):
    shell.objects = [pn.pane.Alert(msg, alert_type="danger", css_classes=["error-box"])]


__all__ = ["servable_lab"]
