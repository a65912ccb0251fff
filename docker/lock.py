"""Write requirements.lock: exact pins of pendabsorb's runtime dependency closure.

The closure is walked from the ``[project] dependencies`` of pyproject.toml through the
metadata of the installed distributions (extras such as ``dask[distributed]`` followed,
environment markers evaluated for this interpreter), so the image installs exactly the
versions the test suite ran against.  Run it after upgrading anything::

    python docker/lock.py > requirements.lock
"""

from __future__ import annotations

import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def closure(roots: list[str]) -> dict[str, str]:
    env = default_environment()
    pins: dict[str, str] = {}
    todo = [(Requirement(r), frozenset(Requirement(r).extras)) for r in roots]
    seen: set[tuple[str, frozenset]] = set()
    while todo:
        req, extras = todo.pop()
        name = canonicalize_name(req.name)
        if (name, extras) in seen:
            continue
        seen.add((name, extras))
        dist = metadata.distribution(req.name)
        if not req.specifier.contains(dist.version, prereleases=True):
            raise SystemExit(f"installed {req.name} {dist.version} does not satisfy {req}")
        pins[name] = dist.version
        for raw in dist.requires or []:
            sub = Requirement(raw)
            ok = sub.marker is None or any(sub.marker.evaluate(dict(env, extra=e)) for e in (extras or {""}))
            if sub.marker is not None and "extra" in str(sub.marker) and not extras:
                ok = False
            if ok:
                todo.append((sub, frozenset(sub.extras)))
    return pins


def main() -> int:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = closure(project["dependencies"])
    print("# Exact runtime pins for the Docker image (python 3.11, linux). Regenerate with:")
    print("#   python docker/lock.py > requirements.lock")
    for name in sorted(pins):
        print(f"{name}=={pins[name]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
