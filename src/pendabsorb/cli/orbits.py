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

from ..errors import ParameterError
from .common import add_parameter_options, check_out, open_out, positive_int, resolve_parameters, write_table


def _grid(name: str, lo: float, hi: float, n: int) -> np.ndarray:
    positive_int(f"--{name}-points", n, 1, 1_000_000)
    if n > 1 and lo == hi:
        raise ParameterError(f"--{name}-to", hi, f"a value other than --{name}-from = {lo:g} for a grid of {n}")
    return np.linspace(lo, hi, n)


def _sweep_options(args):
    from ..dynamics.sweeps import SweepOptions

    return SweepOptions(settle_tol=args.settle_tol, max_periods=args.max_periods, min_periods=min(
        args.max_periods, SweepOptions.min_periods), rtol=args.rtol, atol=args.atol)


SWEEP_COLUMNS = ("phi_amp", "u_amp", "phi_rms", "u_rms", "phi_mean", "u_mean", "a1", "a2", "settled",
                 "response_periods", "periods")
CONNECT_TIMEOUT_S = 5.0  # how long a --scheduler may take to answer before the sweep is refused


def _check_sweep_size(args, n_values: int, what: str) -> None:
    """The server's per-request caps (``PENDABSORB_MAX_SWEEP_POINTS``, see limits.py), unless ``--no-caps``."""
    if args.no_caps:
        return
    from ..service.limits import Limits

    cap = Limits.from_env().max_sweep_points
    if n_values > cap:
        raise ParameterError(what, n_values, f"at most {cap:,} parameter values per sweep (the server's cap, "
                             "PENDABSORB_MAX_SWEEP_POINTS)", "pass --no-caps to lift it on this machine")


def _cmd_sweep(args) -> int:
    params, model = resolve_parameters(args)
    opts = _sweep_options(args)
    xv = _grid("x", args.x_from, args.x_to, args.x_points)
    if args.y is None:
        for flag, given in (("--scheduler", args.scheduler), ("--workers", args.workers), ("--chunk", args.chunk)):
            if given is not None:
                raise ParameterError(flag, given, "only with --y (a 2-D map on Dask)",
                                     "a 1-D sweep continues each point from the previous one, in this process")
        check_out(args.out)  # before the work, not after
        _check_sweep_size(args, len(xv), "--x-points")
        return _sweep_1d(args, params, model, opts, xv)
    from ..service.distributed import run_map

    check_out(args.out, kinds=(".csv",), stdout=False)
    workers = 2 if args.workers is None else positive_int("--workers", args.workers, 1, 1024)
    chunk = 10 if args.chunk is None else positive_int("--chunk", args.chunk, 1, 100_000)
    yv = _grid("y", args.y_from, args.y_to, args.y_points)
    _check_sweep_size(args, len(xv) * len(yv), "--x-points x --y-points")
    try:
        res = run_map(params, model=model, x=args.x, x_values=xv, y=args.y, y_values=yv, out=args.out, options=opts,
                      scheduler=args.scheduler, n_workers=workers, chunk=chunk, progress=not args.no_progress,
                      connect_timeout_s=CONNECT_TIMEOUT_S)
    except KeyboardInterrupt:
        print(f"\npendabsorb: interrupted; the points done are in {args.out} (rerun the same command to resume)",
              file=sys.stderr)
        return 130
    print(f"pendabsorb: {res.message}; parameters in {res.sidecar}", file=sys.stderr)
    return 0 if res.success else 1


def _sweep_1d(args, params, model, opts, xv) -> int:
    """Up/down sweep written as it goes: CSV rows are flushed point by point, so Ctrl-C (or a kill)
    keeps every finished point; JSON (one document) is written at the end or on Ctrl-C."""
    from ..dynamics.sweeps import sweep

    names = ["direction", args.x, *SWEEP_COLUMNS]
    rows: list = []
    fh = None
    if args.out == "-":
        fh = sys.stdout
    elif args.out.endswith(".csv"):
        fh = open_out(args.out)
    if fh is not None:
        fh.write(",".join(names) + "\n")
        fh.flush()

    def on_point(value, record):  # the one callback of dynamics (pendabsorb.dynamics.callback)
        vals = [0.0 if record["direction"] == "up" else 1.0, value, *(float(record[k]) for k in SWEEP_COLUMNS)]
        rows.append(vals)
        if fh is not None:
            fh.write(",".join(f"{v:.17g}" for v in vals) + "\n")
            fh.flush()
        if not args.no_progress:
            _bar(record["done"], record["total"])

    meta = {"sweep": {"vary": args.x, "model": model, "parameters": params.as_dict()}}
    interrupted = False
    try:
        res = sweep(params, model=model, vary=args.x, values=xv, direction=args.direction, options=opts,
                    on_point=on_point)
        meta["sweep"]["message"] = res.message
    except KeyboardInterrupt:
        interrupted = True
        meta["sweep"]["message"] = f"interrupted after {len(rows)} points"
    finally:
        if fh is not None and fh is not sys.stdout:
            fh.close()
    if args.out.endswith(".json"):
        import numpy as np

        data = np.array(rows, dtype=float).reshape(-1, len(names))
        write_table(args.out, {n: data[:, k] for k, n in enumerate(names)}, meta)
    if interrupted:
        print(f"\npendabsorb: interrupted: {len(rows)} complete points written to {args.out}", file=sys.stderr)
        return 130
    print(f"pendabsorb: {res.message}", file=sys.stderr)
    return 0


def _bar(done, total):
    sys.stderr.write(f"\r{done}/{total} points")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _cmd_poincare(args) -> int:
    from ..dynamics.sweeps import poincare

    check_out(args.out)
    params, model = resolve_parameters(args)
    sec = poincare(params, model=model, periods=args.periods, skip_periods=args.skip, phase=args.phase,
                   frequency=args.frequency, rtol=args.rtol, atol=args.atol)
    write_table(args.out, sec.columns(), {"poincare": {"period": sec.period, "message": sec.message,
                                                        "model": model, "parameters": params.as_dict()}})
    print(f"pendabsorb: {sec.message}", file=sys.stderr)
    return 0 if sec.status == "success" else 1


def _cmd_spectrum(args) -> int:
    from ..dynamics.sweeps import trajectory_spectrum
    from ..integrate import simulate

    check_out(args.out)
    params, model = resolve_parameters(args)
    positive_int("--points", args.points, 4, 10_000_000)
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
    from ..dynamics.choices import VARY, WINDOWS  # constants only: the parser imports no numerical code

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
                    help="2-D: use a running dask scheduler instead of a LocalCluster")
    sp.add_argument("--workers", type=int, default=None, help="2-D: LocalCluster worker processes (default 2)")
    sp.add_argument("--chunk", type=int, default=None,
                    help="2-D: grid points per dask task (default 10; small balances uneven settling)")
    sp.add_argument("--no-caps", action="store_true",
                    help="lift the server's cap on parameter values per sweep (PENDABSORB_MAX_SWEEP_POINTS, "
                         "default 400) for a run on your own machine")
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
