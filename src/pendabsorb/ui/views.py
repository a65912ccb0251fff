"""Bokeh figures of the dashboard and the data sources they draw from.

Every figure is built once per session (those below the first screen on first use); updates
replace or stream ``ColumnDataSource.data`` (never a new figure), so the browser only receives
new numbers.

Sources
-------
``run``     one row per sample: ``t``; numerical ``phi, dphi, v, dv`` (v = u - u_s, the absorber's
            offset from static equilibrium, comparable across models); MST ``phi_m, dphi_m, v_m,
            dv_m``; differences ``phi_e, v_e``; numerical envelopes ``env1, env2`` and MST
            amplitudes ``A1, A2`` (physical units); locked-absorber ``phi_l, v_l``.
``frame``   the mechanism at the scrubber's time; ``rod`` its rod; ``ellipse`` the pivot's path.
``curve_s`` / ``curve_u``  stable / unstable resonance-curve points of φ (``curve_s2`` / ``curve_u2``: u),
            NaN-separated between branches, with the ``branch`` number of each point;
``curve_out`` / ``curve_out2``  the stretches outside the expansion's range (φ, u);
``folds``, ``branch_points`` (``BP``), ``operating``.
"""

from __future__ import annotations

import numpy as np
from bokeh.models import (
    AllIndices,
    AllLabels,
    ColumnDataSource,
    HoverTool,
    LabelSet,
    Legend,
    Range1d,
    Span,
    UnionRenderers,
)
from bokeh.plotting import figure

RUN_COLUMNS = ("t", "phi", "dphi", "v", "dv", "phi_m", "dphi_m", "v_m", "dv_m", "phi_e", "v_e", "env1",
               "env2", "A1", "A2", "phi_l", "v_l")

PLOT_DTYPE = np.float32  # the run source's columns (see ui.app._run_columns)
FULL_COLOR = "#1f77b4"   # numerical solution: blue
MST_COLOR = "#ff7f0e"    # multiple scales: orange
LOCK_COLOR = "#7f7f7f"   # locked absorber: grey
ERR_COLOR = "#d62728"
BP_COLOR = "#9467bd"     # branch points: purple

_TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def empty_run() -> dict:
    return {k: np.zeros(0, dtype=PLOT_DTYPE) for k in RUN_COLUMNS}


def _fig(title, x_label, y_label, height=260, **kw):
    f = figure(title=title, x_axis_label=x_label, y_axis_label=y_label, tools=_TOOLS, height=height,
               sizing_mode="stretch_width", output_backend="canvas", **kw)
    f.toolbar.logo = None
    f.title.text_font_size = "13px"
    return f


def _legend(f, items):
    leg = Legend(items=items, location="top_right", click_policy="hide", label_text_font_size="11px",
                 background_fill_alpha=0.6, spacing=0, padding=4)
    f.add_layout(leg)


