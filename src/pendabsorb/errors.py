"""Exceptions raised by pendabsorb.

Every error a user can cause by bad input is a :class:`ParameterError`, a
``ValueError`` subclass whose message names the offending parameter and the
allowed range, so the CLI and the dashboard can show it verbatim.

Every class here (and every subclass, such as :class:`pendabsorb.service.limits.BudgetExceeded`)
survives ``pickle`` with its message and fields intact, so an error raised in a helper process
(a ``ProcessPoolExecutor``, a Dask worker) reaches the caller as itself.  Python's default
``Exception`` pickling re-calls ``__init__`` with the message alone, which for a class with
required fields fails on unpickling and breaks the pool that carried it.
"""

from __future__ import annotations

import pickle


def _rebuild(cls, message: str, state: dict):
    """Unpickle an error without calling its ``__init__`` (whose signature is the class's own)."""
    obj = cls.__new__(cls)
    Exception.__init__(obj, message)
    obj.__dict__.update(state)
    return obj


class PendabsorbError(Exception):
    """Base class of every pendabsorb exception."""

    def __reduce__(self):
        message = str(self.args[0]) if len(self.args) == 1 else str(self)
        state = dict(self.__dict__)
        try:
            pickle.dumps(state)
        except Exception:  # noqa: BLE001 - an unpicklable offending value travels as its repr
            state = {k: (v if _picklable(v) else repr(v)) for k, v in state.items()}
        return _rebuild, (type(self), message, state)


def _picklable(v) -> bool:
    try:
        pickle.dumps(v)
    except Exception:  # noqa: BLE001 - any failure means "send the repr instead"
        return False
    return True


class ParameterError(PendabsorbError, ValueError):
    """A parameter (or option) is outside its allowed range.

    Attributes
    ----------
    name : str
        The parameter's name as the user spells it (``"k1"``, ``"eps"``, ``"--points"``).
    value : object
        The value that was refused.
    allowed : str
        Human-readable description of the allowed range.
    hint : str
        What to do about it ("" when nothing more to say).
    """

    def __init__(self, name: str, value, allowed: str, hint: str = ""):
        self.name = name
        self.value = value
        self.allowed = allowed
        self.hint = hint
        # a name the user typed may hold newlines or control characters: show those escaped so
        # the message stays one line and cannot rewrite a terminal or the page
        shown = name if not isinstance(name, str) or name.isprintable() else repr(name)
        msg = f"{shown} = {value!r} is not allowed: {allowed}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)
