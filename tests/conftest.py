"""Fixtures shared by the test modules."""

from __future__ import annotations

import gc

import pytest


@pytest.fixture
def gc_off():
    """Python's cyclic garbage collector off for the test (after one collection): what the test
    sees freed was freed by reference counting alone, not by a collection reaching a cycle."""
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
