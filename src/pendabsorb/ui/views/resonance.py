"""The resonance curve: MST steady states by branch and stability, folds, branch points, the band
outside the expansion's range, the numerical operating point; a click sets the varied parameter.

Sources: ``curve_s`` / ``curve_u`` stable / unstable points of φ (``curve_s2`` / ``curve_u2``: u),
NaN-separated between branches, with the ``branch`` number of each point; ``curve_out`` /
``curve_out2`` the stretches outside the expansion's range (φ, u); ``folds``, ``branch_points``
(``BP``), ``operating``.  The full-equation overlay (:mod:`pendabsorb.ui.fullcurves`) draws on the
same figure.
"""

from __future__ import annotations

import html

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, HoverTool, LabelSet

from ...model.presets import PRESETS
from ..text import Text, bokeh_pane, set_text
from .figures import BP_COLOR, ERR_COLOR, FULL_COLOR, LOCK_COLOR, MST_COLOR, fig, lean, legend

VARY_LABEL = {"Omega1": "Ω₁ (rad/s)", "Omega": "Ω (rad/s)", "F": "F* (N m)", "a": "a (m)", "b": "b (m)"}
_CURVE_KEYS = ("curve_s", "curve_u", "curve_s2", "curve_u2", "curve_out", "curve_out2")


def _empty(label=False) -> dict:
    return {"x": np.zeros(0), "y": np.zeros(0), "label": []} if label else {"x": np.zeros(0), "y": np.zeros(0)}


def curve_range(p, vary: str, preset: str, resonance: str, model: str) -> tuple[float, float]:
    """The range of ``vary`` the curve covers: the preset's own, else a window around today's value."""
    v0 = getattr(p, vary)
    pr = PRESETS.get(preset)
    if pr is not None and pr.curve_range is not None and vary == pr.curve_vary and v0 > 0:
        return pr.curve_range[0] * v0, pr.curve_range[1] * v0
    if vary in ("Omega1", "Omega"):
        half = 5 * p.eps if "internal-2to1" in resonance else max(8 * p.eps**2, 0.02)
        base = v0 if v0 > 0 else p.omega_linear(model)[0]
        return max(base - half, 1e-3), base + half
    return 0.0, (3 * v0 if v0 > 0 else 3e-3)


class ResonanceView(pn.viewable.Viewer):
    """The resonance figure with its sources, its message line and the "vary" menu."""

    def __init__(self, w_vary, like):
        super().__init__()
        self.w_vary, self._like = w_vary, like
        for k in _CURVE_KEYS[:4]:
            setattr(self, k, ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}, name=k))
        self.folds = ColumnDataSource(_empty(True), name="folds")
        # branch points (BP) apart from folds: a fold is a jump, a BP is where another branch starts
        self.branch_points = ColumnDataSource(_empty(True), name="branch_points")
        # the stretches outside the expansion's range (ResonanceBranch.valid False), φ and u
        self.curve_out = ColumnDataSource(_empty(), name="curve_out")
        self.curve_out2 = ColumnDataSource(_empty(), name="curve_out2")
        self.curve_items: dict = {}  # legend entries shown only when drawn
        self.operating = ColumnDataSource(_empty(), name="operating")
        self.curve_msg = Text("curve-msg", styles={"font-size": "12px"})
        self._fig = None

    @property
    def built(self) -> bool:
        return self._fig is not None

    @property
    def figure(self):
        if self._fig is None:
            self._fig = self._build()
        return self._fig

    def _build(self):
        curve = fig("Resonance curve (click to set the parameter)", "Ω₁ (rad/s)", "steady amplitude", height=300)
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
        legend(curve, [("φ amplitude, stable", [r1]), ("φ amplitude, unstable", [r2]),
                       ("u amplitude, stable", [r3]), ("u amplitude, unstable", [r4]),
                       ("fold (jump)", [r5]), ("operating point (numerical)", [r6]),
                       ("BP: branch point (another branch starts)", [r9]),
                       ("grey band: outside the expansion's range", [r7, r8])])
        items = curve.legend[0].items
        self.curve_items = {"folds": items[4], "branch_points": items[6], "curve_out": items[7]}
        curve.add_tools(HoverTool(renderers=[r1, r2, r3, r4], tooltips=[("x", "@x"), ("amp", "@y"),
                                                                         ("branch", "@branch")]))
        lean(curve, like=self._like)
        self._fig = curve
        self.show_curve_items()
        return curve

    def panel(self, overlay):
        """The figure's column: menu, message, figure and the full-equation ``overlay`` card."""
        return pn.Column(self.w_vary, self.curve_msg, bokeh_pane(self.figure), overlay, sizing_mode="stretch_width")

    def __panel__(self):
        return pn.Column(self.w_vary, self.curve_msg, bokeh_pane(self.figure), sizing_mode="stretch_width")

    def show_curve_items(self) -> None:
        """Show the legend entries for folds, BPs and the out-of-range band only where that source
        holds points (a legend names what is drawn)."""
        src = {"folds": [self.folds], "branch_points": [self.branch_points],
               "curve_out": [self.curve_out, self.curve_out2]}
        for k, item in self.curve_items.items():
            drawn = any(np.any(np.isfinite(np.asarray(s.data["x"], float))) for s in src[k])
            if item.visible != drawn:
                item.visible = drawn

    def set_axis(self, vary: str) -> None:
        self.figure.xaxis.axis_label = VARY_LABEL[vary]

    def set_operating(self, x: float, amp: float) -> None:
        self.operating.data = {"x": [x], "y": [amp]}

    def clear(self, message: str | None = None) -> None:
        """No curve: every curve source emptied (``message``: HTML for the message line)."""
        for k in _CURVE_KEYS:
            getattr(self, k).data = {"x": np.zeros(0), "y": np.zeros(0), "branch": np.zeros(0)}
        self.folds.data = _empty(True)
        self.branch_points.data = _empty(True)
        self.show_curve_items()
        if message is not None:
            self.curve_msg.object = message

    def show(self, curve, doc) -> None:
        """Draw the ResonanceCurve ``curve`` and say what it shows (one held batch)."""
        d = curve_data(curve)
        # the curve's own message only when it has something to say (a branch cut short); "2
        # branch(es)" is said in words already
        msg = "" if getattr(curve, "status", "ok") == "ok" else html.escape(str(getattr(curve, "message", "") or ""))
        with pn.io.hold(doc):
            self.curve_s.data, self.curve_u.data = d["phi_s"], d["phi_u"]
            self.curve_s2.data, self.curve_u2.data = d["u_s"], d["u_u"]
            self.curve_out.data, self.curve_out2.data = d["phi_out"], d["u_out"]
            self.folds.data = d["folds"]
            self.branch_points.data = d["branch_points"]
            self.show_curve_items()
            set_text(self.curve_msg, curve_words(d) + msg)


