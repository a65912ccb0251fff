"""The server's logs: one short line per browser message Bokeh refused, tracebacks only for the server's faults.

A hostile browser can send megabyte values and malformed frames; each becomes one capped warning
line instead of several copies of the value and a traceback (docs/class-server.md, "Security note").
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger("pendabsorb.serving")

LOG_LINE_MAX = 2000  # characters of one log message
VALUE_MAX = 200  # characters of a rejected value shown in the log
REJECTS_PER_CONNECTION = 20  # rejected messages within REJECT_WINDOW_S that close a connection
REJECT_WINDOW_S = 10.0
_SERVING = str(Path(__file__).resolve().parent) + "/"  # this folder
_PACKAGE = str(Path(__file__).resolve().parents[1]) + "/"  # pendabsorb


def short(text: str, n: int = VALUE_MAX) -> str:
    text = str(text)
    return text if len(text) <= n else f"{text[:n]}... ({len(text):,} characters)"


def install_log_limits() -> None:
    """Cap every log record's message (``LOG_LINE_MAX``) and each traceback line (300 characters).

    A browser can send a 1 MiB string; Bokeh's own log lines quote the message and the error, each
    holding it: ten such messages grew the log by 63 MB.  Applied to every record, whoever logs it.
    """
    import traceback

    old = logging.getLogRecordFactory()
    if getattr(old, "_pendabsorb", False):
        return

    def factory(*args, **kwargs):
        rec = old(*args, **kwargs)
        try:
            text = rec.getMessage()
        except Exception:  # noqa: BLE001 - a bad format string is the logger's business
            return rec
        if len(text) > LOG_LINE_MAX:
            rec.msg, rec.args = short(text, LOG_LINE_MAX), ()
        if rec.exc_info and rec.exc_info[1] is not None and not rec.exc_text:
            lines = "".join(traceback.format_exception(*rec.exc_info)).rstrip("\n").splitlines()
            rec.exc_text = "\n".join(short(line, 300) for line in lines)
        return rec

    factory._pendabsorb = True
    logging.setLogRecordFactory(factory)


def server_fault(exc: BaseException) -> bool:
    """Whether an error handling a browser's message is this server's own fault -- this package's or
    the app's code in the traceback -- rather than a message Bokeh refused (validation,
    deserialization, an unknown event or reference, however Bokeh words it)."""
    tb = exc.__traceback__
    while tb is not None:
        fn = tb.tb_frame.f_code.co_filename
        # the server's own frames (the message guard, the session gate) relay what Bokeh raised
        if (fn.startswith(_PACKAGE) and not fn.startswith(_SERVING)) or fn.endswith("app.py"):
            return True
        tb = tb.tb_next
    return False


def _note_reject(connection) -> None:
    """Count a rejected message on its connection; close the connection beyond the rate limit."""
    import time

    now = time.monotonic()
    times = getattr(connection, "_pendabsorb_rejects", None)
    if times is None:
        times = []
        connection._pendabsorb_rejects = times
    times.append(now)
    while times and now - times[0] > REJECT_WINDOW_S:
        times.pop(0)
    if len(times) > REJECTS_PER_CONNECTION:
        sock = getattr(connection, "_socket", None)
        log.warning("closing a browser connection: %d rejected messages in %g s", len(times), REJECT_WINDOW_S)
        if sock is not None:
            sock.close(1008, "too many rejected messages")


def install_message_guard() -> None:
    """Bokeh's message handler, logging a rejected browser message once, briefly, without traceback.

    Bokeh logged each failed PATCH-DOC with the whole message, the error and a traceback (about six
    copies of a 1 MiB value); now a value Bokeh refuses is one warning line with the value cut at
    ``VALUE_MAX`` characters, the error sent back to the browser is cut too, and a connection
    sending more than ``REJECTS_PER_CONNECTION`` rejected messages in ``REJECT_WINDOW_S`` is
    closed.  Errors raised by this server's own code keep their traceback (log lines capped).
    """
    from bokeh.protocol.exceptions import ProtocolError
    from bokeh.server.protocol_handler import ProtocolHandler

    if getattr(ProtocolHandler.handle, "_pendabsorb", False):
        return

    async def handle(self, message, connection):
        handler = self._handlers.get(message.msgtype)
        if handler is None:
            raise ProtocolError(f"{short(message.msgtype, 40)} message not expected on server")
        try:
            return await handler(message, connection)
        except Exception as exc:  # noqa: BLE001 - what Bokeh's own handler catches, logged better
            text = short(f"{type(exc).__name__}: {exc}")
            if server_fault(exc):
                log.error("error handling a %s message: %s", message.msgtype, text, exc_info=True)
            else:
                log.warning("rejected a %s message from a browser: %s", message.msgtype, text)
                _note_reject(connection)
            return connection.error(message, text)

    handle._pendabsorb = True
    ProtocolHandler.handle = handle

    class RefusedWebsocket(logging.Filter):
        """Tornado's "Uncaught exception" for a websocket Bokeh refused in ``open`` (a forged, garbled
        or expired token: ProtocolError, KeyError, UnicodeDecodeError, ...): one line, no traceback."""

        def filter(self, record):
            exc = record.exc_info[1] if record.exc_info else None
            if exc is None or not str(record.msg).startswith("Uncaught exception"):
                return True
            try:
                text = record.getMessage()
            except Exception:  # noqa: BLE001
                return True
            if " /ws" in text.split("\n", 1)[0] and not server_fault(exc):
                record.msg, record.args = "refused a websocket: %s", (short(f"{type(exc).__name__}: {exc}"),)
                record.exc_info = record.exc_text = None
                record.levelno, record.levelname = logging.WARNING, "WARNING"
            return True

    logging.getLogger("tornado.application").addFilter(RefusedWebsocket())

    class UnparsedMessage(logging.Filter):
        """Bokeh's "Unhandled exception receiving a message" (frames that are not a Bokeh message, e.g.
        a header that is not JSON): one line, no traceback; Bokeh closes the connection itself."""

        def filter(self, record):
            if str(record.msg).startswith("Unhandled exception receiving a message"):
                exc = record.exc_info[1] if record.exc_info else None
                record.msg, record.args = "refused a websocket frame that is not a Bokeh message: %s", (
                    short(f"{type(exc).__name__}: {exc}" if exc is not None else "?"),)
                record.exc_info = record.exc_text = None
                record.levelno, record.levelname = logging.WARNING, "WARNING"
            return True

    logging.getLogger("bokeh.server.views.ws").addFilter(UnparsedMessage())
