"""The cached reference map gives PATCH-DOC messages identical to Bokeh's own."""

from __future__ import annotations

import json

import numpy as np
import pytest
from bokeh.core.serialization import Serializer
from bokeh.document import Document
from bokeh.models import ColumnDataSource, Div, Row
from bokeh.protocol import Protocol

from pendabsorb.ui.bokeh import patches as bokeh_patches


def _doc():
    doc = Document()
    src = ColumnDataSource({"x": np.arange(5.0)})
    divs = [Div(text=f"d{i}") for i in range(30)]
    doc.add_root(Row(children=divs))
    doc.add_root(Div(text="other"))
    doc.models.flush_synced()
    return doc, src, divs


def _reference(doc, events):
    """What Bokeh's unpatched code sends: a serializer over every synced model, built afresh."""
    refs = {m for m in doc.models if m not in doc.models._new_models}
    ser = Serializer(references=refs)
    return ser.encode(events), len(ser.buffers)


def _message(doc, events):
    msg = Protocol().create("PATCH-DOC", events)
    return msg.content["events"], len(msg.buffers)


@pytest.fixture(autouse=True)
def _installed():
    assert bokeh_patches.install()


def _changes(doc, f):
    seen = []
    cb = seen.append
    doc.on_change(cb)
    f()
    doc.remove_on_change(cb)
    return seen


def test_patch_of_known_models_matches_bokeh():
    doc, _src, divs = _doc()
    events = _changes(doc, lambda: [setattr(d, "text", f"new {i}") for i, d in enumerate(divs[:3])])
    assert len(events) == 3
    got, want = _message(doc, events), _reference(doc, events)
    assert json.dumps(got[0], sort_keys=True) == json.dumps(want[0], sort_keys=True)
    # the changed models travel as references, never in full
    assert all(set(e["model"]) == {"id"} for e in got[0])
    # the map is built once and reused while the model graph stands still
    a, b = doc.models.synced_references, doc.models.synced_references
    assert isinstance(a, bokeh_patches._SyncedReferences) and a.ref_map is b.ref_map
    assert a == set(doc.models) and len(a.ref_map) == len(doc.models)


def test_new_model_is_sent_in_full_and_then_by_reference():
    doc, src, divs = _doc()
    row = doc.roots[0]
    events = _changes(doc, lambda: setattr(row, "children", [*divs, Div(text="late", name="late")]))
    assert doc.models._new_models  # the late Div is new to the client
    content, _ = _message(doc, events)
    text = json.dumps(content)
    assert '"late"' in text and '"type": "object"' in text  # serialized in full
    late = doc.get_model_by_name("late")
    assert not doc.models._new_models  # the message marked it as synced
    events = _changes(doc, lambda: setattr(late, "text", "later"))
    content, _ = _message(doc, events)
    assert content[0]["model"] == {"id": late.id}
    assert json.dumps(content, sort_keys=True) == json.dumps(_reference(doc, events)[0], sort_keys=True)


def test_removed_model_drops_out_of_the_map():
    doc, _src, divs = _doc()
    row = doc.roots[0]
    _message(doc, _changes(doc, lambda: setattr(divs[0], "text", "warm the cache")))
    gone = divs[-1]
    _changes(doc, lambda: setattr(row, "children", divs[:-1]))
    refs = doc.models.synced_references
    assert gone not in refs and id(gone) not in refs.ref_map and len(refs.ref_map) == len(doc.models)


def test_data_changes_keep_their_binary_buffers():
    doc, src, divs = _doc()
    divs[0].tags = [src]  # the source joins the document through a reference
    doc.models.flush_synced()
    events = _changes(doc, lambda: setattr(src, "data", {"x": np.linspace(0.0, 1.0, 1000)}))
    got, want = _message(doc, events), _reference(doc, events)
    assert got[1] == want[1] == 1
    # the array travels as a binary buffer (a Buffer object, referenced by id, in both)
    same = lambda c: json.dumps(c, sort_keys=True, default=lambda o: type(o).__name__)
    assert same(got[0]) == same(want[0])


# --- the property-default memo -------------------------------------------------------------

_DUMP = r"""
import hashlib, json, sys
from bokeh.document import Document
from bokeh.themes import Theme
from panel.io.state import set_curdoc
from pendabsorb.ui.bokeh import patches as bokeh_patches
from pendabsorb.ui.app import App

installed = bokeh_patches._INSTALLED
doc = Document()
doc.theme = Theme(json={"attrs": {"Title": {"text_font_size": "21px"}, "Div": {"text": "themed"}}})
with set_curdoc(doc):
    app = App(sync=True, doc=doc)
    app.__panel__().server_doc(doc)
dump = lambda: json.dumps(doc.to_json(), sort_keys=True, default=lambda o: type(o).__name__)
text = dump()
text += dump()  # a second serialization too: Bokeh's own kept what the first one read
from bokeh.models import Plot
plots = sum(isinstance(m, Plot) for m in doc.models)
print(installed, plots, len(doc.models), hashlib.sha256(text.encode()).hexdigest())
"""


def _dump(patches: str) -> list[str]:
    import os
    import subprocess
    import sys

    env = {**os.environ, "PENDABSORB_BOKEH_PATCHES": patches, "PYTHONHASHSEED": "0"}
    out = subprocess.run([sys.executable, "-c", _DUMP], env=env, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_whole_page_serializes_identically_with_and_without_the_memos():
    """The dashboard's document (every view shown, under a theme) is byte for byte Bokeh's own."""
    on, off = _dump("1"), _dump("0")
    assert on[0] == "True" and off[0] == "False"
    assert int(on[1]) >= 8  # the whole page: the eight figures, those below the first screen included
    assert on[1:] == off[1:]


def test_immutable_defaults_are_shared_and_set_values_win():
    a, b = Div(), Div()
    assert a.text == b.text == "" and a.disabled is b.disabled is False
    a.text = "set"
    assert a.text == "set" and b.text == ""
    # a mutable default stays per model
    a.css_classes.append("only-a")
    assert list(b.css_classes) == [] and list(Div().css_classes) == []


def test_a_theme_overrides_a_memoized_default():
    from bokeh.themes import Theme

    plain = Div()
    assert plain.text == ""  # memoized for (Div.text, Div)
    doc = Document()
    doc.theme = Theme(json={"attrs": {"Div": {"text": "themed"}}})
    themed = Div()
    doc.add_root(themed)
    assert themed.text == "themed" and plain.text == ""
    assert themed.themed_values() == {"text": "themed"} and plain.themed_values() is None
    doc.remove_root(themed)
    assert themed.text == "" and themed.themed_values() is None
