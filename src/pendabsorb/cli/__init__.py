"""The ``pendabsorb`` command line.

Subcommands ``simulate``, ``info`` and ``presets`` live here; other modules add theirs through
a ``register(subparsers)`` function listed in :data:`EXTENSIONS`.  Every handler raises
:class:`~pendabsorb.errors.ParameterError` for bad input, which :func:`main` turns into one line
on stderr and exit code 2 (argparse's own usage errors exit 2 as well).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from collections.abc import Sequence

from ..errors import ParameterError
from ..model.parameters import (
    MODELS,
    PHYSICAL_NAMES,
    SCALED_NAMES,
    Parameters,
    apply_overrides,
    export_dict,
    load_parameters,
    tidy,
)

EXTENSIONS = ("pendabsorb.cli.mst", "pendabsorb.cli.orbits", "pendabsorb.cli.serve")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one clean line and exit 2, like ParameterError
        self.exit(2, f"pendabsorb: error: {message}\n")


def add_parameter_options(sp: argparse.ArgumentParser, model_default: str = "centered") -> None:
    """The options every subcommand that needs a parameter set shares."""
    sp.add_argument("--preset", help="start from a named preset (see `pendabsorb presets`)")
    sp.add_argument("--params", metavar="FILE.json", help="start from a parameter file written by `info --json`")
    sp.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                    help="override a physical or scaled value, e.g. --set eps=0.05 --set f_hat=2")
    sp.add_argument("--model", choices=MODELS, default=None,
                    help=f"equation set (default {model_default}, or the one stored in --params)")


def parse_set(items: Sequence[str]) -> dict:
    """``["k1=20", "eps=0.05"]`` -> ``{"k1": 20.0, "eps": 0.05}`` with clear errors."""
    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ParameterError("--set", item, "KEY=VALUE with KEY one of " + ", ".join(PHYSICAL_NAMES + SCALED_NAMES))
        key, _, raw = item.partition("=")
        key = key.strip()
        if not key:
            raise ParameterError("--set", item, "KEY=VALUE with a parameter name before '='")
        if key not in PHYSICAL_NAMES and key not in SCALED_NAMES:
            raise ParameterError(key, raw, "a known parameter name: " + ", ".join(PHYSICAL_NAMES + SCALED_NAMES))
        if key in out:
            raise ParameterError(key, raw, "given once (it was set twice)")
        try:
            out[key] = float(raw)
        except ValueError:
            raise ParameterError(key, raw, "a finite real number") from None
    return out


def resolve_parameters(args) -> tuple[Parameters, str]:
    """Parameters and model from ``--params``, ``--preset``, ``--set`` and ``--model``."""
    model = args.model
    if args.params and args.preset:
        raise ParameterError("--preset", args.preset, "either --preset or --params, not both")
    if args.params:
        base, stored_model = load_parameters(args.params)
        model = model or stored_model or "centered"
    elif args.preset:
        model = model or "centered"
        base = Parameters.preset(args.preset, model)
    else:
        model = model or "centered"
        base = Parameters()
    return apply_overrides(base, parse_set(args.set)), model


def _positive_int(name: str, value: int, lo: int, hi: int) -> int:
    if not (lo <= value <= hi):
        raise ParameterError(name, value, f"an integer in [{lo}, {hi}]")
    return value


OUT_KINDS = (".csv", ".json")


def check_out(path: str, kinds: tuple[str, ...] = OUT_KINDS, stdout: bool = True, name: str = "--out") -> None:
    """Refuse an output path before any work: wrong suffix, a directory, or a place no file can be written.

    The file is opened for appending (so nothing in it is lost) and removed again if this created it.

    Raises
    ------
    ParameterError
        Naming ``--out``, what is allowed and why the path cannot be written.
    """
    want = " or ".join(kinds) + (", or - for CSV on stdout" if stdout else "")
    if path == "-" and stdout:
        return
    if not isinstance(path, str) or not path.endswith(kinds):
        raise ParameterError(name, path, f"a path ending in {want}")
    if os.path.isdir(path):
        raise ParameterError(name, path, f"a file path ending in {want}, not a directory")
    existed = os.path.exists(path)
    try:
        with open(path, "a", encoding="utf-8"):
            pass
    except (OSError, ValueError) as exc:  # ValueError: an embedded NUL byte
        raise ParameterError(name, path, "a file that can be written", getattr(exc, "strerror", None) or str(exc)) \
            from None
    if not existed:
        try:
            os.unlink(path)
        except OSError:
            pass


def _open_out(path: str, mode: str = "w"):
    try:
        return open(path, mode, encoding="utf-8", newline="")
    except (OSError, ValueError) as exc:
        raise ParameterError("--out", path, "a file that can be written", getattr(exc, "strerror", None) or str(exc)) \
            from None


def write_table(path: str, columns: dict, meta: dict | None = None) -> None:
    """Write ``columns`` (name -> 1-D array) as CSV (``.csv`` or ``-``) or JSON (``.json``).

    Columns keep full precision (``%.17g``); the metadata of a JSON file is :func:`tidy`-ed.

    Raises
    ------
    ParameterError
        For a path of another kind or one that cannot be written (naming ``--out``).
    """
    import numpy as np

    names = list(columns)
    if path == "-" or path.endswith(".csv"):
        data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
        fh = sys.stdout if path == "-" else _open_out(path)
        try:
            fh.write(",".join(names) + "\n")
            np.savetxt(fh, data, delimiter=",", fmt="%.17g")
        finally:
            if fh is not sys.stdout:
                fh.close()
    elif path.endswith(".json"):
        doc = tidy(dict(meta or {}))
        doc["columns"] = {n: np.asarray(columns[n], dtype=float).tolist() for n in names}
        with _open_out(path) as fh:
            json.dump(doc, fh)
    else:
        raise ParameterError("--out", path, "a path ending in .csv or .json, or - for CSV on stdout")


def _cmd_simulate(args) -> int:
    from .. import simulate

    check_out(args.out)
    params, model = resolve_parameters(args)
    _positive_int("--points", args.points, 2, 10_000_000)
    if not (args.t_end > 0):
        raise ParameterError("--t-end", args.t_end, "t_end > 0 s")
    traj = simulate(params, model=model, t_end=args.t_end, points=args.points, rtol=args.rtol, atol=args.atol)
    columns = traj.columns()
    meta = {"trajectory": traj.summary()}
    solution = getattr(args, "solution", "numerical")
    if solution in ("mst", "both"):
        from ..perturbation import solve as mst_solve
        from .mst import _ordering

        mst = mst_solve(params, model=model, resonance=args.resonance, t=traj.t, order=args.order,
                        ordering=_ordering(args.ordering))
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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pendabsorb", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version="pendabsorb 0.1.0")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sp = sub.add_parser("simulate", help="integrate the full equations (and the MST solution)")
    add_parameter_options(sp)
    sp.add_argument("--t-end", type=float, default=100.0, help="end time (s)")
    sp.add_argument("--points", type=int, default=2001, help="uniform output samples")
    sp.add_argument("--rtol", type=float, default=1e-9)
    sp.add_argument("--atol", type=float, default=1e-11)
    sp.add_argument("--solution", choices=("numerical", "mst", "both"), default="numerical")
    sp.add_argument("--resonance", default="none", help="resonance set of the MST solution")
    from .mst import _order_options

    _order_options(sp)  # --order N, --ordering NAME=EXP (the same flags as resonance and modulation)
    sp.add_argument("--out", default="-", help="output .csv, .json or - (CSV on stdout)")
    sp.set_defaults(func=_cmd_simulate)

    sp = sub.add_parser("info", help="reduced parameters, static sag, linear frequencies")
    add_parameter_options(sp)
    sp.add_argument("--json", action="store_true", help="machine-readable output (loadable by --params)")
    sp.set_defaults(func=_cmd_info)

    sp = sub.add_parser("presets", help="list presets")
    sp.set_defaults(func=_cmd_presets)

    for modname in EXTENSIONS:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name != modname:
                raise
            continue
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as exc:
        print(f"pendabsorb: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:  # Ctrl-C: what was written stays written (sweeps stream their rows)
        print("pendabsorb: interrupted", file=sys.stderr)
        return 130
