"""The layers (docs/architecture.md): one-way imports between the package's folders, no import cycle,
and a scientific core that never loads the UI stack (or dask).

core = model, integrate, perturbation, dynamics  ->  service  ->  ui  ->  serving;  cli beside.
``errors`` and ``numba_cache`` (and the package's own ``__init__``) serve every layer.
"""

import ast
import pathlib
import subprocess
import sys

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "pendabsorb"
CORE = ["errors", "numba_cache", "model", "integrate",
        "perturbation", "dynamics"]
FORBIDDEN = ("panel", "bokeh", "param", "dask", "distributed", "tornado")


def _core_files():
    for name in CORE:
        path = SRC / f"{name}.py"
        if path.exists():
            yield path
        elif (SRC / name).is_dir():
            yield from sorted((SRC / name).rglob("*.py"))


def test_core_sources_import_no_ui_module():
    bad = []
    for path in _core_files():
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif isinstance(node, ast.ImportFrom) and node.level > 0 and node.module:
                if node.module.split(".")[0] in ("ui", "service", "serve", "cli", "distributed"):
                    bad.append(f"{path.name}: from .{node.module}")
            bad += [f"{path.name}: import {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert not bad, bad


def test_importing_the_core_loads_no_ui_module():
    mods = [f"pendabsorb.{n}" for n in CORE if (SRC / f"{n}.py").exists() or (SRC / n).is_dir()]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + f"print(sorted(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


def test_perturbation_solution_never_imports_sympy():
    """The dashboard must never wait on sympy: solving from the generated cases does not load it."""
    code = ("import sys\nimport pendabsorb as p\nfrom pendabsorb import perturbation as P\n"
            "P.solve(p.Parameters.preset('primary'), resonance='primary', t_end=5, points=11)\n"
            "P.resonance_curve(p.Parameters.preset('primary'), resonance='primary', vary='Omega1', start=2.4, "
            "stop=2.7, points=20)\n"
            "print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_the_command_line_starts_without_numerical_code():
    """Building the parser (every command's start, ``pendabsorb serve`` too) loads neither numba
    nor the integrator; ``pendabsorb.simulate`` still resolves, on first use."""
    code = ("import sys\nfrom pendabsorb.cli import build_parser\nbuild_parser()\n"
            "print(sorted(m for m in ('numba', 'pendabsorb.integrate', 'pendabsorb.dynamics.orbits', "
            "'pendabsorb.dynamics.sweeps', 'scipy') if m in sys.modules))\n"
            "import pendabsorb\nprint(pendabsorb.simulate.__module__, 'simulate' in dir(pendabsorb))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]", out
    assert out[1].startswith("pendabsorb.integrate") and out[1].endswith(" True"), out


# --- the import graph of the package ------------------------------------------------------------

LAYER = {"model": "core", "integrate": "core", "perturbation": "core", "dynamics": "core",
         "service": "service", "ui": "ui", "serving": "serving", "cli": "cli"}
SHARED = {"errors", "numba_cache", ""}
ALLOWED = {  # layer -> layers it may import (besides itself and the shared modules)
    "core": set(),
    "service": {"core"},
    "ui": {"core", "service"},
    "serving": {"core", "service", "ui"},
    "cli": {"core", "service", "serving"},
}


def _module_name(root: pathlib.Path, path: pathlib.Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(root: pathlib.Path) -> dict[str, set[str]]:
    """Edges ``module -> imported module`` between the package's own modules (names relative to the
    package, ``""`` its ``__init__``), from every import statement, lazy ones in functions included:
    a cycle through a function-level import is still a cycle of the design."""
    files = {_module_name(root, p): p for p in root.rglob("*.py") if "_generated" not in p.parts}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name[len("pendabsorb."):] if a.name != "pendabsorb" else ""
                           for a in node.names if a.name.split(".")[0] == "pendabsorb"]
            elif isinstance(node, ast.ImportFrom):
                if node.level == 0:
                    if not node.module or node.module.split(".")[0] != "pendabsorb":
                        continue
                    base = node.module[len("pendabsorb."):] if node.module != "pendabsorb" else ""
                else:
                    up = pkg.split(".") if pkg else []
                    up = up[: len(up) - (node.level - 1)] if node.level > 1 else up
                    base = ".".join(up + ([node.module] if node.module else []))
                for a in node.names:  # `from pkg import submodule` is an edge to the submodule
                    sub = f"{base}.{a.name}" if base else a.name
                    targets.append(sub if sub in files else base)
            graph[mod].update(t for t in targets if t in files and t != mod)
    return graph


def _layer(mod: str) -> str | None:
    head = mod.split(".")[0]
    return None if head in SHARED or mod == "" else LAYER.get(head, "unknown")


def forbidden_edges(graph) -> list[str]:
    bad = []
    for mod, targets in graph.items():
        src = _layer(mod)
        for t in sorted(targets):
            dst = _layer(t)
            if src is None and dst is not None and mod != "":
                bad.append(f"{mod} -> {t} (a shared module imports a layer)")
            elif src is not None and dst is not None and dst != src and dst not in ALLOWED.get(src, set()):
                bad.append(f"{mod} ({src}) -> {t} ({dst})")
    return bad


def cycles(graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_every_module_is_in_a_layer():
    unknown = [m for m in import_graph(SRC) if _layer(m) == "unknown"]
    assert not unknown, f"modules outside the layers of docs/architecture.md: {unknown}"


def test_no_import_crosses_a_layer_the_wrong_way():
    bad = forbidden_edges(import_graph(SRC))
    assert not bad, "forbidden imports (docs/architecture.md, layers):\n" + "\n".join(bad)


def test_the_package_has_no_import_cycle():
    found = cycles(import_graph(SRC))
    assert not found, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_the_checks_catch_a_forbidden_edge_and_a_cycle(tmp_path):
    """The two checks above are not vacuous: a tree with one forbidden edge (core -> ui), one
    function-level cycle and one `from pkg import submodule` cycle is flagged on each."""
    root = tmp_path / "pendabsorb"
    files = {
        "__init__.py": "",
        "errors.py": "",
        "model/__init__.py": "",
        "model/parameters.py": "from ..errors import X\nfrom . import presets\n",
        "model/presets.py": "def f():\n    from .parameters import P\n",
        "dynamics/__init__.py": "",
        "dynamics/orbits.py": "from ..ui import app\n",
        "ui/__init__.py": "",
        "ui/app.py": "import pendabsorb.service.runs\n",
        "service/__init__.py": "",
        "service/runs.py": "from pendabsorb import ui\n",
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    graph = import_graph(root)
    assert forbidden_edges(graph) == ["dynamics.orbits (core) -> ui.app (ui)", "service.runs (service) -> ui (ui)"]
    assert cycles(graph) == [["model.parameters", "model.presets"]]
