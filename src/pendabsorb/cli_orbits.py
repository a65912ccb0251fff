"""CLI commands of the full-equation response tools: ``sweep``, ``poincare``, ``spectrum``.

* ``pendabsorb sweep --x Omega1 --x-from A --x-to B [--y F --y-from C --y-to D] --out map.csv``:
  with ``--y``, a 2-D map of settled responses on dask.distributed (a LocalCluster of
  ``--workers`` processes, or ``--scheduler tcp://HOST:PORT``); results in one CSV with a JSON
  sidecar ``map.csv.json`` (parameters, grid, options), written as points complete, resumed on
  rerun.  Without ``--y``, an up and a down sweep in ``--x`` (continued state, settled points),
  columns ``direction`` (0 up, 1 down) and the sweep statistics.
* ``pendabsorb poincare``: the stroboscopic section, columns ``k,t,phi,dphi,u,du``.
* ``pendabsorb spectrum``: windowed FFT amplitude spectra of phi and u after a transient,
  columns ``omega,freq,phi,u`` (rad/s, Hz, rad, m).
"""

from __future__ import annotations

import sys

import numpy as np

from .cli import _positive_int, add_parameter_options, resolve_parameters, write_table
from .errors import ParameterError


def _grid(name: str, lo: float, hi: float, n: int) -> np.ndarray:
    _positive_int(f"--{name}-points", n, 1, 1_000_000)
    if n > 1 and lo == hi:
        raise ParameterError(f"--{name}-to", hi, f"a value other than --{name}-from = {lo:g} for a grid of {n}")
    return np.linspace(lo, hi, n)


def _sweep_options(args):
    from .sweeps import SweepOptions

    return SweepOptions(settle_tol=args.settle_tol, max_periods=args.max_periods, min_periods=min(
        args.max_periods, SweepOptions.min_periods), rtol=args.rtol, atol=args.atol)


def _cmd_sweep(args) -> int:
    params, model = resolve_parameters(args)
    opts = _sweep_options(args)
    xv = _grid("x", args.x_from, args.x_to, args.x_points)
    if args.y is None:
        from .sweeps import sweep

        if not (args.out == "-" or args.out.endswith((".csv", ".json"))):  # before the work, not after
            raise ParameterError("--out", args.out, "a path ending in .csv or .json, or - for CSV on stdout")
        res = sweep(params, model=model, vary=args.x, values=xv, direction=args.direction, options=opts,
                    progress=None if args.no_progress else _bar)
        parts = [b for b in (res.up, res.down) if b is not None]
        cols: dict = {}
        for b in parts:
            c = b.columns(args.x)
            c = {"direction": np.full(len(b), 0.0 if b.direction == "up" else 1.0), **c}
            for k, v in c.items():
                cols.setdefault(k, []).append(v)
        write_table(args.out, {k: np.concatenate(v) for k, v in cols.items()},
                    {"sweep": {"vary": args.x, "model": model, "message": res.message,
                               "parameters": params.as_dict()}})
        print(f"pendabsorb: {res.message}", file=sys.stderr)
        return 0
    from .distributed import run_map

    if args.out == "-" or not args.out.endswith(".csv"):
        raise ParameterError("--out", args.out, "a path ending in .csv (a JSON sidecar is written beside it)")
    yv = _grid("y", args.y_from, args.y_to, args.y_points)
    res = run_map(params, model=model, x=args.x, x_values=xv, y=args.y, y_values=yv, out=args.out, options=opts,
                  scheduler=args.scheduler, n_workers=args.workers, chunk=args.chunk, progress=not args.no_progress)
    print(f"pendabsorb: {res.message}; parameters in {res.sidecar}", file=sys.stderr)
    return 0 if res.success else 1


def _bar(done, total):
    sys.stderr.write(f"\r{done}/{total} points")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _cmd_poincare(args) -> int:
    from .sweeps import poincare

    params, model = resolve_parameters(args)
    sec = poincare(params, model=model, periods=args.periods, skip_periods=args.skip, phase=args.phase,
                   frequency=args.frequency, rtol=args.rtol, atol=args.atol)
    write_table(args.out, sec.columns(), {"poincare": {"period": sec.period, "message": sec.message,
                                                        "model": model, "parameters": params.as_dict()}})
    print(f"pendabsorb: {sec.message}", file=sys.stderr)
    return 0 if sec.status == "success" else 1


