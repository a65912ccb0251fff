"""The page's head asks for the first screen's stylesheets at once.

Off switch: ``PENDABSORB_PRELOAD_CSS=0`` (Panel's own page template, unchanged).
"""

from __future__ import annotations

from . import enabled

SWITCH = "PENDABSORB_PRELOAD_CSS"

# a string template extends Panel's page template (panel.io.server: "{% extends base %}" + it);
# the links are listed when the page is rendered, after Panel has pointed every stylesheet at
# this server's static route
_PRELOAD_TEMPLATE = """{% block postamble %}{{ super() }}
{%- for href in pendabsorb_stylesheets() %}
    <link rel="preload" as="style" href="{{ href }}">
{%- endfor %}
{% endblock %}"""


def preload_stylesheets(doc) -> None:
    """Have the page's HTML ask for the first screen's stylesheets at once.

    Panel's components link their CSS files from inside their shadow roots, so the browser only
    asks for them once it builds those views -- a dozen requests in the middle of drawing the page
    (0.15 s on a loaded machine, a round trip the layout waits for).  Listed as ``preload`` links
    in the page's head, they load while the browser fetches BokehJS, and the components' links are
    then served from the browser's memory cache.
    """
    if not enabled(SWITCH):
        return
    from bokeh.models import ImportedStyleSheet

    def hrefs():
        urls = {m.url for m in doc.models if isinstance(m, ImportedStyleSheet)}
        return sorted(u for u in urls if u.split("?")[0].endswith(".css"))

    doc.template_variables["pendabsorb_stylesheets"] = hrefs
    doc.template = _PRELOAD_TEMPLATE
