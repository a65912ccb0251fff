"""The ``pendabsorb`` command line.

One module per command group: :mod:`.simulate` (``simulate``, ``info``, ``presets``), :mod:`.mst`
(``resonance``, ``modulation``, ``convergence``), :mod:`.orbits` (``sweep``, ``poincare``,
``spectrum``) and :mod:`.serve` (``serve``), each with a ``register(subparsers)`` function;
:mod:`.common` holds what they share.
Every handler raises :class:`~pendabsorb.errors.ParameterError` for bad input, which :func:`main`
turns into one line on stderr and exit code 2 (argparse's own usage errors exit 2 as well).
Building the parser imports no numerical code: each command imports what it runs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import ParameterError
from . import mst, orbits, serve, simulate
from .common import parse_set

COMMAND_GROUPS = (simulate, mst, orbits, serve)  # in the order ``pendabsorb --help`` lists them


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one clean line and exit 2, like ParameterError
        self.exit(2, f"pendabsorb: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pendabsorb", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version="pendabsorb 0.1.0")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for group in COMMAND_GROUPS:
        group.register(sub)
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


__all__ = ["build_parser", "main", "parse_set"]
