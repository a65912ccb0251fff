"""The lab server itself: Panel's server with the session gate, memory policy, hardening and clean stop.

:func:`serve` wires the pieces of this package into Panel/Tornado: options (:mod:`.options`),
the session gate (:mod:`.gate`), the memory policy (:mod:`.memory`), headers, ``/components``,
``/readiness`` and logins (:mod:`.web`), log limits (:mod:`.logs`) and process control
(:mod:`.processes`).  docs/class-server.md is the operator's guide to all of it.
"""

from __future__ import annotations

import os
import secrets
import signal
import sys

from . import processes as proc
from .gate import FULL_PATH, SessionGauge, install_session_gate, make_full_handler
from .logs import install_log_limits, install_message_guard, log
from .memory import MemoryPolicy, collect_less
from .options import ServeOptions, find_app
from .web import ReadinessProbe, auth_kwargs, make_components_handler, make_header_transform, make_readiness_handler


def _destroy_sessions(server, timeout_s: float = 5.0) -> None:
    """Run every live session's on-destroyed callbacks before the process leaves.

    The dashboard cancels work and shuts its helper thread/process down in
    ``pn.state.on_session_destroyed``; sessions still open at shutdown must get that call too.
    """
    import asyncio

    try:
        contexts = list(server._tornado._applications.values())
    except AttributeError:
        return

    async def destroy_all():
        for ctx in contexts:
            for session in list(ctx.sessions):
                sc = ctx._session_contexts.get(session.id)
                if sc is None:
                    continue
                try:
                    r = ctx._application.on_session_destroyed(sc)
                    if asyncio.iscoroutine(r):
                        await r
                except Exception as exc:  # noqa: BLE001 - one bad session must not block the others
                    log.warning("session %s: destroy callback failed: %s", session.id, exc)

    try:
        server.io_loop.run_sync(destroy_all, timeout=timeout_s)
    except Exception as exc:  # noqa: BLE001 - shutting down regardless
        log.warning("destroying sessions at shutdown: %s", exc)


def _quiet_closed_sockets(loop) -> None:
    """Log a write to a websocket the browser already closed as one line, not a traceback.

    A student closing the tab while an update is in flight makes Tornado's unawaited write task
    fail with ``WebSocketClosedError``; asyncio then prints "Task exception was never retrieved"
    with a traceback for an event that is normal on a shared server.  Anything else goes to the
    default handler unchanged.
    """
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    def handler(lp, context):
        if isinstance(context.get("exception"), (WebSocketClosedError, StreamClosedError)):
            print("pendabsorb serve: a browser closed its connection during an update", file=sys.stderr)
            return
        lp.default_exception_handler(context)

    loop.set_exception_handler(handler)


