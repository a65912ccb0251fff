"""What every figure of the dashboard shares: colours, the run source's columns, figure and legend
makers, and :func:`lean` (fewer Bokeh models per session).

Every figure is built once per session (those below the first screen on first use); updates
replace or stream ``ColumnDataSource.data`` (never a new figure), so the browser only receives
new numbers.
"""

from __future__ import annotations

import numpy as np
from bokeh.models import AllIndices, AllLabels, Legend, UnionRenderers
from bokeh.plotting import figure

RUN_COLUMNS = ("t", "phi", "dphi", "v", "dv", "phi_m", "dphi_m", "v_m", "dv_m", "phi_e", "v_e", "env1",
               "env2", "A1", "A2", "phi_l", "v_l")

PLOT_DTYPE = np.float32  # the run source's columns (see time_histories.run_columns)
FULL_COLOR = "#1f77b4"   # numerical solution: blue
MST_COLOR = "#ff7f0e"    # multiple scales: orange
LOCK_COLOR = "#7f7f7f"   # locked absorber: grey
ERR_COLOR = "#d62728"
BP_COLOR = "#9467bd"     # branch points: purple

_TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def empty_run() -> dict:
    return {k: np.zeros(0, dtype=PLOT_DTYPE) for k in RUN_COLUMNS}


def fig(title, x_label, y_label, height=260, **kw):
    f = figure(title=title, x_axis_label=x_label, y_axis_label=y_label, tools=_TOOLS, height=height,
               sizing_mode="stretch_width", output_backend="canvas", **kw)
    f.toolbar.logo = None
    f.title.text_font_size = "13px"
    return f


def legend(f, items):
    leg = Legend(items=items, location="top_right", click_policy="hide", label_text_font_size="11px",
                 background_fill_alpha=0.6, spacing=0, padding=4)
    f.add_layout(leg)


def lean(fig, like=None) -> None:
    """Drop the models of ``fig`` that draw nothing of their own.

    * The non-selection and muted glyphs of its renderers: ``figure.line`` creates both as
      explicit models (two per renderer, ~60 per session); nothing here selects (no select
      tools) or mutes (legends hide).  "auto" lets BokehJS derive the same defaults.
    * One stateless helper model per renderer, axis or source -- the ``AllIndices`` filter of each
      renderer's view, the ``AllLabels`` policy of each axis, the ``UnionRenderers`` selection
      policy of each source: one of each serves every figure lean()ed ``like`` a figure of the
      same session (~55 models fewer; a model belongs to one document, so never across sessions).

    Every dropped model is a Python object per session on the server and a model for the browser
    to build: fewer make the session cheaper to build, hold, serialize and draw.
    """
    shared = getattr(like if like is not None else fig, "_lean_shared", None)
    if shared is None:
        shared = {"filter": AllIndices(), "labels": AllLabels(), "policy": UnionRenderers()}
    fig._lean_shared = shared
    for r in fig.renderers:
        if hasattr(r, "nonselection_glyph"):
            r.nonselection_glyph = "auto"
            r.muted_glyph = "auto"
        view = getattr(r, "view", None)
        if view is not None and type(view.filter) is AllIndices:
            view.filter = shared["filter"]
        source = getattr(r, "data_source", None)
        if source is not None and type(source.selection_policy) is UnionRenderers:
            source.selection_policy = shared["policy"]
    for axis in fig.axis:
        if type(axis.major_label_policy) is AllLabels:
            axis.major_label_policy = shared["labels"]