def curve_words(d) -> str:
    """What the resonance figure shows, in words (HTML), from :func:`curve_data`'s output."""
    n, nbp = d["n_branches"], len(d["branch_points"]["x"])
    parts = [f"{n} branch{'es' if n != 1 else ''} of steady states. Solid: stable, dashed: unstable; "
             "diamonds: folds (jumps)"]
    if nbp:
        parts.append(f"triangles BP: {nbp} branch point{'s' if nbp != 1 else ''}, where another branch of "
                     "steady states starts")
    parts.append("star: numerical amplitude over the last quarter of the run. ")
    text = html.escape("; ".join(parts[:-1]) + "; " + parts[-1])
    if d["out_words"]:
        text += ("<b>Grey band: outside the expansion's range</b>, the perturbation solution is not reliable "
                 "there: " + html.escape("; ".join(d["out_words"])) + ". ")
    return text


def _split(x, y, keep_mask):
    # a point joins the polyline of its mask; neighbours of a switch are shared so lines meet
    xs, ys = [], []
    for i in range(len(x)):
        m = bool(keep_mask[i])
        nb = (i > 0 and bool(keep_mask[i - 1])) or (i + 1 < len(x) and bool(keep_mask[i + 1]))
        keep = m or nb
        xs.append(x[i] if keep else np.nan)
        ys.append(y[i] if keep else np.nan)
    return xs, ys


def curve_data(curve) -> dict:
    """Plot data of a ResonanceCurve: per stability NaN-separated polylines of every branch (with
    its ``branch`` number), fold and branch-point (``BP``) markers, the stretches outside the
    expansion's range (``ResonanceBranch.valid`` False) and their reasons in words (``out_words``)."""
    from ...service.fullcurves import SYMBOL

    keys = ("phi_s", "phi_u", "u_s", "u_u", "phi_out", "u_out")
    acc = {k: ([], [], []) for k in keys}
    fx, fy, fl = [], [], []
    bx, by = [], []
    words = []
    sym = SYMBOL.get(getattr(curve, "vary", ""), getattr(curve, "vary", "λ"))
    for b, br in enumerate(getattr(curve, "branches", [])):
        x = np.asarray(br.values, float)
        num = float(getattr(br, "index", b))
        stable = np.asarray(getattr(br, "stable", np.ones_like(x, bool)), bool)
        valid = np.asarray(getattr(br, "valid", np.ones_like(x, bool)), bool)
        for key, ycol in (("phi", "phi_amp"), ("u", "u_amp")):
            y = np.asarray(getattr(br, ycol), float)
            for k, mask in ((f"{key}_s", stable), (f"{key}_u", ~stable), (f"{key}_out", ~valid)):
                if k.endswith("_out") and valid.all():
                    continue
                xs, ys = _split(x, y, mask)
                acc[k][0].extend(xs + [np.nan])
                acc[k][1].extend(ys + [np.nan])
                acc[k][2].extend([num if np.isfinite(v) else np.nan for v in xs] + [np.nan])
        phi_amp = np.asarray(br.phi_amp, float)
        for i, lab in enumerate(list(getattr(br, "labels", []) or [])):
            if lab == "BP" and not hasattr(curve, "branch_points"):
                bx.append(float(x[i]))
                by.append(float(phi_amp[i]))
            elif lab and lab != "BP":
                fx.append(float(x[i]))
                fy.append(float(phi_amp[i]))
                fl.append(str(lab))
        for note in getattr(br, "notes", []) or []:
            i0, i1 = int(note["from"]), int(note["to"])
            lo, hi = sorted((float(x[i0]), float(x[min(i1, len(x) - 1)])))
            words.append(f"branch {int(num)} for {sym} from {lo:.6g} to {hi:.6g} ({note['reason']})")
    for bp in getattr(curve, "branch_points", []) or []:  # one marker per BP (it lies on two branches)
        bx.append(float(bp["value"]))
        by.append(float(bp["phi_amp"]))
    out = {k: {"x": np.array(v[0], float), "y": np.array(v[1], float), "branch": np.array(v[2], float)}
           for k, v in acc.items()}
    out["folds"] = {"x": np.array(fx, float), "y": np.array(fy, float), "label": fl}
    out["branch_points"] = {"x": np.array(bx, float), "y": np.array(by, float), "label": ["BP"] * len(bx)}
    out["out_words"] = words
    out["n_branches"] = len(getattr(curve, "branches", []))
    return out
