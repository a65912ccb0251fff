"""Dynamics of the full equations: continuation, periodic orbits (shooting, Floquet), sweeps,
Poincaré sections and spectra.

Public faces: :mod:`.continuation`, :mod:`.orbits` (over :mod:`.forcing`, :mod:`.shooting`,
:mod:`.tracker`, :mod:`.follow`, :mod:`.switching`, :mod:`.compare`) and :mod:`.sweeps` (over
:mod:`.sections`); every long computation takes the one progress-and-stop callback of
:mod:`.callback`.  Importing this package loads nothing numerical; its modules load numba on import.
"""
