"""The dashboard's entry point: the Panel app file ``pendabsorb serve`` serves at ``/`` by default.

Panel runs an app file once per browser session; :func:`page` builds that session's page from
:class:`pendabsorb.ui.App`.  Served as a file, this module calls it itself; ``app/app.py``
imports and calls it, for ``panel serve app/app.py``.  Absolute imports only: Panel runs the file
as a fresh module outside the package.

``inline=True`` makes Panel use its bundled copies of every JavaScript/CSS resource (Bokeh, Panel,
KaTeX), served from this server's ``static/`` routes instead of a CDN, so the page requests nothing
outside its own server: the lab works on a classroom network without internet
(tests/ui/test_ui_browser.py fails on any request to another host).
"""

import sys

import panel as pn

from pendabsorb.service.workers import shutdown_helpers
from pendabsorb.serving.processes import at_stop
from pendabsorb.ui import App, preload_stylesheets

TITLE = "pendabsorb lab"


def page() -> None:
    """Build the current session's page: one :class:`~pendabsorb.ui.App`, servable at ``/``."""
    # Background work (later chunks, resonance curves) runs in worker threads; with the default 5 ms
    # GIL switch interval every socket read/write of the event loop waits up to 5 ms behind them
    # (convoy effect), turning a 60 ms update into seconds.  0.5 ms keeps the event loop responsive.
    sys.setswitchinterval(0.0005)
    pn.extension("katex", inline=True, sizing_mode="stretch_width", notifications=False)
    at_stop(shutdown_helpers)  # the server stops the shared helper pool before it ends its processes
    App().servable(title=TITLE)
    preload_stylesheets(pn.state.curdoc)


if __name__ != "pendabsorb.serving.app":  # run as the app file (Panel names it bokeh_app_<id>), not imported
    page()
