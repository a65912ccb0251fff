"""A cheaper start for every PATCH-DOC message the server sends (Bokeh 3.x internals, guarded).

Each message Bokeh writes begins with ``Serializer(references=doc.models.synced_references)``,
which builds ``{id(model): model.ref}`` over every model of the document: ~600 Python-level
property reads and dict constructions for this dashboard, per message, ~9 messages per slider
move -- about 10 % of a loaded server's CPU per move (py-spy on ``bench/load.py``).

The map only changes when the document's model graph does, and Bokeh replaces
``DocumentModelManager._models`` by a new dict on every ``recompute()`` (or grows it in place on
``__setitem__``).  So the map is cached per document, keyed by that dict's identity and length,
and used only while no model is new (a new model must be serialized in full, not referenced);
the serializer gets a copy, as Bokeh's own adds refs to it while encoding.  Anything unexpected
(another Bokeh layout of these internals) leaves Bokeh's code path untouched.
"""

from __future__ import annotations

_INSTALLED = False


class _SyncedReferences(set):
    """``synced_references`` as Bokeh returns it, plus the ``id -> ref`` map to start a serializer."""

    __slots__ = ("ref_map",)


def install() -> bool:
    """Install the cached reference map (idempotent); False if Bokeh's internals differ."""
    global _INSTALLED
    if _INSTALLED:
        return True
    try:
        import importlib

        from bokeh.core.serialization import Serializer
        from bokeh.document.models import DocumentModelManager

        # the module (bokeh.protocol.messages re-exports the class under the same name)
        patch_doc = importlib.import_module("bokeh.protocol.messages.patch_doc")
    except ImportError:  # pragma: no cover - another Bokeh
        return False
    original = DocumentModelManager.__dict__.get("synced_references")
    if not isinstance(original, property) or getattr(patch_doc, "Serializer", None) is not Serializer:
        return False  # pragma: no cover - another Bokeh

    def synced_references(self):
        models = self._models
        if self._new_models:  # new models are sent in full: Bokeh's own answer, uncached
            return original.fget(self)
        cached = self.__dict__.get("_pendabsorb_refs")
        if cached is None or cached[0] is not models or cached[1] != len(models):
            refs = {id(m): m.ref for m in models.values()}
            cached = self.__dict__["_pendabsorb_refs"] = (models, len(models), refs)
        out = _SyncedReferences(models.values())
        out.ref_map = cached[2]
        return out

    class CachedRefSerializer(Serializer):
        def __init__(self, *, references=frozenset(), **kw):
            if isinstance(references, _SyncedReferences):
                super().__init__(**kw)
                self._references = dict(references.ref_map)
            else:
                super().__init__(references=references, **kw)

    DocumentModelManager.synced_references = property(synced_references, doc=original.__doc__)
    patch_doc.Serializer = CachedRefSerializer
    _INSTALLED = True
    return True
