"""Sweep oracle for the ordering stress case: ``tests/data/mst_order_c2.csv`` (+ ``.json``: how it was made).

The primary preset (centered model, resonance ``primary``) at eps = 0.05 with the absorber
damping held at the practical c2 = 0.05 (so c2_hat = c2/eps^2 = 20, docs/physics.md §4,
"ordering stress").  Up and down sweeps of the full equations over Omega1 around the peak, each
point settled by :func:`pendabsorb.dynamics.sweeps.settle` with long settling (settle_tol 2e-6, at least
200 forcing periods), the state carried from one value to the next as an experiment does, and
a small kick (phi += 1e-4 rad, u += 1e-4 m) before each point so that a weakly unstable
symmetric orbit cannot "settle" on round-off (the same procedure as the 1:1 and 2:1 oracles).

Columns: ``direction``, ``Omega1`` (rad/s), ``ratio`` (Omega1/omega1), ``phi_amp`` (rad, half
peak-to-peak), ``u_amp`` (m), ``settled``, ``response_periods``, ``periods``.

Run: ``python bench/mst_order_oracle.py`` (a few minutes on one core).
"""

from __future__ import annotations

import datetime
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pendabsorb.dynamics.orbits import params_with
from pendabsorb.dynamics.sweeps import SweepOptions, settle
from pendabsorb.model import equations as models
from pendabsorb.model.presets import preset

ROOT = Path(__file__).resolve().parents[1]
KICK = (1e-4, 1e-4)
CASE = dict(preset="primary", resonance="primary", model="centered", eps=0.05, c2_hat=20.0, lo=0.998, hi=1.003,
            points=41, fine_lo=1.00015, fine_hi=1.0004, fine_points=51)
OPTIONS = dict(settle_tol=2e-6, min_periods=200, max_periods=100_000)


def params():
    """The stress case's parameters (the preset's hatted values, c2_hat = 20)."""
    c = CASE
    return preset(c["preset"], c["model"], eps=c["eps"]).with_values(c2_hat=c["c2_hat"])


def build() -> dict:
    c = CASE
    p = params()
    w1 = p.omega_linear(c["model"])[0]
    ratios = np.linspace(c["lo"], c["hi"], c["points"])
    fine = np.linspace(c["fine_lo"], c["fine_hi"], c["fine_points"])
    opts = SweepOptions(**OPTIONS)
    rows, x = [], None
    t0 = time.time()
    # the peak is sharp (the coarse sweeps jump within one step): a fine pass over the peak,
    # started from rest below it (one state there: up and down coarse sweeps agree), up then down
    for direction, order in (("up", ratios), ("down", ratios[::-1]), ("up-fine", fine), ("down-fine", fine[::-1])):
        if direction == "up-fine":
            x = None
        for r in order:
            P = params_with(p, "Omega1", float(r * w1))
            y = models.initial_state(P, c["model"]) if x is None else x.copy()
            y[0] += KICK[0]
            y[2] += KICK[1]
            st = settle(P, model=c["model"], y0=y, options=opts)
            x = None if st["diverged"] else st["x_end"]
            rows.append({"direction": direction, "Omega1": float(r * w1), "ratio": float(r),
                         "phi_amp": float(st.get("phi_amp", np.nan)), "u_amp": float(st.get("u_amp", np.nan)),
                         "settled": int(bool(st["settled"])), "response_periods": int(st["response_periods"]),
                         "periods": int(st["periods"])})
            print(direction, f"{r:.6f}", f"{rows[-1]['phi_amp']:.6f}", rows[-1]["settled"], rows[-1]["periods"],
                  flush=True)
    try:
        git = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        git = ""
    s = p.scaled
    meta = {"case": "c2 = 0.05 held at eps = 0.05 (c2_hat = 20)", "preset": c["preset"], "resonance": c["resonance"],
            "model": c["model"], "eps": c["eps"], "c1_hat": s.c1_hat, "c2_hat": s.c2_hat, "f_hat": s.f_hat,
            "c2": p.reduced.c2, "vary": "Omega1", "omega1": w1,
            "grid": {"ratio_from": c["lo"], "ratio_to": c["hi"], "points": c["points"], "directions": ["up", "down"],
                     "fine": {"ratio_from": c["fine_lo"], "ratio_to": c["fine_hi"], "points": c["fine_points"],
                              "directions": ["up-fine", "down-fine"], "start": "from rest at ratio_from"}},
            "settling": dict(OPTIONS, kick_phi=KICK[0], kick_u=KICK[1], carried_state=True),
            "command": "python bench/mst_order_oracle.py",
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), "git": git,
            "seconds": round(time.time() - t0, 1), "columns": list(rows[0])}
    return {"rows": rows, "meta": meta}


def main(argv):
    sys.path.insert(0, str(ROOT / "scripts"))
    from make_oracle import write_oracle  # the sweep oracles' one file format

    write_oracle(ROOT / "tests" / "data" / "mst_order_c2.csv", build())


if __name__ == "__main__":
    main(sys.argv[1:])
