"""What the command line's subcommands share: parameter options, output files and the MST order flags.

Every check raises :class:`~pendabsorb.errors.ParameterError` naming the flag, which
:func:`pendabsorb.cli.main` turns into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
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
    load_parameters,
    tidy,
)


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


def positive_int(name: str, value: int, lo: int, hi: int) -> int:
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


def open_out(path: str, mode: str = "w"):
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
        fh = sys.stdout if path == "-" else open_out(path)
        try:
            fh.write(",".join(names) + "\n")
            np.savetxt(fh, data, delimiter=",", fmt="%.17g")
        finally:
            if fh is not sys.stdout:
                fh.close()
    elif path.endswith(".json"):
        doc = tidy(dict(meta or {}))
        doc["columns"] = {n: np.asarray(columns[n], dtype=float).tolist() for n in names}
        with open_out(path) as fh:
            json.dump(doc, fh)
    else:
        raise ParameterError("--out", path, "a path ending in .csv or .json, or - for CSV on stdout")


def parse_ordering(values):
    """``--ordering c2=1 --ordering f=2`` (or ``c2=1,f=2``) -> ``{"c2": 1, "f": 2}`` (checked by the engine)."""
    out = {}
    for v in values or ():
        for item in str(v).split(","):
            name, sep, val = item.strip().partition("=")
            try:
                if not sep:
                    raise ValueError
                out[name.strip()] = int(val)
            except ValueError:
                raise ParameterError("--ordering", item, "NAME=EXPONENT with NAME in c1, c2, f, a, b and EXPONENT "
                                     "1, 2 or 3, e.g. --ordering c2=1") from None
    return out or None


def order_options(sp) -> None:
    sp.add_argument("--order", type=int, choices=(3, 4, 5), default=3,
                    help="mst: order of the multiple-scales expansion (4, 5: derived once, then cached)")
    sp.add_argument("--ordering", action="append", default=None, metavar="NAME=EXP",
                    help="mst: eps exponent of a small parameter, e.g. c2=1 for c2 = eps c2_hat (c1, c2: 1-3; "
                         "f, a, b: 2-3; default c at eps^2, f, a, b at eps^3); repeat or comma-join")
