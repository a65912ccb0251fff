"""One-way imports: the scientific core never imports the UI stack (or dask)."""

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
    assert out[1] == "pendabsorb.integrate True", out
