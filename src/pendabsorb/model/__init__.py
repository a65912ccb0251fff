"""The system itself: parameters, presets, the equations of motion and their symbolic derivation.

- :mod:`.parameters` -- :class:`Parameters` (frozen, validated), the reduced and scaled forms;
- :mod:`.presets` -- named starting points, tuned to the chosen model's linear frequencies;
- :mod:`.equations` -- numba kernels of the right-hand sides (printed, centred, exact, linear);
- :mod:`.symbolic` -- sympy T, V and Lagrange's equations (tests and derivations only).

Importing this package loads neither numba nor sympy.
"""
