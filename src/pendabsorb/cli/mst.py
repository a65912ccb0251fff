"""``pendabsorb resonance``, ``modulation`` and ``convergence`` (a command group of :mod:`pendabsorb.cli`).

``resonance --method mst`` continues the steady states of the modulation equations;
``--method orbits|sweep`` asks :func:`pendabsorb.dynamics.orbits.resonance_rows` for the full equations'
answer in the same columns (``PARAM,branch,phi_amp,u_amp,a1,a2,stable,label``) plus
``multipliers`` (Floquet multipliers ``re+imj;...``).
"""

from __future__ import annotations

import json
import sys

from ..errors import ParameterError
from .common import add_parameter_options, order_options, parse_ordering, positive_int, resolve_parameters, write_table

LABEL_CODES = {"": 0, "fold": 1, "BP": 2, "PD": 3, "NS": 4}
"""Numeric codes of the point labels in JSON output (fixed, so files from different runs compare)."""
MST_MODELS = ("printed", "centered", "exact")
"""The equation sets the multiple-scales engine derives (``perturbation.cases.MST_MODELS``; spelled out
here so that building the parser does not import the engine)."""


def _rows_to_columns(rows, vary):
    cols = {vary: [], "branch": [], "phi_amp": [], "u_amp": [], "a1": [], "a2": [], "stable": [], "label": []}
    if rows and "valid" in rows[0]:
        cols["valid"] = []
    labels = []
    for r in rows:
        for k in cols:
            if k == "label":
                lab = r.get("label") or ""
                labels.append(lab)
                cols[k].append(LABEL_CODES.setdefault(lab, len(LABEL_CODES)))
            elif k in ("stable", "valid"):
                cols[k].append(1.0 if r.get(k) else 0.0)
            else:
                v = r.get(k)
                cols[k].append(float("nan") if v is None else float(v))
    return cols, labels


def _write_rows(path, rows, vary, meta):
    """CSV keeps the label as text; JSON carries the rows plus the metadata (equations, status)."""
    names = [vary, "branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label"]
    if rows and "multipliers" in rows[0]:  # full-equation methods add the Floquet multipliers
        names.append("multipliers")
    if rows and "valid" in rows[0]:  # the MST adds: inside the expansion's range (1) or not (0)
        names.append("valid")
    if path.endswith(".json"):
        if "multipliers" in names:
            meta = dict(meta, multipliers=[str(r.get("multipliers", "")) for r in rows])
        cols, labels = _rows_to_columns(rows, vary)
        meta = dict(meta)
        meta["labels"] = labels
        meta["label_codes"] = dict(LABEL_CODES)
        write_table(path, cols, meta)
        return
    if path != "-" and not path.endswith(".csv"):
        write_table(path, {}, meta)  # raises the standard --out error
    fh = sys.stdout if path == "-" else open(path, "w", encoding="utf-8", newline="")
    try:
        fh.write(",".join(names) + "\n")
        for r in rows:
            vals = []
            for k in names:
                v = r.get(k)
                if k in ("label", "multipliers"):
                    vals.append(str(v or ""))
                elif k in ("stable", "valid"):
                    vals.append("1" if v else "0")
                elif k == "branch":
                    vals.append(str(int(v)))
                else:
                    vals.append("nan" if v is None else repr(float(v)))
            fh.write(",".join(vals) + "\n")
    finally:
        if fh is not sys.stdout:
            fh.close()


def _cmd_resonance(args) -> int:
    params, model = resolve_parameters(args)
    positive_int("--points", args.points, 10, 100_000)
    if args.vary is None:
        raise ParameterError("--vary", None, "a parameter: Omega1, Omega, F, a, b, eps or a detuning sigma1..3")
    if args.start is None or args.stop is None:
        raise ParameterError("--from/--to", (args.start, args.stop), "both given, finite and different")
    meta = {"vary": args.vary, "from": args.start, "to": args.stop, "points": args.points, "model": model,
            "method": args.method}
    summary = ""
    if args.method == "mst":
        from .. import perturbation as P

        depth = args.depth if args.depth is not None else (3 if args.diagram else 2)
        positive_int("--depth", depth, 0, 5)
        make = P.bifurcation_diagram if args.diagram else P.resonance_curve
        ordering = parse_ordering(args.ordering)
        curve = make(params, model=model, resonance=args.resonance, vary=args.vary, start=args.start, stop=args.stop,
                     points=args.points, depth=depth, ordering=ordering, order=args.order)
        rows = curve.rows()
        meta["mst"] = curve.summary()
        meta["order"], meta["ordering"] = args.order, ordering or {}
        meta["equations"] = P.modulation_equations(model, args.resonance, ordering, args.order).as_dict()["latex"]
        status, message = curve.status, curve.message
        for line in curve.validity:
            if "beyond the expansion's range" in line:  # one line: where the curve leaves the expansion's range
                print(f"pendabsorb: warning: {line}", file=sys.stderr)
        summary = f": {len(curve.branches)} branch(es), {len(curve.branch_points)} branch point(s) (label BP)"
    else:
        from ..dynamics.orbits import resonance_orbits, resonance_rows

        if args.method == "orbits":
            # every branch (switched at branch points); a curve that stops short says where and why
            oc = resonance_orbits(params, model=model, vary=args.vary, start=args.start, stop=args.stop,
                                  points=args.points)
            rows = oc.rows()
            meta["orbits"] = {"status": oc.status, "message": oc.message, "parents": oc.parents,
                              "branch_points": oc.branch_points}
            status, message = oc.status, oc.message
        else:
            rows = resonance_rows(params, model=model, vary=args.vary, start=args.start, stop=args.stop,
                                  points=args.points, method=args.method)
            status, message = "ok", f"{len(rows)} rows"
    _write_rows(args.out, rows, args.vary, meta)
    if status != "ok":
        print(f"pendabsorb: warning: {message}", file=sys.stderr)
    if args.out != "-":
        print(f"wrote {len(rows)} rows to {args.out}{summary}", file=sys.stderr)
    return 0


