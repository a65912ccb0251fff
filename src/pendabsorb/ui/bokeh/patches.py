"""Cheaper Bokeh bookkeeping for a server of many sessions (Bokeh 3.x internals, guarded).

Memoizations of pure functions and one skipped no-op, each checked by
``tests/ui/test_ui_bokeh_patches.py`` to leave Bokeh's output byte for byte as it was;
``PENDABSORB_BOKEH_PATCHES=0`` leaves Bokeh untouched.

**Property defaults.**  Every read of a property never set on a model recomputes its default:
the class's overridden defaults merged over its MRO, the default copied, then validated and
transformed by ``prepare_value``.  A session's ~600 models make ~17,000 such reads while the page
is built and serialized -- about a quarter of the server's CPU per new session (cProfile of
``App()`` + ``server_doc`` + ``to_json``).  For an immutable default (None, str, bool, int, float)
of a model with no theme override the answer depends only on (descriptor, class), so it is
computed once per process.  Mutable defaults keep Bokeh's per-model handling.

Reading a model's theme overrides (``themed_values``, asked on every default read) is a plain
instance-dict lookup instead of a missed ``getattr`` that raises and catches AttributeError.

**Serialization.**  ``to_json`` reads every property of every model before dropping the ones
never set.  The patched query skips those reads (see ``_install_lean_serialization``).

**PATCH-DOC references.**  Each message Bokeh writes begins with
``Serializer(references=doc.models.synced_references)``, which builds ``{id(model): model.ref}``
over every model of the document: ~600 Python-level property reads and dict constructions for
this dashboard, per message, ~9 messages per slider move -- about 10 % of a loaded server's CPU
per move (py-spy on ``bench/load.py``).

The map only changes when the document's model graph does, and Bokeh replaces
``DocumentModelManager._models`` by a new dict on every ``recompute()`` (or grows it in place on
``__setitem__``).  So the map is cached per document, keyed by that dict's identity and length,
and used only while no model is new (a new model must be serialized in full, not referenced);
the serializer gets a copy, as Bokeh's own adds refs to it while encoding.  Anything unexpected
(another Bokeh layout of these internals) leaves Bokeh's code path untouched.
"""

from __future__ import annotations

from . import enabled

SWITCH = "PENDABSORB_BOKEH_PATCHES"
_INSTALLED = False
_IMMUTABLE = (str, int, float, bool, type(None))


class _SyncedReferences(set):
    """``synced_references`` as Bokeh returns it, plus the ``id -> ref`` map to start a serializer."""

    __slots__ = ("ref_map",)


def _install_default_cache() -> bool:
    try:
        from bokeh.core.has_props import HasProps
        from bokeh.core.property.descriptors import PropertyDescriptor
    except ImportError:  # pragma: no cover - another Bokeh
        return False
    original = PropertyDescriptor.__dict__.get("_get_default")
    merged = HasProps.__dict__.get("_overridden_defaults")
    if not callable(original) or not isinstance(merged, classmethod):
        return False  # pragma: no cover - another Bokeh
    cache: dict = {}
    merged_cache: dict = {}
    missing = object()

    def _get_default(self, obj):
        key = (id(self), obj.__class__)  # descriptors and classes live as long as the process
        themed = obj.themed_values()
        if themed is not None and self.name in themed:
            return original(self, obj)
        value = cache.get(key, missing)
        if value is missing:
            value = original(self, obj)
            if type(value) in _IMMUTABLE and not self.has_unstable_default(obj):
                cache[key] = value
        return value

    def _overridden_defaults(cls):
        # read-only for its callers (themed_default); a class's overrides are fixed when it is made
        try:
            return merged_cache[cls]
        except KeyError:
            out = merged_cache[cls] = merged.__func__(cls)
            return out

    PropertyDescriptor._get_default = _get_default
    HasProps._overridden_defaults = classmethod(_overridden_defaults)

    themed_values = HasProps.__dict__.get("themed_values")
    if callable(themed_values) and "__slots__" not in HasProps.__dict__:
        # Bokeh's ``getattr(self, '__themed_values__', None)`` misses on every model without a
        # theme, and each miss goes through HasProps.__getattr__ and a raised AttributeError:
        # ~58,000 of them per session build.  apply_theme stores the dict on the instance.
        def _themed_values(self):
            return self.__dict__.get("__themed_values__")

        _themed_values.__doc__ = themed_values.__doc__
        HasProps.themed_values = _themed_values

    from bokeh.core.property.bases import ParameterizedProperty

    describe = ParameterizedProperty.__dict__.get("__str__")
    if callable(describe):
        # e.g. Dict.validate formats "expected a dict of type Dict(String, Any)" on every call,
        # error or not; a property's type parameters never change once it is made
        names: dict = {}

        def __str__(self):
            try:
                return names[id(self)][1]
            except KeyError:
                text = describe(self)
                names[id(self)] = (self, text)  # the property itself keeps its id from being reused
                return text

        ParameterizedProperty.__str__ = __str__
    return True


def _install_lean_serialization() -> bool:
    from bokeh.core.has_props import HasProps
    from bokeh.core.property.descriptors import UnsetValueError
    from bokeh.core.property.singletons import Undefined
    from bokeh.core.property.wrappers import PropertyValueContainer

    original = HasProps.__dict__.get("query_properties_with_values")
    if not callable(original):
        return False  # pragma: no cover - another Bokeh

    def query_properties_with_values(self, query, *, include_defaults=True, include_undefined=False):
        if include_defaults:
            return original(self, query, include_defaults=True, include_undefined=include_undefined)
        # Bokeh's loop reads every property, then drops those never set -- ~60 % of to_json per
        # session (bench/session_build.py).  Same selection without the reads; a property with
        # no default at all is still read, so an unset required one still raises.
        themed_keys: set = set()
        selected = set(self._property_values) | set(self._unstable_default_values)
        themed = self.themed_values()
        if themed is not None:
            themed_keys = set(themed)
            selected |= themed_keys
        overrides = type(self)._overridden_defaults()
        result = {}
        for key in self.properties(_with_props=True):
            descriptor = self.lookup(key)
            if not query(descriptor):
                continue
            if key not in selected and overrides.get(key, descriptor.property._default) is not Undefined:
                continue
            try:
                value = descriptor.get_value(self)
            except UnsetValueError:
                if not include_undefined:
                    raise
                value = Undefined
            else:
                if key not in selected:
                    continue
                if (key not in themed_keys and isinstance(value, PropertyValueContainer)
                        and key in self._unstable_default_values):
                    continue
            result[key] = value
        return result

    HasProps.query_properties_with_values = query_properties_with_values
    return True


def install() -> bool:
    """Install the default memo, the lean serialization and the reference map (idempotent);
    False if disabled or Bokeh's internals differ."""
    global _INSTALLED
    if _INSTALLED:
        return True
    if not enabled(SWITCH):
        return False
    if not (_install_default_cache() and _install_lean_serialization()):
        return False  # pragma: no cover - another Bokeh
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