def _cmd_spectrum(args) -> int:
    from .integrate import simulate
    from .sweeps import trajectory_spectrum

    params, model = resolve_parameters(args)
    _positive_int("--points", args.points, 4, 10_000_000)
    if not args.t_end > 0:
        raise ParameterError("--t-end", args.t_end, "t_end > 0 s")
    t_from = args.t_from if args.t_from is not None else 0.5 * args.t_end
    if not 0 <= t_from < args.t_end:
        raise ParameterError("--t-from", t_from, f"0 <= t_from < t_end = {args.t_end:g} s")
    traj = simulate(params, model=model, t_end=args.t_end, points=args.points, rtol=args.rtol, atol=args.atol)
    if not traj.success:
        raise ParameterError("--t-end", args.t_end, "a run that does not diverge", traj.message)
    sp = trajectory_spectrum(traj, t_from=t_from, window=args.window)
    write_table(args.out, {"omega": sp["omega"], "freq": sp["omega"] / (2 * np.pi), "phi": sp["phi"], "u": sp["u"]},
                {"spectrum": {"window": args.window, "t_from": t_from, "model": model,
                              "parameters": params.as_dict()}})
    return 0


def register(sub) -> None:
    """Add ``sweep``, ``poincare`` and ``spectrum`` to the ``pendabsorb`` parser."""
    from .choices import VARY, WINDOWS  # constants only: the parser imports no numerical code

    sp = sub.add_parser("sweep", help="up/down sweep (1-D) or a 2-D map on dask.distributed of settled responses")
    add_parameter_options(sp)
    sp.add_argument("--x", choices=VARY, required=True, help="swept parameter")
    sp.add_argument("--x-from", type=float, required=True)
    sp.add_argument("--x-to", type=float, required=True)
    sp.add_argument("--x-points", type=int, default=41)
    sp.add_argument("--y", choices=VARY, default=None, help="second parameter: makes a 2-D map on dask")
    sp.add_argument("--y-from", type=float, default=0.0)
    sp.add_argument("--y-to", type=float, default=0.0)
    sp.add_argument("--y-points", type=int, default=21)
    sp.add_argument("--direction", choices=("both", "up", "down"), default="both", help="1-D sweeps only")
    sp.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                    help="use a running dask scheduler instead of a LocalCluster")
    sp.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    sp.add_argument("--chunk", type=int, default=10, help="grid points per dask task (small: balances uneven settling)")
    sp.add_argument("--settle-tol", type=float, default=1e-5, help="stroboscopic-map settle tolerance (relative)")
    sp.add_argument("--max-periods", type=int, default=20000, help="cap on forcing periods per point")
    sp.add_argument("--rtol", type=float, default=1e-9)
    sp.add_argument("--atol", type=float, default=1e-11)
    sp.add_argument("--no-progress", action="store_true")
    sp.add_argument("--out", default="-", help="1-D: .csv/.json/-; 2-D: .csv (plus .csv.json sidecar)")
    sp.set_defaults(func=_cmd_sweep)

    sp = sub.add_parser("poincare", help="stroboscopic (Poincare) section at the forcing period, CSV")
    add_parameter_options(sp)
    sp.add_argument("--periods", type=int, default=500, help="section points")
    sp.add_argument("--skip", type=int, default=0, help="periods skipped first (transient)")
    sp.add_argument("--phase", type=float, default=0.0, help="section phase, fraction of the period in [0, 1)")
    sp.add_argument("--frequency", type=float, default=None, help="strobe frequency (rad/s) instead of the forcing's")
    sp.add_argument("--rtol", type=float, default=1e-9)
    sp.add_argument("--atol", type=float, default=1e-11)
    sp.add_argument("--out", default="-", help="output .csv, .json or - (CSV on stdout)")
    sp.set_defaults(func=_cmd_poincare)

    sp = sub.add_parser("spectrum", help="windowed FFT amplitude spectra of phi and u, CSV")
    add_parameter_options(sp)
    sp.add_argument("--t-end", type=float, default=2000.0, help="end time (s)")
    sp.add_argument("--points", type=int, default=2**16, help="uniform samples on [0, t_end]")
    sp.add_argument("--t-from", type=float, default=None, help="start of the analysed window (default t_end/2)")
    sp.add_argument("--window", choices=WINDOWS, default="hann")
    sp.add_argument("--rtol", type=float, default=1e-9)
    sp.add_argument("--atol", type=float, default=1e-11)
    sp.add_argument("--out", default="-", help="output .csv, .json or - (CSV on stdout)")
    sp.set_defaults(func=_cmd_spectrum)