def _cmd_modulation(args) -> int:
    from .. import perturbation as P

    model = args.model or "centered"
    eq = P.modulation_equations(model, args.resonance, parse_ordering(args.ordering), args.order)
    if args.json:
        json.dump(eq.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif args.latex:
        print(eq.latex())
    else:
        print(eq.text())
    return 0


def _cmd_convergence(args) -> int:
    from .. import perturbation as P
    params, model = resolve_parameters(args)
    positive_int("--points", args.points, 2, 1_000_000)
    try:
        orders = tuple(int(o) for o in str(args.orders).split(",") if o.strip())
    except ValueError:
        raise ParameterError("--orders", args.orders, "comma-joined orders among 3, 4, 5, e.g. 3,4,5") from None
    table = P.convergence(params, model, args.resonance, orders, ordering=parse_ordering(args.ordering),
                          t_end=args.t_end, points=args.points, steady=not args.no_steady)
    if args.json:
        json.dump(table.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(table.text())
    return 0


def register(sub) -> None:
    sp = sub.add_parser("resonance", help="resonance curves: MST steady states (or full-equation orbits/sweeps)")
    add_parameter_options(sp)
    sp.add_argument("--resonance", default="primary", help="resonance set of the MST, e.g. primary,internal-2to1")
    sp.add_argument("--vary", default=None, help="Omega1, Omega, F, a, b, eps, sigma1, sigma2 or sigma3")
    sp.add_argument("--from", dest="start", type=float, default=None, help="first value of the varied parameter")
    sp.add_argument("--to", dest="stop", type=float, default=None, help="last value of the varied parameter")
    sp.add_argument("--points", type=int, default=400, help="about this many points per branch")
    sp.add_argument("--method", choices=("mst", "orbits", "sweep"), default="mst")
    sp.add_argument("--depth", type=int, default=None,
                    help="mst: levels of branch switching at branch points (0: label them only; default 2, "
                         "3 with --diagram)")
    sp.add_argument("--diagram", action="store_true",
                    help="mst: the automatic bifurcation diagram (deeper switching, denser search for isolas)")
    order_options(sp)
    sp.add_argument("--out", default="-", help="output .csv, .json (with the equations in LaTeX) or - (CSV)")
    sp.set_defaults(func=_cmd_resonance)

    sp = sub.add_parser("modulation", help="print the modulation equations and Routh-Hurwitz conditions")
    sp.add_argument("--resonance", default="primary", help="resonance set, e.g. primary,internal-1to1")
    sp.add_argument("--model", choices=MST_MODELS, default=None,
                    help="equation set of the multiple-scales solution (default centered)")
    sp.add_argument("--latex", action="store_true", help="LaTeX instead of plain text")
    sp.add_argument("--json", action="store_true", help="LaTeX blocks and text as JSON")
    order_options(sp)
    sp.set_defaults(func=_cmd_modulation)

    sp = sub.add_parser("convergence", help="MST error against the full equations at orders 3, 4, 5 (table)")
    add_parameter_options(sp)
    sp.add_argument("--resonance", default="primary", help="resonance set of the MST, e.g. primary,internal-2to1")
    sp.add_argument("--orders", default="3,4,5", help="comma-joined orders of the expansion (3, 4, 5)")
    sp.add_argument("--ordering", action="append", default=None, metavar="NAME=EXP",
                    help="eps exponent of a small parameter, e.g. c2=1 (see resonance --help)")
    sp.add_argument("--t-end", dest="t_end", type=float, default=None,
                    help="time window (s; default ten periods of omega1)")
    sp.add_argument("--points", type=int, default=1501, help="samples of the time window")
    sp.add_argument("--no-steady", action="store_true", help="skip the steady-amplitude column (no settling)")
    sp.add_argument("--json", action="store_true", help="the table as JSON")
    sp.set_defaults(func=_cmd_convergence)
