"""Run benchmarks on this tree and on an earlier commit, alternating, in the same session.

Run: ``python bench/side_by_side.py --base REV [--only latency,coldstart,load,integrate,mst]
[--rounds 1]``.  The earlier commit is checked out (``git worktree``) into a temporary directory
and each benchmark is run from each tree in turn (base, then this tree, for every round), with
``PYTHONPATH`` pointing at that tree's ``src`` so both use this venv's packages and only
pendabsorb differs; each tree runs its own copy of the benchmark script (module paths differ
between commits).  Both trees' numba caches are warmed first (``docker/warm.py``), so neither pays
compilation.  The load average is printed before each run.  Timings are printed, never asserted:
read the two figures of a pair together (docs/benchmarks.md says which lines matter).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BENCHES = {
    "latency": ["bench/latency.py", "--changes", "24"],
    "coldstart": ["bench/coldstart.py", "--rounds", "3"],
    "load": ["bench/load.py", "--sessions", "1", "20", "--num-procs", "2", "--duration", "30"],
    "integrate": ["bench/integrate.py", "--repeats", "10"],
    "mst": ["bench/mst.py"],
}


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def _env(tree: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), PYTHONHASHSEED="0")
    env["PATH"] = f"{Path(sys.executable).parent}:{env.get('PATH', '')}"
    return env


def _run(tree: Path, args: list[str], label: str, timeout: float) -> str:
    print(f"\n=== {label}: {' '.join(args)}  (tree {tree}, load average {_loadavg()}, "
          f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())})", flush=True)
    try:
        r = subprocess.run([sys.executable, *args], cwd=tree, env=_env(tree), capture_output=True, text=True,
                           timeout=timeout)
        out = r.stdout + (f"\n[exit {r.returncode}]\n{r.stderr[-2000:]}" if r.returncode else "")
    except subprocess.TimeoutExpired:
        out = f"[timed out after {timeout:.0f} s]"
    print(out, flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the earlier commit (any git revision)")
    ap.add_argument("--only", default=",".join(BENCHES), help=f"comma-separated, from {', '.join(BENCHES)}")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per benchmark run")
    args = ap.parse_args(argv)
    names = [n for n in args.only.split(",") if n]
    unknown = sorted(set(names) - set(BENCHES))
    if unknown:
        print(f"side_by_side: --only: unknown {unknown}; choose from {sorted(BENCHES)}", file=sys.stderr)
        return 2
    rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, capture_output=True, text=True)
    if rev.returncode:
        print(f"side_by_side: --base: {args.base!r} is not a revision of this repository", file=sys.stderr)
        return 2
    base = Path(tempfile.mkdtemp(prefix=f"pendabsorb-base-{rev.stdout.strip()}-"))
    subprocess.run(["git", "worktree", "add", "--detach", str(base), args.base], cwd=ROOT, check=True,
                   capture_output=True)
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip()
        trees = [(f"base {rev.stdout.strip()}", base), (f"this tree (HEAD {head} + changes)", ROOT)]
        for label, tree in trees:  # compile once per tree, outside any timing
            _run(tree, ["docker/warm.py"], f"warm {label}", args.timeout)
        for r in range(args.rounds):
            for name in names:
                for label, tree in trees:
                    _run(tree, BENCHES[name], f"{name} round {r + 1}, {label}", args.timeout)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
