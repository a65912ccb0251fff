"""A destroyed session leaves nothing of itself alive: memory returns after a class leaves (docs/class-server.md).

An app file serving :class:`pendabsorb.ui.App` (as the entry point pendabsorb.serving.app does) is run by Bokeh's own
session machinery -- ``ApplicationContext`` creates sessions exactly as a page load does and
``_discard_session`` is the path the server's unused-session cleanup takes -- so every reference
the dashboard, Panel or the helper pool could keep is in play.  After the sessions are discarded
and garbage is collected, weak references to their documents and ``App`` objects must be dead.
Deterministic: the event loop is run until each step has completed (no timing in any assertion).
"""

from __future__ import annotations

import asyncio
import gc
import weakref

import pytest

pytest.importorskip("panel")

APP_FILE = """
import panel as pn
from pendabsorb.ui import App
pn.extension("katex", sizing_mode="stretch_width", notifications=False)
App().servable(title="pendabsorb lab")
"""


@pytest.fixture(scope="module")
def app_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("memory") / "lab_app.py"
    path.write_text(APP_FILE)
    return str(path)


def _apps():
    from pendabsorb.ui.app import App

    return [o for o in gc.get_objects() if isinstance(o, App)]


async def _open_and_discard(app_file: str, n: int, between=None):
    from bokeh.application.handlers.document_lifecycle import DocumentLifecycleHandler
    from bokeh.server.contexts import ApplicationContext
    from bokeh.util.token import generate_jwt_token, generate_session_id
    from panel.io.application import build_single_handler_application
    from tornado.httputil import HTTPHeaders, HTTPServerRequest, RequestStartLine
    from tornado.ioloop import IOLoop

    application = build_single_handler_application(app_file)
    application.add(DocumentLifecycleHandler())  # as BokehTornado does: runs the documents' destroy hooks
    ctx = ApplicationContext(application, io_loop=IOLoop.current(), url="/")
    before = {id(a) for a in _apps()}
    sessions = []
    for _ in range(n):
        sid = generate_session_id()
        # a page request as the server sees it (Panel reads the URL's arguments from it)
        request = HTTPServerRequest(start_line=RequestStartLine("GET", "/", "HTTP/1.1"),
                                    headers=HTTPHeaders({"Host": "127.0.0.1"}))
        token = generate_jwt_token(sid, extra_payload={"arguments": {}, "cookies": {}, "headers": {}})
        sessions.append(await ctx.create_session_if_needed(sid, request=request, token=token))
    docs = [weakref.ref(s.document) for s in sessions]
    new = [a for a in _apps() if id(a) not in before]
    apps = [weakref.ref(a) for a in new]
    executors = [a._executor for a in new if a._executor is not None]
    del new
    for _ in range(200):  # the first run is applied on the next ticks of the event loop
        if all(a().result is not None for a in apps):
            break
        await asyncio.sleep(0.01)
    for a in apps:  # the sessions really ran the dashboard (built, computed, no error shown)
        assert a().result is not None and a().counts["recomputes"] >= 1 and not a().error.visible
    if between is not None:
        await between(sessions)
    for s in sessions:
        await ctx._discard_session(s, lambda _s: True)
    del sessions
    for ex in executors:  # a chunk still computing holds its App until it returns: wait for it
        ex.shutdown(wait=True)
    await asyncio.sleep(0)  # let callbacks scheduled by the destroy hooks run once
    return docs, apps


def _run(coro):
    loop = asyncio.new_event_loop()
    try:
        out = loop.run_until_complete(coro)
        # tasks the sessions left (Panel's busy-indicator throttle sleeps a few hundred ms) hold
        # their document while pending, as on a live server until they end: let them end
        pending = asyncio.all_tasks(loop)
        if pending:
            loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
        # the destroyed sessions' timeouts are cancelled (bokeh removes a session's callbacks), but
        # asyncio drops cancelled timers lazily as the loop runs on, so a loop about to close still
        # holds them: run the live ones out, then drop the cancelled ones as a running loop would
        for _ in range(20):  # live timers (Panel schedules a gc.collect after a destroy): let them fire
            live = [h for h in loop._scheduled if not h.cancelled()]
            if not live:
                break
            loop.run_until_complete(asyncio.sleep(max(0.0, min(h.when() for h in live) - loop.time())))
        assert live == [], f"destroyed sessions keep rescheduling timers: {live}"
        loop._scheduled.clear()
        return out
    finally:
        loop.close()


def _alive(refs):
    gc.collect()
    return [r for r in refs if r() is not None]


def test_discarded_sessions_leave_no_document_or_app_alive(app_file):
    docs, apps = _run(_open_and_discard(app_file, 3))
    assert len(docs) == 3 and len(apps) == 3  # one App per session, built by the app file
    assert _alive(apps) == [], "a destroyed session's App is still referenced"
    assert _alive(docs) == [], "a destroyed session's Document is still referenced"


def test_sessions_that_moved_a_control_leave_nothing_alive(app_file):
    """A session that ran a recompute (worker thread, helper-pool futures, caches) is freed too."""

    async def move(sessions):
        from pendabsorb.ui.app import App

        for s in sessions:
            app = next(o for o in gc.get_objects() if isinstance(o, App) and o._doc is s.document)
            app.state.eps = app.state.eps * 1.1  # one recompute: chunks in the session's thread
            # run the document's next-tick callbacks (first chunk, panes) as the server would
            for _ in range(500):
                if app.result.request.params.eps == app.state.eps:
                    break
                await asyncio.sleep(0.01)
            assert app.result.request.params.eps == app.state.eps

    docs, apps = _run(_open_and_discard(app_file, 2, move))
    assert _alive(apps) == [], "a destroyed session's App is still referenced"
    assert _alive(docs) == []
