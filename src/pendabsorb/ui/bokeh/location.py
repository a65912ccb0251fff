"""The session's page address (Panel's ``Location``) without Panel's query reader.

Off switch: ``PENDABSORB_LOCATION_HOOK=0`` (then ``pn.state.location``, Panel's own, is used).
"""

from __future__ import annotations

from urllib.parse import urlsplit

import panel as pn
from panel.io.state import set_curdoc

from . import enabled

SWITCH = "PENDABSORB_LOCATION_HOOK"


def session_location(doc):
    """The session's ``pn.state.location``, built without Panel reading the query.

    Panel's own reader (``panel.util.parse_query``, run whenever ``Location.search`` changes)
    converts a long digit string with ``int()``, which raises beyond 4300 digits: a URL with
    ``?eps=`` and 5000 nines left an empty page.  The page reads its query itself
    (:func:`~pendabsorb.ui.state.parse_url`, each value capped in length before it is parsed), so
    Panel's reader is switched off for this Location (it only served ``Location.sync``, unused).
    """
    if not enabled(SWITCH):
        with set_curdoc(doc):
            return pn.state.location
    from panel.io.location import Location
    from panel.util import edit_readonly

    locs = pn.state._locations
    if doc in locs:
        return locs[doc]
    req = getattr(doc.session_context, "request", None)
    uri = str(getattr(req, "uri", "") or "")
    loc = Location()
    loc._syncing = True  # Location._update_synced returns at once: no parse_query of the raw query
    query = urlsplit(uri).query
    with set_curdoc(doc), edit_readonly(loc):
        loc.param.update(pathname=urlsplit(uri).path or "", search=("?" + query) if query else "")
    locs[doc] = loc
    return loc
