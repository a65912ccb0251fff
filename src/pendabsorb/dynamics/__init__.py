"""Dynamics of the full equations: continuation, periodic orbits (shooting, Floquet), sweeps,
Poincaré sections and spectra.

Importing this package loads nothing numerical; its modules load numba on import.
"""
