"""Names the command line offers as choices, in a module of constants only.

Building the ``pendabsorb`` parser reads them; kept apart from :mod:`pendabsorb.dynamics.orbits` and
:mod:`pendabsorb.dynamics.sweeps` (which re-export them) so that it imports no numerical code: numba alone
took ~0.2 s of every command's start, ``pendabsorb serve`` (whose port should open at once) and
``pendabsorb --help`` included.
"""

VARY = ("Omega1", "Omega", "F", "a", "b", "eps")
"""Parameters a branch of periodic orbits (or a sweep) can be continued in."""

WINDOWS = ("hann", "hamming", "blackman", "rect")
"""Tapering windows of :func:`pendabsorb.dynamics.sweeps.spectrum`."""

__all__ = ["VARY", "WINDOWS"]