class Views:
    """The figures and sources of one session."""

    def __init__(self):
        self.run = ColumnDataSource(empty_run(), name="run")
        self.frame = ColumnDataSource({"x": [0.0, 0.0, 0.0], "y": [0.0, 0.0, 0.0],
                                       "what": ["pivot Q", "bob M", "absorber m"],
                                       "size": [8, 18, 14], "color": ["black", FULL_COLOR, MST_COLOR]},
                                      name="frame")
        self.rod = ColumnDataSource({"x": [0.0, 0.0], "y": [0.0, 0.0]}, name="rod")
        self.ellipse = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="ellipse")
        self.trail = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="trail")
        self.curve_s = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}, name="curve_s")
        self.curve_u = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}, name="curve_u")
        self.curve_s2 = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}, name="curve_s2")
        self.curve_u2 = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}, name="curve_u2")
        self.folds = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "label": []}, name="folds")
        # branch points (BP) apart from folds: a fold is a jump, a BP is where another branch starts
        self.branch_points = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "label": []},
                                              name="branch_points")
        # the stretches outside the expansion's range (ResonanceBranch.valid False), φ and u
        self.curve_out = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="curve_out")
        self.curve_out2 = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="curve_out2")
        self.curve_items: dict = {}  # legend entries of the resonance figure shown only when drawn
        self.operating = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="operating")

        src = self.run
        cursor = dict(location=0.0, dimension="height", line_color="#2ca02c", line_width=1.5, line_dash="dotted")
        self.cursors = [Span(**cursor) for _ in range(4)]

        self.fig_phi = _fig("Pendulum angle φ(t): numerical (blue) vs multiple scales (orange)", "t (s)", "φ (rad)")
        r1 = self.fig_phi.line("t", "phi", source=src, color=FULL_COLOR, line_width=1.4)
        r2 = self.fig_phi.line("t", "phi_m", source=src, color=MST_COLOR, line_width=1.4, line_dash="dashed")
        r3 = self.fig_phi.line("t", "phi_l", source=src, color=LOCK_COLOR, line_width=1.2, alpha=0.8)
        _legend(self.fig_phi, [("numerical", [r1]), ("multiple scales", [r2]), ("absorber locked", [r3])])
        self.locked_renderers = [r3]

        self.fig_u = _fig("Absorber offset u(t) − u_s: numerical vs multiple scales", "t (s)", "u − u_s (m)",
                          x_range=self.fig_phi.x_range)
        r1 = self.fig_u.line("t", "v", source=src, color=FULL_COLOR, line_width=1.4)
        r2 = self.fig_u.line("t", "v_m", source=src, color=MST_COLOR, line_width=1.4, line_dash="dashed")
        r3 = self.fig_u.line("t", "v_l", source=src, color=LOCK_COLOR, line_width=1.2, alpha=0.8)
        _legend(self.fig_u, [("numerical", [r1]), ("multiple scales", [r2]), ("absorber locked", [r3])])
        self.locked_renderers.append(r3)

        self.fig_err = _fig("Difference numerical − multiple scales", "t (s)", "difference (rad or m)",
                            x_range=self.fig_phi.x_range)
        r1 = self.fig_err.line("t", "phi_e", source=src, color=ERR_COLOR, line_width=1.2)
        r2 = self.fig_err.line("t", "v_e", source=src, color="#9467bd", line_width=1.2)
        _legend(self.fig_err, [("φ error (rad)", [r1]), ("u error (m)", [r2])])

        self.fig_amp = _fig("Amplitudes: MST a₁, a₂ (scaled back to φ, u) vs envelope of the numerical solution",
                            "t (s)", "amplitude (rad or m)", x_range=self.fig_phi.x_range)
        r1 = self.fig_amp.line("t", "env1", source=src, color=FULL_COLOR, line_width=1.2)
        r2 = self.fig_amp.line("t", "A1", source=src, color=MST_COLOR, line_width=2, line_dash="dashed")
        r3 = self.fig_amp.line("t", "env2", source=src, color="#17becf", line_width=1.2)
        r4 = self.fig_amp.line("t", "A2", source=src, color="#bcbd22", line_width=2, line_dash="dashed")
        _legend(self.fig_amp, [("φ envelope", [r1]), ("ε a₁", [r2]), ("u envelope", [r3]), ("ε a₂", [r4])])

        for f, c in zip((self.fig_phi, self.fig_u, self.fig_err, self.fig_amp), self.cursors):
            f.add_layout(c)

        self.time_figures = [self.fig_phi, self.fig_u, self.fig_err, self.fig_amp]
        for f in self.time_figures:
            lean(f, like=self.fig_phi)
        # the mechanism's view box, set with every run (App._update_static) whether or not its
        # figure exists yet
        self.anim_x_range, self.anim_y_range = Range1d(-2.2, 2.2), Range1d(-2.6, 0.6)
        self._below: dict | None = None

    # the figures below the first screen are built on first use (progressive load: not before the
    # first screen's page is sent, ~1/3 of building a session's figures)
    fig_pp1 = property(lambda self: self.below_figures()["pp1"], doc="phase portrait (φ, φ′)")
    fig_pp2 = property(lambda self: self.below_figures()["pp2"], doc="phase portrait (u − u_s, u′)")
    fig_curve = property(lambda self: self.below_figures()["curve"], doc="resonance curve")
    fig_anim = property(lambda self: self.below_figures()["anim"], doc="the mechanism")

    def show_curve_items(self) -> None:
        """Show the resonance figure's legend entries for folds, BPs and the out-of-range band only
        where that source holds points (a legend names what is drawn)."""
        src = {"folds": [self.folds], "branch_points": [self.branch_points],
               "curve_out": [self.curve_out, self.curve_out2]}
        for k, item in self.curve_items.items():
            drawn = any(np.any(np.isfinite(np.asarray(s.data["x"], float))) for s in src[k])
            if item.visible != drawn:
                item.visible = drawn

    @property
    def below_built(self) -> bool:
        return self._below is not None

    def below_figures(self) -> dict:
        """``pp1, pp2, curve, anim``: the figures below the first screen, built on the first call."""
        if self._below is None:
            self._below = self._build_below()
        return self._below

    def _build_below(self) -> dict:
        src = self.run
        pp1 = _fig("Phase portrait of the pendulum (φ, φ′)", "φ (rad)", "φ′ (rad/s)")
        r1 = pp1.line("phi", "dphi", source=src, color=FULL_COLOR, line_width=1, alpha=0.8)
        r2 = pp1.line("phi_m", "dphi_m", source=src, color=MST_COLOR, line_width=1, alpha=0.8,
                       line_dash="dashed")
        _legend(pp1, [("numerical", [r1]), ("multiple scales", [r2])])
        pp2 = _fig("Phase portrait of the absorber (u − u_s, u′)", "u − u_s (m)", "u′ (m/s)")
        r1 = pp2.line("v", "dv", source=src, color=FULL_COLOR, line_width=1, alpha=0.8)
        r2 = pp2.line("v_m", "dv_m", source=src, color=MST_COLOR, line_width=1, alpha=0.8,
                       line_dash="dashed")
        _legend(pp2, [("numerical", [r1]), ("multiple scales", [r2])])

        curve = _fig("Resonance curve (click to set the parameter)", "Ω₁ (rad/s)", "steady amplitude",
                 height=300)
        # under the curves: a wide grey band marks where the expansion leaves its range (the
        # stability styles stay readable through it)
        r7 = curve.line("x", "y", source=self.curve_out, color=LOCK_COLOR, line_width=9, alpha=0.35)
        r8 = curve.line("x", "y", source=self.curve_out2, color=LOCK_COLOR, line_width=9, alpha=0.35)
        r1 = curve.line("x", "y", source=self.curve_s, color=FULL_COLOR, line_width=2)
        r2 = curve.line("x", "y", source=self.curve_u, color=FULL_COLOR, line_width=2, line_dash="dashed")
        r3 = curve.line("x", "y", source=self.curve_s2, color=MST_COLOR, line_width=2)
        r4 = curve.line("x", "y", source=self.curve_u2, color=MST_COLOR, line_width=2, line_dash="dashed")
        r5 = curve.scatter("x", "y", source=self.folds, marker="diamond", size=11, color="black")
        r6 = curve.scatter("x", "y", source=self.operating, marker="star", size=16, color=ERR_COLOR)
        r9 = curve.scatter("x", "y", source=self.branch_points, marker="triangle", size=12, color=BP_COLOR)
        curve.add_layout(LabelSet(x="x", y="y", text="label", source=self.branch_points, x_offset=5, y_offset=4,
                                  text_font_size="11px", text_font_style="bold", text_color=BP_COLOR))
        _legend(curve, [("φ amplitude, stable", [r1]), ("φ amplitude, unstable", [r2]),
                        ("u amplitude, stable", [r3]), ("u amplitude, unstable", [r4]),
                        ("fold (jump)", [r5]), ("operating point (numerical)", [r6]),
                        ("BP: branch point (another branch starts)", [r9]),
                        ("grey band: outside the expansion's range", [r7, r8])])
        items = curve.legend[0].items
        self.curve_items = {"folds": items[4], "branch_points": items[6], "curve_out": items[7]}
        self.show_curve_items()
        curve.add_tools(HoverTool(renderers=[r1, r2, r3, r4], tooltips=[("x", "@x"), ("amp", "@y"),
                                                                         ("branch", "@branch")]))

        anim = figure(title="Mechanism at the green time line", tools="pan,wheel_zoom,reset",
                      height=320, width=320, match_aspect=True, x_axis_label="y, horizontal (m)",
                      y_axis_label="−x, up (m)", x_range=self.anim_x_range, y_range=self.anim_y_range)
        anim.toolbar.logo = None
        anim.title.text_font_size = "13px"
        anim.line("x", "y", source=self.ellipse, color="black", line_dash="dotted")
        anim.line("x", "y", source=self.trail, color=MST_COLOR, alpha=0.35)
        anim.line("x", "y", source=self.rod, color="#444444", line_width=3)
        anim.scatter("x", "y", source=self.frame, size="size", color="color", marker="circle")

        out = {"pp1": pp1, "pp2": pp2, "curve": curve, "anim": anim}
        for f in out.values():
            lean(f, like=self.fig_phi)
        return out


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
