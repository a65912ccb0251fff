"""The mechanism at the scrubber's time: pivot on its ellipse, rod, bob and absorber, with the player.

Sources: ``frame`` (the three bodies), ``rod``, ``ellipse`` (the pivot's path, to scale),
``trail`` (the absorber's recent path).
"""

from __future__ import annotations

import math

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, Range1d
from bokeh.plotting import figure

from .. import widgets as undebounced
from ..text import bokeh_pane
from .figures import FULL_COLOR, MST_COLOR, lean

SPEEDS = {"×1": 1, "×5": 5, "×25": 25}


class Mechanism(pn.viewable.Viewer):
    """The animated mechanism and its player (figure built on first use, below the first screen)."""

    def __init__(self, points: int, like):
        super().__init__()
        self._like = like
        self.frame = ColumnDataSource({"x": [0.0, 0.0, 0.0], "y": [0.0, 0.0, 0.0],
                                       "what": ["pivot Q", "bob M", "absorber m"],
                                       "size": [8, 18, 14], "color": ["black", FULL_COLOR, MST_COLOR]},
                                      name="frame")
        self.rod = ColumnDataSource({"x": [0.0, 0.0], "y": [0.0, 0.0]}, name="rod")
        self.ellipse = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="ellipse")
        self.trail = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="trail")
        # the view box, set with every run (show_geometry) whether or not the figure exists yet
        self.x_range, self.y_range = Range1d(-2.2, 2.2), Range1d(-2.6, 0.6)
        self.player = undebounced.Player(label="time", start=0, end=max(points - 1, 1), value=0, interval=60,
                                         loop_policy="loop", show_value=False, show_loop_controls=False, width=330,
                                         height=60, css_classes=["ctl-player"])
        self.w_speed = undebounced.RadioButtonGroup(label="speed", options=list(SPEEDS), value="×5",
                                                    color="default", css_classes=["ctl-speed"])
        self.w_speed.param.watch(lambda e: setattr(self.player, "step", SPEEDS[e.new]), ["value"])
        self.player.step = SPEEDS[self.w_speed.value]
        self._fig = None

    @property
    def figure(self):
        if self._fig is None:
            anim = figure(title="Mechanism at the green time line", tools="pan,wheel_zoom,reset",
                          height=320, width=320, match_aspect=True, x_axis_label="y, horizontal (m)",
                          y_axis_label="−x, up (m)", x_range=self.x_range, y_range=self.y_range)
            anim.toolbar.logo = None
            anim.title.text_font_size = "13px"
            anim.line("x", "y", source=self.ellipse, color="black", line_dash="dotted")
            anim.line("x", "y", source=self.trail, color=MST_COLOR, alpha=0.35)
            anim.line("x", "y", source=self.rod, color="#444444", line_width=3)
            anim.scatter("x", "y", source=self.frame, size="size", color="color", marker="circle")
            lean(anim, like=self._like)
            self._fig = anim
        return self._fig

    def __panel__(self):
        return pn.Column(bokeh_pane(self.figure, sizing_mode="fixed"), self.player,
                         pn.Row(pn.pane.Markdown("speed", margin=(8, 5)), self.w_speed),
                         pn.pane.Markdown("Black: pivot Q on its ellipse (dotted, to scale); blue: bob M; orange: "
                                          "absorber m sliding on the rod. Press ▶ to animate; the green line in the "
                                          "time plots follows.", styles={"font-size": "12px"}, width=330),
                         width=350)

    def show_geometry(self, p) -> None:
        """The ellipse (to scale) and a view box that fits the mechanism of ``p``."""
        th = np.linspace(0, 2 * np.pi, 121)
        self.ellipse.data = {"x": p.b * np.sin(th), "y": -p.a * np.cos(th)}
        L = p.ell + p.ell0 + p.u_s("exact") + max(p.u0, 0.0) + 0.3
        self.x_range.start, self.x_range.end = -L, L
        self.y_range.start, self.y_range.end = -L - 0.1, 0.25 * L

    def set_length(self, n: int) -> None:
        """A run of ``n`` samples: the player's range, its value kept inside it."""
        self.player.end = max(n - 1, 1)
        self.player.value = min(self.player.value, self.player.end)

    def show_frame(self, full: dict, i: int, doc) -> float:
        """Draw sample ``i`` of the run ``full`` (clipped to the run); returns its time."""
        n = len(full["t"])
        i = int(min(max(i, 0), n - 1))
        g = lambda k: float(np.nan_to_num(full[k][i]))
        px, py = g("pivot_y"), -g("pivot_x")
        bx, by = g("bob_y"), -g("bob_x")
        ax, ay = g("absorber_y"), -g("absorber_x")
        far = (ax, ay) if math.hypot(ax - px, ay - py) > math.hypot(bx - px, by - py) else (bx, by)
        with pn.io.hold(doc):
            self.frame.data = {"x": [px, bx, ax], "y": [py, by, ay], "what": ["pivot Q", "bob M", "absorber m"],
                               "size": [8, 18, 14], "color": ["black", "#1f77b4", "#ff7f0e"]}
            self.rod.data = {"x": [px, far[0]], "y": [py, far[1]]}
            j0 = max(0, i - 150)
            self.trail.data = {"x": np.nan_to_num(full["absorber_y"][j0:i + 1]),
                               "y": -np.nan_to_num(full["absorber_x"][j0:i + 1])}
        return float(full["t"][i])
