"""Panel widgets whose browser-side changes are handled at once instead of after 50 ms.

Panel handles a property change arriving from the browser after a fixed 50 ms debounce
(``Syncable._debounce``), to batch bursts of changes -- except for the names a class lists in
``_priority_changes``, which are scheduled on the next tick (as Panel's own Tabulator does for its
data).  A slider release, a typed value or a picked option is one change, and the dashboard
recomputes on it, so the debounce was pure waiting: 43-50 ms of the ~100 ms from a slider
keypress to the plots' data changing (a browser/server timeline of bench/latency.py's probe: the
server acknowledged the browser's patch at +14 ms and Panel handled it at +57 ms).  Bursts during
a drag never reach the server: a :class:`NumberControl` commits on release only.

The names are Bokeh model property names, as they arrive from the browser.
"""

from __future__ import annotations

from pathlib import Path

import panel as pn
import param
from panel.custom import JSComponent

_VALUE = ["value", "value_throttled"]
_ACTIVE = ["active", "value"]


class IntInput(pn.widgets.IntInput):
    _priority_changes = _VALUE


class NumberControl(JSComponent):
    """A numeric control: label, (?) tooltip, number box and slider, as one Bokeh model.

    The dashboard's numeric controls were Panel's ``EditableFloatSlider`` next to a
    ``TooltipIcon``: ~21 Bokeh models and 8 Panel objects per control, 19 ms of server time each
    to build (10 on the first screen: ~0.2 s of every new session before its page could be sent).
    This one is a single ``ReactiveESM`` model with its data (~5 ms), drawn by
    ``number_control.js`` with native inputs.

    ``value`` changes only on a commit -- slider released or arrow key, number typed and Enter
    (or focus leaving the box) -- so it plays the part of Panel's ``value_throttled``: watch it
    for work.  Text that is not a number, or a number outside ``[start, end]`` (shown under the
    slider), is flagged in the control with the allowed range and never sent.
    """

    value = param.Number(default=0.0, allow_None=True, doc="the committed value")
    start = param.Number(default=0.0, doc="the lowest value: the slider's end, and the box refuses less")
    end = param.Number(default=1.0, doc="the highest value: the slider's end, and the box refuses more")
    step = param.Number(default=0.01, doc="the slider's step (and the arrow keys')")
    label = param.String(default="", doc="text before the number box, unit included")
    description = param.String(default="", doc="the (?) tooltip")
    integer = param.Boolean(default=False, doc="whole numbers only (shown and accepted)")

    _esm = Path(__file__).with_name("number_control.js")
    _priority_changes = ["value"]
    _stylesheets = ["""
:host { display: block; }
.top { display: flex; align-items: center; gap: 5px; }
.label { flex: 0 1 auto; font-size: 13px; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
.tip { flex: none; display: inline-flex; align-items: center; justify-content: center; width: 14px;
       height: 14px; border: 1px solid #8a8a8a; border-radius: 50%; color: #555; font-size: 10px;
       cursor: help; }
.box { flex: none; margin-left: auto; width: 86px; box-sizing: border-box; padding: 3px 6px; font: inherit;
       font-size: 13px; text-align: right; border: 1px solid #c8c8c8; border-radius: 4px; }
.box:focus { outline: 2px solid #0072b5; outline-offset: -1px; }
.box.bad { border-color: #c00; background: #fff2f2; }
.range { display: block; width: 100%; margin: 6px 0 0 0; accent-color: #0072b5; }
.ends { display: flex; justify-content: space-between; color: #777; font-size: 10px; margin: 0 2px 2px 2px; }
.note { color: #b00; font-size: 12px; }
.note:empty { display: none; }
"""]


class Select(pn.widgets.Select):
    _priority_changes = ["value"]


class RadioButtonGroup(pn.widgets.RadioButtonGroup):
    _priority_changes = _ACTIVE


class Checkbox(pn.widgets.Checkbox):
    _priority_changes = _ACTIVE


class Player(pn.widgets.Player):
    """The animation's player: each frame (a step, or a tick while playing) is drawn at once."""

    _priority_changes = ["value"]
