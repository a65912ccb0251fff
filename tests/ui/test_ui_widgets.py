"""The dashboard's controls are handled on the next tick, not after Panel's 50 ms debounce.

A browser change reaches a Panel widget through ``Syncable._server_change``; Panel schedules it
with ``doc.add_timeout_callback(cb, 50)`` unless the property is one of the class's
``_priority_changes``.  These tests drive that entry point with a stand-in server document and
record which way each control's change is scheduled -- Panel's own widget as the control.
"""

from __future__ import annotations

import pytest

pn = pytest.importorskip("panel")

from bokeh.document import Document  # noqa: E402
from panel.io.state import set_curdoc  # noqa: E402

from pendabsorb.ui import widgets as undebounced  # noqa: E402


class ServerDoc(Document):
    """A Document that claims a session and records how callbacks are scheduled."""

    def __init__(self):
        super().__init__()
        self.scheduled = []

    @property
    def session_context(self):
        return object()

    def add_next_tick_callback(self, callback):
        self.scheduled.append(("next_tick", None))

    def add_timeout_callback(self, callback, timeout_milliseconds):
        self.scheduled.append(("timeout", timeout_milliseconds))


def _browser_change(widget, attr, old, new):
    """What the server does when the page changes ``attr`` of the widget's Bokeh model."""
    doc = ServerDoc()
    with set_curdoc(doc):
        model = widget.get_root(doc)
        widget._server_change(doc, model.ref["id"], None, attr, old, new)
    return doc.scheduled


CASES = [
    (lambda m: m.IntInput(value=5), "value", 5, 6),
    (lambda m: m.Select(options=["a", "b"], value="a"), "value", "a", "b"),
    (lambda m: m.RadioButtonGroup(options=["a", "b"], value="a"), "active", 0, 1),
    (lambda m: m.Checkbox(value=False), "active", False, True),
    (lambda m: m.Player(start=0, end=10, value=0), "value", 0, 1),
]


@pytest.mark.parametrize("make, attr, old, new", CASES)
def test_a_control_change_is_handled_on_the_next_tick(make, attr, old, new):
    assert _browser_change(make(undebounced), attr, old, new) == [("next_tick", None)]
    # the control: Panel's own widget waits for its debounce
    assert _browser_change(make(pn.widgets), attr, old, new) == [("timeout", 50)]


def test_every_dashboard_control_is_undebounced():
    from pendabsorb.ui import App

    app = App(sync=True)
    c = app.controls
    controls = [c.w_preset, c.w_model, c.w_resonance, c.w_entry, c.w_locked, c.w_vary,
                app.mechanism.player, app.mechanism.w_speed, c.widgets["eps"], c.widgets["points"],
                app.full.w_method, app.full.w_points]
    plain = [type(w).__name__ for w in controls if not type(w).__module__.startswith("pendabsorb.ui.widgets")]
    assert plain == []


def test_a_number_control_commit_is_handled_on_the_next_tick():
    class Debounced(undebounced.NumberControl):  # the control: Panel's default for a component
        _priority_changes = []

    for cls, expected in [(undebounced.NumberControl, [("next_tick", None)]), (Debounced, [("timeout", 50)])]:
        w = cls(value=0.5, start=0, end=1)
        doc = ServerDoc()
        with set_curdoc(doc):
            model = w.get_root(doc)
            # the page commits into the component's data model, which Panel watches for the root
            (cb,) = model.data._callbacks["value"]
            cb("value", 0.5, 0.6)
        assert doc.scheduled == expected
