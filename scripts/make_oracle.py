"""Regenerate the sweep oracles ``tests/data/oracle_<case>.csv`` (+ ``.json``: how they were made).

Up and down sweeps of the full equations (centered model, eps = 0.05) on a fine grid of Omega1,
each point settled by :func:`pendabsorb.dynamics.sweeps.settle` with long settling, the state carried from
one value to the next as an experiment does.  Before settling, every point gets a small kick
(``KICK``: phi += 1e-4 rad, u += 1e-4 m): with torque forcing only, the equations are invariant
under (phi, u)(t) -> (-phi, u)(t + T/2), and a sweep that starts on a symmetric orbit keeps the
symmetry-breaking component at round-off, where a weakly unstable symmetric orbit "settles"
(a multiplier 1.0002 grows the round-off only a few-fold over the settling).  The kick is the
experiment's noise: an orbit that settles from it is stable.

Columns: ``direction`` (up/down), ``Omega1`` (rad/s), ``ratio`` (Omega1/omega1), ``phi_amp``
(rad), ``u_amp`` (m; half peak-to-peak of u - u_s over the settled response period),
``settled`` (1/0), ``response_periods`` (1, 2; 0 when not settled), ``periods`` (forcing periods
integrated).

Run: ``python scripts/make_oracle.py [1to1|2to1 ...]`` (several minutes per case on one core).
"""

from __future__ import annotations

import csv
import datetime
import json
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
KICK = (1e-4, 1e-4)  # (phi rad, u m)
CASES = {
    # the tuned absorber above its threshold: the symmetric (absorber-at-rest) orbit loses
    # stability in a window on the lower branch, where the absorber swings at Omega1
    "1to1": dict(preset="internal-1to1", resonance="primary,internal-1to1", f_hat=6.0, lo=0.9992, hi=0.9996,
                 points=41),
    "2to1": dict(preset="internal-2to1", resonance="primary,internal-2to1", f_hat=1.0, lo=0.995, hi=1.005,
                 points=41),
}
OPTIONS = dict(settle_tol=2e-6, min_periods=200, max_periods=100_000)


def params_of(case: str):
    c = CASES[case]
    return preset(c["preset"], "centered", eps=0.05).with_values(f_hat=c["f_hat"], c1_hat=0.5, c2_hat=0.5)


def build(case: str) -> dict:
    c = CASES[case]
    p = params_of(case)
    w1 = p.omega_linear("centered")[0]
    ratios = np.linspace(c["lo"], c["hi"], c["points"])
    opts = SweepOptions(**OPTIONS)
    rows, x = [], None
    t0 = time.time()
    for direction, order in (("up", ratios), ("down", ratios[::-1])):
        for r in order:
            P = params_with(p, "Omega1", float(r * w1))
            y = models.initial_state(P, "centered") if x is None else x.copy()
            y[0] += KICK[0]
            y[2] += KICK[1]
            st = settle(P, model="centered", y0=y, options=opts)
            x = None if st["diverged"] else st["x_end"]
            rows.append({"direction": direction, "Omega1": float(r * w1), "ratio": float(r),
                         "phi_amp": float(st.get("phi_amp", np.nan)), "u_amp": float(st.get("u_amp", np.nan)),
                         "settled": int(bool(st["settled"])), "response_periods": int(st["response_periods"]),
                         "periods": int(st["periods"])})
            print(case, direction, f"{r:.6f}", f"{rows[-1]['phi_amp']:.5f}", f"{rows[-1]['u_amp']:.5f}",
                  rows[-1]["settled"], rows[-1]["periods"], flush=True)
    try:
        git = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        git = ""
    meta = {"case": case, "preset": c["preset"], "resonance": c["resonance"], "model": "centered", "eps": 0.05,
            "c1_hat": 0.5, "c2_hat": 0.5, "f_hat": c["f_hat"], "vary": "Omega1", "omega1": w1,
            "grid": {"ratio_from": c["lo"], "ratio_to": c["hi"], "points": c["points"], "directions": ["up", "down"]},
            "settling": dict(OPTIONS, kick_phi=KICK[0], kick_u=KICK[1], carried_state=True),
            "command": f"python scripts/make_oracle.py {case}",
            "equivalent_cli": (f"pendabsorb sweep --preset {c['preset']} --model centered --set eps=0.05 "
                               f"--set c1_hat=0.5 --set c2_hat=0.5 --set f_hat={c['f_hat']} --vary Omega1 "
                               f"--from {c['lo'] * w1!r} --to {c['hi'] * w1!r} --points {c['points']} "
                               "(without the per-point kick)"),
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), "git": git,
            "seconds": round(time.time() - t0, 1), "columns": list(rows[0])}
    return {"rows": rows, "meta": meta}


def write_oracle(path: Path, out: dict) -> None:
    """``out["rows"]`` as CSV at ``path`` (floats in full, ``repr``) and ``out["meta"]`` beside it as .json."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out["rows"][0]))
        w.writeheader()
        for r in out["rows"]:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    path.with_suffix(".json").write_text(json.dumps(out["meta"], indent=2) + "\n")
    print("wrote", path, file=sys.stderr)


def main(argv):
    for case in argv or list(CASES):
        write_oracle(ROOT / "tests" / "data" / f"oracle_{case}.csv", build(case))


if __name__ == "__main__":
    main(sys.argv[1:])
