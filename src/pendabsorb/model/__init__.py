"""The system itself: parameters, presets, the equations of motion and their symbolic derivation.

- :mod:`.parameters` -- :class:`Parameters` (frozen, validated), built on :mod:`.reduced` (the
  reduced and scaled forms, the static sag);
- :mod:`.presets` -- named starting points (the table is :mod:`.preset_data`), tuned to the chosen
  model's linear frequencies;
- :mod:`.equations` -- numba kernels of the right-hand sides (printed, centred, exact, linear);
- :mod:`.symbolic` -- sympy T, V and Lagrange's equations (tests and derivations only).

Importing this package loads neither numba nor sympy.
"""
