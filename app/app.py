"""Serve the pendabsorb dashboard: ``panel serve app/app.py`` (or ``pendabsorb serve``).

Only builds and serves the UI; everything else lives in :mod:`pendabsorb.ui`.  ``inline=True``
makes Panel use its bundled copies of every JavaScript/CSS resource (Bokeh, Panel, KaTeX), served
from this server's ``static/`` routes instead of a CDN, so the page requests nothing outside its own
server: the lab works on a classroom network without internet (tests/test_ui_browser.py fails on
any request to another host).
"""

import sys

import panel as pn

from pendabsorb.ui import App
from pendabsorb.ui.app import preload_stylesheets

# Background work (later chunks, resonance curves) runs in worker threads; with the default 5 ms
# GIL switch interval every socket read/write of the event loop waits up to 5 ms behind them
# (convoy effect), turning a 60 ms update into seconds.  0.5 ms keeps the event loop responsive.
sys.setswitchinterval(0.0005)

pn.extension("katex", inline=True, sizing_mode="stretch_width", notifications=False)

App().servable(title="pendabsorb lab")
preload_stylesheets(pn.state.curdoc)