def serve(opts: ServeOptions) -> int:
    """Run the lab server until it is told to stop; returns the process exit status (0).

    Raises
    ------
    ParameterError
        For an OAuth provider Panel does not know, or OAuth without ``PANEL_COOKIE_SECRET``.
    """
    collect_less()
    install_log_limits()
    from panel.io.server import get_server

    install_message_guard()

    app_path = find_app(opts.app)
    for w in opts.warnings():
        print(f"pendabsorb serve: warning: {w}", file=sys.stderr)
    if opts.dask_scheduler:
        os.environ["PENDABSORB_DASK_SCHEDULER"] = opts.dask_scheduler
    # Bokeh's "expensive error diagnostics" check every callback's signature with inspect at each
    # on_change -- ~680 per session, ~9 % of building one (bench/session_build.py); the tests run
    # the callbacks with them on.  An operator debugging a changed app can set it back to true.
    os.environ.setdefault("BOKEH_PERFORM_ERROR_DIAGNOSTICS", "false")
    # one secret for every worker (created before the fork), unless the operator pins one so that
    # tokens survive restarts; signed sessions refuse session ids the server did not issue.
    secret = os.environ.get("BOKEH_SECRET_KEY") or secrets.token_urlsafe(32)
    gauge = SessionGauge(opts.num_procs, per_slot=2 * opts.max_sessions + 64)
    memory = MemoryPolicy()  # this process's: each forked worker runs its own copy
    install_session_gate(opts, gauge, memory)
    parent_pid = os.getpid()
    if opts.num_procs > 1:
        proc.set_subreaper()
        proc.install_parent_signals(gauge, parent_pid)

    try:
        server = _get_server(get_server, opts, app_path, secret, gauge)
    finally:
        if os.getpid() == parent_pid and opts.num_procs > 1:
            # only the parent gets here this way: Tornado's fork loop ends with sys.exit(0) once every
            # worker has exited; cancel the straggler alarm, then stop any orphan it adopted
            signal.alarm(0)
            proc.terminate_tree(parent_pid, 2.0)
    # from here on this is a worker (or the only process)
    from tornado.process import task_id

    tid = task_id()
    if tid is not None:
        from ..service.workers import set_pdeathsig  # here, not before the fork: the parent loads no numba

        set_pdeathsig()
        if os.getppid() != parent_pid or gauge.stopping.value:
            os._exit(0)  # the parent died or is stopping while we were being forked
        gauge.bind(tid)
    proc.install_worker_signals(server)
    _quiet_closed_sockets(server.io_loop.asyncio_loop)
    url = f"http://{'localhost' if opts.address in ('0.0.0.0', '::') else opts.address}:{server.port}/"
    if tid in (None, 0):
        print(f"pendabsorb serve: {url} ({opts.num_procs} process{'es' if opts.num_procs > 1 else ''}, "
              f"at most {opts.max_sessions} sessions; health check {url}liveness)", file=sys.stderr, flush=True)
        if opts.show:
            server.io_loop.add_callback(lambda: server.show("/"))
    server.start()
    try:
        server.io_loop.start()
    finally:
        _destroy_sessions(server)
        try:
            server.stop(wait=False)
        except Exception:  # noqa: BLE001 - shutting down anyway; never turn a stop into a traceback
            pass
        proc.run_stop_hooks()  # the app's own clean-ups (its helper pool) before the tree goes
        proc.terminate_tree(os.getpid())
    if tid is not None:
        # a worker leaves at once: interpreter finalisation of the whole numba/panel stack takes
        # seconds, and the parent (and `docker stop`) should not wait for it
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    return 0


def _get_server(get_server, opts: ServeOptions, app_path: str, secret: str, gauge: SessionGauge):
    probe = ReadinessProbe()
    auth = auth_kwargs(opts)
    # XSRF cookies (Tornado checks the token of every form POST): the page posts nothing, the basic-auth
    # login form here carries the token; Panel's OAuth "password" provider posts a form without one
    xsrf = auth.get("oauth_provider") != "password"
    patterns = [
        (FULL_PATH, make_full_handler(), dict(opts=opts, gauge=gauge)),
        (r"/readiness", make_readiness_handler(), dict(probe=probe)),
        (r"/components/(.*)", make_components_handler(), {}),
    ]
    server = get_server(
        {"/": app_path},
        port=opts.port,
        address=opts.address,
        websocket_origin=list(opts.allow_websocket_origin) or None,
        show=False,
        start=False,
        title=opts.title,
        liveness=True,
        num_procs=opts.num_procs,
        check_unused_sessions_milliseconds=opts.check_unused_sessions_ms,
        unused_session_lifetime_milliseconds=opts.unused_session_lifetime_ms,
        session_token_expiration=opts.session_token_expiration_s,
        websocket_max_message_size=opts.websocket_max_message_size,
        use_xheaders=opts.use_xheaders,
        secret_key=secret.encode(),
        sign_sessions=True,
        generate_session_ids=True,
        xsrf_cookies=xsrf,
        # the login form's _xsrf cookie: SameSite here, Secure per request over TLS (LabLoginHandler)
        xsrf_cookie_kwargs={"samesite": "Lax"},
        extra_patterns=patterns,
        **auth,
    )
    server._tornado.transforms.append(make_header_transform(opts))
    return server
