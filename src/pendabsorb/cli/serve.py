"""``pendabsorb serve``: start the dashboard server (a command group of :mod:`pendabsorb.cli`).

Flags override the ``PENDABSORB_*`` environment (see :mod:`pendabsorb.serving`); a flag left
unset keeps the variable's value or the classroom default.  Panel is imported only when the
server actually starts, so ``pendabsorb --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_serve(args) -> int:
    from .. import serving as srv

    opts = srv.options_from_env(
        app=args.app, address=args.address, port=args.port,
        allow_websocket_origin=args.allow_websocket_origin or None, num_procs=args.num_procs,
        max_sessions=args.max_sessions, unused_session_lifetime_ms=args.unused_session_lifetime,
        check_unused_sessions_ms=args.check_unused_sessions,
        session_token_expiration_s=args.session_token_expiration,
        websocket_max_message_size=args.websocket_max_message_size, show=args.show,
        use_xheaders=args.use_xheaders, dask_scheduler=args.dask_scheduler, oauth_provider=args.oauth_provider,
        frame_ancestors=args.frame_ancestors or None)
    if args.dry_run:
        doc = srv.describe(opts)
        doc["app"] = srv.find_app(opts.app)
        doc["warnings"] = opts.warnings()
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    return srv.serve(opts)


def register(subparsers) -> None:
    """Add the ``serve`` subcommand to the ``pendabsorb`` parser."""
    sp = subparsers.add_parser(
        "serve", help="serve the dashboard (classroom defaults: loopback, session cap, idle cleanup)",
        description="Serve the pendabsorb dashboard. Every flag has a PENDABSORB_* environment twin "
                    "(e.g. PENDABSORB_PORT); the flag wins.")
    sp.add_argument("--app", default=None, metavar="APP.py",
                    help="a Panel app file to serve instead of the dashboard (pendabsorb.serving.app; "
                         "env PENDABSORB_APP)")
    sp.add_argument("--address", default=None, help="interface to listen on (default 127.0.0.1; 0.0.0.0 for all)")
    sp.add_argument("--port", type=int, default=None, help="TCP port (default 5006)")
    sp.add_argument("--allow-websocket-origin", action="append", default=[], metavar="HOST[:PORT]",
                    help="host name the browser uses to reach the server (repeatable; needed beyond localhost)")
    sp.add_argument("--num-procs", type=int, default=None, help="worker processes (default 1)")
    sp.add_argument("--max-sessions", type=int, default=None,
                    help="live sessions allowed; later visitors get a 'lab is full' page (default 40)")
    sp.add_argument("--unused-session-lifetime", type=int, default=None, metavar="MS",
                    help="destroy a session this many ms after its last connection closed (default 30000)")
    sp.add_argument("--check-unused-sessions", type=int, default=None, metavar="MS",
                    help="how often idle sessions are looked for, ms (default 10000)")
    sp.add_argument("--session-token-expiration", type=int, default=None, metavar="S",
                    help="seconds a page's session token stays valid (default 300)")
    sp.add_argument("--websocket-max-message-size", type=int, default=None, metavar="BYTES",
                    help="largest message a browser may send (default 8 MiB)")
    sp.add_argument("--use-xheaders", action="store_true", default=None,
                    help="trust X-Forwarded-* headers (only behind your own reverse proxy)")
    sp.add_argument("--dask-scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="Dask scheduler for sweeps (env PENDABSORB_DASK_SCHEDULER)")
    sp.add_argument("--oauth-provider", default=None, metavar="NAME",
                    help="log students in through Panel's OAuth (github, google, azure, ...); key, secret and "
                         "cookie secret from PANEL_OAUTH_KEY / PANEL_OAUTH_SECRET / PANEL_COOKIE_SECRET")
    sp.add_argument("--frame-ancestors", action="append", default=[], metavar="ORIGIN",
                    help="a site allowed to show the lab in a frame, e.g. https://lms.example.org (repeatable; "
                         "default: none but the lab itself; env PENDABSORB_FRAME_ANCESTORS, comma separated)")
    sp.add_argument("--show", action=argparse.BooleanOptionalAction, default=False,
                    help="open a browser tab on start (default --no-show)")
    sp.add_argument("--dry-run", action="store_true", help="print the effective configuration as JSON and exit")
    sp.set_defaults(func=_cmd_serve)
