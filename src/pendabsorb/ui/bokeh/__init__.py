"""Everything of the dashboard that relies on Panel's or Bokeh's private state, in one place.

Each hook has an off switch, an environment variable read when it is used; off, the page runs on
Panel's and Bokeh's own code paths (slower, the same page):

========================================  =============================================  ==========================
module                                    what it does                                   off switch
========================================  =============================================  ==========================
:mod:`~pendabsorb.ui.bokeh.patches`       memoizes Bokeh's property defaults, lean        ``PENDABSORB_BOKEH_PATCHES=0``
                                          serialization, a cached PATCH-DOC reference map
:mod:`~pendabsorb.ui.bokeh.pull`          the first run goes into the document the        ``PENDABSORB_BEFORE_PULL=0``
                                          browser pulls, and nowhere else
:mod:`~pendabsorb.ui.bokeh.location`      the session's ``Location`` without Panel's      ``PENDABSORB_LOCATION_HOOK=0``
                                          query reader (it raises on 5000 digits)
:mod:`~pendabsorb.ui.bokeh.preload`       the page's head preloads the first screen's     ``PENDABSORB_PRELOAD_CSS=0``
                                          stylesheets
========================================  =============================================  ==========================

:data:`INTERNALS` names every private attribute these modules (and :mod:`pendabsorb.ui.widgets`'
``_priority_changes``) touch; ``tests/ui/test_ui_bokeh_internals.py`` checks each exists on the
installed Panel and Bokeh, so an upgrade that moves one fails there with its name, not as a
slower or broken page.  ``pyproject.toml`` pins both with an upper bound for the same reason.
"""

from __future__ import annotations

import os

# (module, dotted attribute path) of every Panel/Bokeh internal the dashboard relies on
INTERNALS: tuple[tuple[str, str], ...] = (
    # patches
    ("bokeh.core.has_props", "HasProps._overridden_defaults"),
    ("bokeh.core.has_props", "HasProps.query_properties_with_values"),
    ("bokeh.core.has_props", "HasProps.themed_values"),
    ("bokeh.core.has_props", "HasProps.lookup"),
    ("bokeh.core.property.descriptors", "PropertyDescriptor._get_default"),
    ("bokeh.core.property.descriptors", "PropertyDescriptor.has_unstable_default"),
    ("bokeh.core.property.descriptors", "UnsetValueError"),
    ("bokeh.core.property.singletons", "Undefined"),
    ("bokeh.core.property.wrappers", "PropertyValueContainer"),
    ("bokeh.core.property.bases", "ParameterizedProperty.__str__"),
    ("bokeh.core.serialization", "Serializer"),
    ("bokeh.document.models", "DocumentModelManager.synced_references"),
    ("bokeh.protocol.messages.patch_doc", "Serializer"),
    # pull
    ("panel.io.state", "state._connected"),
    ("panel.io.state", "_state._unblocked"),
    ("bokeh.server.session", "ServerSession._document_patched"),
    # location
    ("panel.io.state", "state._locations"),
    ("panel.io.location", "Location._syncing"),
    ("panel.io.location", "Location._update_synced"),
    ("panel.util", "edit_readonly"),
    # widgets: the browser's changes handled on the next tick instead of after the debounce
    ("panel.reactive", "Syncable._priority_changes"),
    ("panel.reactive", "Syncable._debounce"),
)


def enabled(switch: str) -> bool:
    """False when environment variable ``switch`` is ``"0"`` (the hook then leaves Panel/Bokeh alone)."""
    return os.environ.get(switch, "1") != "0"
