"""``pendabsorb serve``: the dashboard served for a classroom, with safe defaults.

What this adds to a plain ``panel serve``:

* **Loopback by default** (``127.0.0.1``); listening elsewhere needs an explicit address, and
  the websocket origins the browser will use (``--allow-websocket-origin``).
* **A session cap** (``--max-sessions``, counted across all ``--num-procs`` workers in shared
  memory): a visitor beyond it is redirected to a small self-contained "the lab is full" page
  (HTTP 503 with ``Retry-After``) before any session is built.  Sessions are *signed* with a
  per-start secret, so a hand-made websocket cannot create sessions the page check never saw;
  tokens expire after ``--session-token-expiration`` seconds.
* **Idle cleanup**: a session with no open connection is destroyed after
  ``--unused-session-lifetime`` ms, checked every ``--check-unused-sessions`` ms, so a closed
  tab's memory comes back.
* **Small websocket messages** (``--websocket-max-message-size``): the dashboard sends only
  widget events, so multi-megabyte client messages are refused.
* **/liveness** always answers (Panel's ``liveness=True``); **/readiness** answers 200 only when
  a page can be built and the kernels load, for the Docker ``HEALTHCHECK``.
* **Clean stop**: SIGTERM/SIGINT to the server stops every worker process and their helpers,
  even after a ``kill -9`` of the parent.

Every option has a ``PENDABSORB_*`` environment twin, so the Docker image is configured without
rebuilding; a command-line flag wins over its variable (docs/class-server.md lists them).  The
app served at ``/`` is the dashboard's entry point :mod:`pendabsorb.serving.app` unless ``--app``
names another file.

This is the top layer: it imports panel/bokeh/tornado and :mod:`pendabsorb.ui`; nothing below it
imports it.  Its modules: :mod:`.options`, :mod:`.gate` (the session cap), :mod:`.memory` (the
collector and heap policy), :mod:`.processes` (/proc and signals), :mod:`.web` (headers,
``/components``, ``/readiness``, logins), :mod:`.logs`, :mod:`.server` (the wiring) and
:mod:`.app` (the entry point).
"""

from __future__ import annotations

from .gate import FULL_PATH, SessionGauge
from .options import ServeOptions, describe, find_app, options_from_env
from .server import serve

__all__ = ["FULL_PATH", "ServeOptions", "SessionGauge", "describe", "find_app", "options_from_env", "serve"]
