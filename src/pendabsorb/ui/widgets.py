"""Panel widgets whose browser-side changes are handled at once instead of after 50 ms.

Panel handles a property change arriving from the browser after a fixed 50 ms debounce
(``Syncable._debounce``), to batch bursts of changes -- except for the names a class lists in
``_priority_changes``, which are scheduled on the next tick (as Panel's own Tabulator does for its
data).  A slider release, a typed value or a picked option is one change, and the dashboard
recomputes on it, so the debounce was pure waiting: 43-50 ms of the ~100 ms from a slider
keypress to the plots' data changing (a browser/server timeline of bench/latency.py's probe: the
server acknowledged the browser's patch at +14 ms and Panel handled it at +57 ms).  Bursts during
a drag still cost nothing heavy: the recomputation is bound to ``value_throttled`` (the release).

The names are Bokeh model property names, as they arrive from the browser.
"""

from __future__ import annotations

import panel as pn

_VALUE = ["value", "value_throttled"]
_ACTIVE = ["active", "value"]


class FloatSlider(pn.widgets.FloatSlider):
    _priority_changes = _VALUE


class IntSlider(pn.widgets.IntSlider):
    _priority_changes = _VALUE


class FloatInput(pn.widgets.FloatInput):
    _priority_changes = _VALUE


class IntInput(pn.widgets.IntInput):
    _priority_changes = _VALUE


class EditableFloatSlider(pn.widgets.EditableFloatSlider):
    """Panel's editable slider, with its slider and its text entry both undebounced."""

    _slider_widget = FloatSlider
    _input_widget = FloatInput


class EditableIntSlider(pn.widgets.EditableIntSlider):
    _slider_widget = IntSlider
    _input_widget = IntInput


class Select(pn.widgets.Select):
    _priority_changes = ["value"]


class RadioButtonGroup(pn.widgets.RadioButtonGroup):
    _priority_changes = _ACTIVE


class Checkbox(pn.widgets.Checkbox):
    _priority_changes = _ACTIVE


class Player(pn.widgets.Player):
    """The animation's player: each frame (a step, or a tick while playing) is drawn at once."""

    _priority_changes = ["value"]
