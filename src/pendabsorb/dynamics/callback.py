"""The one progress-and-stop callback of every long computation in :mod:`pendabsorb.dynamics`.

``on_point(value, record) -> bool | None`` is called after each point a computation keeps:
``value`` is the continued (or swept) parameter's value at that point, ``record`` a dict of the
point's data (which keys, per computation, is said by its docstring).  Returning ``False``
(exactly ``False``, not a falsy value) stops the computation at once: it returns what was done,
the point just reported included, with ``status == "stopped"`` and a message saying where.
Any other return value lets it go on.  :func:`continuation`, :func:`follow_orbits`,
:func:`resonance_orbits` and :func:`sweep` take it as their ``on_point`` keyword.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

OnPoint = Callable[[float, dict], "bool | None"]

STOPPED = "stopped"  # the status of a result cut short by on_point returning False


@dataclass(frozen=True)
class Outcome:
    """What every result of a long computation says first: ``status`` (``"done"`` when it covered
    what was asked, :data:`STOPPED` when ``on_point`` stopped it, else why it ended) and ``message``."""

    status: str
    message: str

    @property
    def success(self) -> bool:
        return self.status == "done"


class Stop(Exception):
    """Raised where a point was kept and ``on_point`` said stop; caught by the computation's loop."""


def report(on_point: OnPoint | None, value: float, record: dict) -> None:
    """Call ``on_point(value, record)``; raise :class:`Stop` when it returns ``False``."""
    if on_point is not None and on_point(float(value), record) is False:
        raise Stop
