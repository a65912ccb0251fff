"""Fixtures shared by the test modules.

The browser fixtures (``server``, ``browser``, ``open_page``) come from tests/browser_support.py,
imported here so every test module can use them.
"""

from __future__ import annotations

import gc

import pytest
from browser_support import browser, open_page, server  # noqa: F401  (fixtures for every module)


def pytest_collection_modifyitems(config, items):
    """With pytest-xdist (scripts/test.sh runs ``-n 2 --dist loadgroup``) the tests of one module stay
    on one worker, so its module-scoped server and browser start once; a module may split itself
    into groups of its own (the scenario suite: one per preset)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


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
