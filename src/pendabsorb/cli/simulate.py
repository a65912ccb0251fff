"""``pendabsorb simulate``, ``info`` and ``presets``: one run of the full equations, a parameter set, the presets."""

from __future__ import annotations

import json
import sys

from ..errors import ParameterError
from ..model.parameters import Parameters, export_dict, tidy
from .common import (
    add_parameter_options,
    check_out,
    order_options,
    parse_ordering,
    positive_int,
    resolve_parameters,
    write_table,
)


def _cmd_simulate(args) -> int:
    from .. import simulate

    check_out(args.out)
    params, model = resolve_parameters(args)
    positive_int("--points", args.points, 2, 10_000_000)
    if not (args.t_end > 0):
        raise ParameterError("--t-end", args.t_end, "t_end > 0 s")
    traj = simulate(params, model=model, t_end=args.t_end, points=args.points, rtol=args.rtol, atol=args.atol)
    columns = traj.columns()
    meta = {"trajectory": traj.summary()}
    solution = getattr(args, "solution", "numerical")
    if solution in ("mst", "both"):
        from ..perturbation import solve as mst_solve

        mst = mst_solve(params, model=model, resonance=args.resonance, t=traj.t, order=args.order,
                        ordering=parse_ordering(args.ordering))
        mst_cols = mst.columns()
        if solution == "mst":
            columns = {"t": columns["t"], **mst_cols}
        else:
            columns.update(mst_cols)
        meta["mst"] = mst.summary()
    write_table(args.out, columns, meta)
    if not traj.success:
        print(f"pendabsorb: warning: {traj.message}", file=sys.stderr)
    if args.out != "-":
        print(f"wrote {len(traj.t)} samples ({traj.status}) to {args.out}", file=sys.stderr)
    return 0


def info_dict(params: Parameters, model: str) -> dict:
    doc = export_dict(params, model)
    r = params.reduced
    doc["derived"] = {
        "u_s": r.u_s[model],
        "omega1_linear": r.omega1_lin[model],
        "omega2_linear": r.omega2_lin[model],
        "omega1_eq5": r.omega1_eq5,
        "omega2_eq5": r.omega2,
    }
    return doc


def _cmd_info(args) -> int:
    params, model = resolve_parameters(args)
    doc = info_dict(params, model)
    if args.json:
        json.dump(tidy(doc), sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    from ..model.parameters import DESCRIPTIONS, MODEL_NOTES, UNITS

    print(f"model: {model} -- {MODEL_NOTES[model]}")
    print("physical parameters:")
    for k, v in doc["parameters"].items():
        print(f"  {k:8s} = {v:<14.8g} {UNITS[k]:8s} {DESCRIPTIONS[k]}")
    print(f"scaled (eps = {params.eps:g}):")
    for k, v in doc["scaled"].items():
        if k != "eps":
            print(f"  {k:8s} = {v:.8g}")
    print("reduced (Eq. 5):")
    for k, v in doc["reduced"].items():
        if not isinstance(v, dict):
            print(f"  {k:10s} = {v:.8g}")
    d = doc["derived"]
    print(f"static sag u_s = {d['u_s']:.8g} m")
    print(f"linear frequencies ({model}): omega1 = {d['omega1_linear']:.8g}, omega2 = {d['omega2_linear']:.8g} rad/s")
    print(f"Eq. (5):                omega1 = {d['omega1_eq5']:.8g}, omega2 = {d['omega2_eq5']:.8g} rad/s")
    return 0


def _cmd_presets(args) -> int:
    from ..model.presets import PRESETS

    for p in PRESETS.values():
        print(f"{p.name:14s} [{p.resonance}] {p.description}")
    return 0


def register(sub) -> None:
    """Add ``simulate``, ``info`` and ``presets`` to the ``pendabsorb`` parser."""
    sp = sub.add_parser("simulate", help="integrate the full equations (and the MST solution)")
    add_parameter_options(sp)
    sp.add_argument("--t-end", type=float, default=100.0, help="end time (s)")
    sp.add_argument("--points", type=int, default=2001, help="uniform output samples")
    sp.add_argument("--rtol", type=float, default=1e-9)
    sp.add_argument("--atol", type=float, default=1e-11)
    sp.add_argument("--solution", choices=("numerical", "mst", "both"), default="numerical")
    sp.add_argument("--resonance", default="none", help="resonance set of the MST solution")
    order_options(sp)  # --order N, --ordering NAME=EXP (the same flags as resonance and modulation)
    sp.add_argument("--out", default="-", help="output .csv, .json or - (CSV on stdout)")
    sp.set_defaults(func=_cmd_simulate)

    sp = sub.add_parser("info", help="reduced parameters, static sag, linear frequencies")
    add_parameter_options(sp)
    sp.add_argument("--json", action="store_true", help="machine-readable output (loadable by --params)")
    sp.set_defaults(func=_cmd_info)

    sp = sub.add_parser("presets", help="list presets")
    sp.set_defaults(func=_cmd_presets)
