"""Serve the pendabsorb dashboard: ``panel serve app/app.py`` (or ``pendabsorb serve``).

Only builds and serves the UI; everything else lives in :mod:`pendabsorb.ui`.  ``inline=True``
bundles every JavaScript/CSS resource (Bokeh, Panel, KaTeX) into the page so it requests nothing
outside its own server: the lab works on a classroom network without internet.
"""

import panel as pn

from pendabsorb.ui import App

pn.extension("katex", inline=True, sizing_mode="stretch_width", notifications=False)

App().servable(title="pendabsorb lab")
