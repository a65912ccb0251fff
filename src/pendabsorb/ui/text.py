"""Texts of the page: a cheap HTML text view, the page's fixed sentences, failures in words.

Nothing here computes; every view that shows words uses these, so a failure reads the same
everywhere (a :class:`~pendabsorb.errors.ParameterError` names the parameter and its range, any
other exception is one sentence, its text goes to the server's log).
"""

from __future__ import annotations

import html
import logging
import os
import sys
import threading
import time

import panel as pn
from bokeh.models import Div

from ..errors import ParameterError
from .state import short

_log = logging.getLogger("pendabsorb.ui")
_TRACE = bool(os.environ.get("PENDABSORB_UI_TRACE"))


def trace(msg: str) -> None:
    """Timestamped trace on stderr when PENDABSORB_UI_TRACE is set (bench/latency.py diagnostics).

    The stamp is wall-clock milliseconds, the clock of a browser's ``performance.timeOrigin +
    performance.now()``, so a trace lines up with events timed in the page."""
    if _TRACE:
        print(f"[pendabsorb-ui {1000 * time.time():.1f} {threading.current_thread().name}] {msg}", file=sys.stderr,
              flush=True)


def _held(attr: str, doc: str) -> property:
    """A property of the ``Div``'s ``attr``, set under Panel's hold: a widget's event handler runs
    without the document lock, and a plain Bokeh change there must go out the way Panel writes its
    own (``pn.io.unlocked``)."""
    def set_(self, value) -> None:
        with pn.io.hold(self.div.document):
            setattr(self.div, attr, value)

    return property(lambda self: getattr(self.div, attr), set_, doc=doc)


class Text(pn.viewable.Viewer):
    """HTML text in a plain Bokeh ``Div``; setting ``object`` sets the Div's text and nothing else.

    For texts rewritten on every slider move (status line, tables, notes): a Panel pane update
    recomputes the pane's properties and stylesheets before sending the text.
    """

    visible = _held("visible", "whether the text is shown")
    object = _held("text", "the HTML text")

    def __init__(self, css_class: str, styles=None, stylesheets=(), text: str = "", **layout):
        super().__init__()
        self.div = Div(text=text, css_classes=[css_class], styles=dict(styles or {}),
                       stylesheets=list(stylesheets), sizing_mode=layout.get("sizing_mode"))
        self._pane = pn.pane.Bokeh(self.div, **layout)

    def __panel__(self):
        return self._pane


def set_text(pane, obj) -> None:
    """Update a pane only when its content changes (each update re-renders it server and client side)."""
    if pane.object != obj:
        pane.object = obj


def bokeh_pane(fig, **kw):
    """A Bokeh figure as a Panel pane, stretched to the width by default."""
    return pn.pane.Bokeh(fig, **({"sizing_mode": "stretch_width"} | kw))


# the red box of an input that was not applied (the look of Panel's danger Alert)
ERROR_STYLE = {"background-color": "#f8d7da", "color": "#721c24", "border": "1px solid #f5c6cb",
               "border-radius": "4px", "padding": "10px 14px", "font-size": "14px"}

TABLE_CSS = """
table { border-collapse: collapse; margin: 2px 0 12px 0; font-size: 13px; }
th, td { border-bottom: 1px solid #dde3ea; padding: 3px 10px; text-align: left; }
th { background: #f3f6f9; font-weight: 600; }
"""

# what the page says when a view does not apply, in words (never an exception's text)
LINEAR_NO_MST = ("The multiple-scales (perturbation) solution does not apply to the linear model: its "
                 "equations have no nonlinear terms to expand, so there is no resonance curve, no modulation "
                 "equations and no orange curve; the numerical solution is shown alone. Choose the printed, "
                 "centered or exact model for the perturbation views.")
UNFORCED_NO_CURVE = ("Resonance curve: nothing is driven here (no torque and no pivot motion, or the resonance "
                     "set 'none'), so there is no steady forced response to follow. Choose a forced preset "
                     "(primary, pivot, saturation, ...) to see one.")
CURVE_FAILED = ("Resonance curve not available: the steady states could not be followed for these values (the "
                "continuation met a degenerate point). The time histories above are not affected; try a nearby "
                "value or another resonance set.")
EQUATIONS_FAILED = r"$$\text{Modulation equations: not available for this model and resonance set.}$$"


def param_words(exc: ParameterError) -> str:
    """``name = value: allowed is <range>`` -- the parameter, the refused value and its range."""
    value = exc.value if isinstance(exc.value, str) else (short(exc.value) if isinstance(exc.value, float)
                                                          else repr(exc.value))
    text = f"{exc.name} = {value}: allowed is {exc.allowed}"
    return text + (f" ({exc.hint})" if getattr(exc, "hint", "") else "")


def in_words(exc) -> str:
    """A failure as the page shows it: a ParameterError's own message (it names the parameter and
    its range), anything else as one sentence -- the exception itself goes to the server's log."""
    if isinstance(exc, ParameterError):
        return param_words(exc)
    _log.warning("computation failed: %s: %s", type(exc).__name__, str(exc)[:200])
    return "the computation failed for these values (a numerical failure, reported in the server's log)"


def html_table(head, rows) -> str:
    """An HTML table (every cell escaped)."""
    cell = lambda tag, x: f"<{tag}>{html.escape(str(x))}</{tag}>"
    out = ["<table><thead><tr>", *(cell("th", h) for h in head), "</tr></thead><tbody>"]
    for r in rows:
        out += ["<tr>", *(cell("td", x) for x in r), "</tr>"]
    return "".join(out + ["</tbody></table>"])
