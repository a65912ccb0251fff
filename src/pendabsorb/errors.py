"""Exceptions raised by pendabsorb.

Every error a user can cause by bad input is a :class:`ParameterError`, a
``ValueError`` subclass whose message names the offending parameter and the
allowed range, so the CLI and the dashboard can show it verbatim.
"""

from __future__ import annotations


class PendabsorbError(Exception):
    """Base class of every pendabsorb exception."""


class ParameterError(PendabsorbError, ValueError):
    """A parameter (or option) is outside its allowed range.

    Attributes
    ----------
    name : str
        The parameter's name as the user spells it (``"k1"``, ``"eps"``, ``"--points"``).
    allowed : str
        Human-readable description of the allowed range.
    """

    def __init__(self, name: str, value, allowed: str, hint: str = ""):
        self.name = name
        self.value = value
        self.allowed = allowed
        # a name the user typed may hold newlines or control characters: show those escaped so
        # the message stays one line and cannot rewrite a terminal or the page
        shown = name if not isinstance(name, str) or name.isprintable() else repr(name)
        msg = f"{shown} = {value!r} is not allowed: {allowed}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)
