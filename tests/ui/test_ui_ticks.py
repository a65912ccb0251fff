"""Document callbacks drop their payload once run (ui.ticks.Once), so Bokeh's self-referencing
callback objects hold nothing big until a garbage collection reaches them."""

from __future__ import annotations

import gc
import weakref

import pytest

pytest.importorskip("bokeh")

from bokeh.document import Document  # noqa: E402

from pendabsorb.ui.ticks import Once  # noqa: E402


class Payload:
    pass


def _run_one_shot(add):
    """Add a one-shot callback carrying a payload through ``add``, run it as the server would,
    drop it; return (weakref to the payload, calls seen)."""
    calls = []
    payload = Payload()
    cb = add(Once(calls.append, payload))
    ref = weakref.ref(payload)
    del payload
    cb.callback()  # what the server's loop invokes: Bokeh's wrapper, which removes it from the document
    cb.callback()  # a second invocation is a no-op
    del cb
    return ref, calls


@pytest.mark.parametrize("kind", ["next_tick", "timeout"])
def test_payload_is_freed_after_the_callback_ran_without_a_collection(kind, gc_off):
    doc = Document()
    add = (doc.add_next_tick_callback if kind == "next_tick"
           else lambda f: doc.add_timeout_callback(f, 10))
    ref, calls = _run_one_shot(add)
    assert len(calls) == 1 and isinstance(calls[0], Payload)
    calls.clear()
    assert ref() is None  # freed by reference counting: the cycle Bokeh made keeps only Once


def test_a_plain_callable_shows_the_cycle_this_guards_against(gc_off):
    # the control: without Once, Bokeh's callback object keeps the payload until a collection
    doc = Document()
    payload = Payload()
    ref = weakref.ref(payload)
    cb = doc.add_next_tick_callback(lambda p=payload: None)
    del payload
    cb.callback()
    del cb
    assert ref() is not None
    gc.collect()
    assert ref() is None
