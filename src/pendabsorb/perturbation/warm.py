"""Compile (and write to numba's on-disk cache) every kernel of the engine once.

A cold machine spends about a minute compiling the numba kernels on first use; run
``python -m pendabsorb.perturbation.warm`` at image build time so no user pays it.
"""

from __future__ import annotations

import time


def warmup(verbose: bool = False) -> float:
    """Run a tiny time solution, steady-state search and resonance curve; returns seconds spent."""
    from ..model.parameters import Parameters
    from . import resonance_curve, solve, steady_states

    t0 = time.perf_counter()
    p = Parameters.preset("primary", "centered")
    solve(p, model="centered", resonance="primary", t_end=1.0, points=11)
    steady_states(p, model="centered", resonance="primary")
    resonance_curve(p, model="centered", resonance="primary", vary="sigma1", start=-1.0, stop=1.0, points=20)
    el = time.perf_counter() - t0
    if verbose:
        print(f"pendabsorb.perturbation kernels ready in {el:.1f} s")
    return el


if __name__ == "__main__":  # pragma: no cover
    warmup(verbose=True)
