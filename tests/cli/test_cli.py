"""The command line: output formats, parameter resolution, and clean failures (exit 2, one line)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from pendabsorb import Parameters
from pendabsorb.cli import main


def run_cli(*args, check_rc=None):
    proc = subprocess.run([sys.executable, "-m", "pendabsorb.cli", *args], capture_output=True, text=True, timeout=300)
    if check_rc is not None:
        assert proc.returncode == check_rc, proc.stderr
    return proc


def test_presets_lists_every_preset(capsys):
    from pendabsorb.model.presets import PRESETS

    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    for name in PRESETS:
        assert name in out


def test_info_json_round_trips_into_params(tmp_path, capsys):
    assert main(["info", "--preset", "internal-2to1", "--model", "exact", "--set", "eps=0.05", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    p = Parameters.preset("internal-2to1", "exact").with_values(eps=0.05)
    assert doc["model"] == "exact"
    assert doc["derived"]["u_s"] == pytest.approx(p.u_s("exact"))
    assert doc["derived"]["omega2_linear"] == pytest.approx(2 * doc["derived"]["omega1_linear"])
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    assert main(["info", "--params", str(path), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["parameters"] == doc["parameters"] and again["model"] == "exact"


def test_info_text_shows_both_frequency_sets(capsys):
    assert main(["info", "--model", "printed"]) == 0
    out = capsys.readouterr().out
    assert "static sag u_s" in out and "Eq. (5)" in out and "linear frequencies (printed)" in out


def test_set_accepts_scaled_names(capsys):
    assert main(["info", "--set", "eps=0.2", "--set", "f_hat=2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scaled"]["f_hat"] == pytest.approx(2.0) and doc["parameters"]["eps"] == 0.2


@pytest.mark.parametrize("args,fragment", [
    (["info", "--set", "k1=-3"], "k1"),
    (["info", "--set", "eps=2"], "eps"),
    (["info", "--set", "bogus=1"], "bogus"),
    (["info", "--set", "k1"], "KEY=VALUE"),
    (["info", "--set", "k1=abc"], "k1"),
    (["info", "--set", "F=1", "--set", "f_hat=1"], "f_hat"),
    (["info", "--set", "k1=1", "--set", "k1=2"], "k1"),
    (["info", "--preset", "nope"], "preset"),
    (["info", "--model", "wrong"], "model"),
    (["info", "--params", "/nonexistent/file.json"], "--params"),
    (["info", "--set", "M=nan"], "M"),
    (["info", "--set", "k2=-1e4"], "k2"),
])
def test_bad_input_exits_2_with_one_line(args, fragment, capsys):
    with pytest.raises(SystemExit) as info:
        rc = main(args)
        raise SystemExit(rc)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_bad_input_in_a_real_process_has_no_traceback():
    proc = run_cli("info", "--set", "m=0", check_rc=2)
    assert "Traceback" not in proc.stderr and "m > 0" in proc.stderr


def test_simulate_csv_and_json(tmp_path):
    csv = tmp_path / "out.csv"
    run_cli("simulate", "--preset", "primary", "--t-end", "5", "--points", "51", "--out", str(csv), check_rc=0)
    header = csv.read_text().splitlines()[0]
    assert header == "t,phi,dphi,u,du"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (51, 5) and data[0, 0] == 0 and data[-1, 0] == pytest.approx(5.0)
    assert data[0, 1] == pytest.approx(Parameters.preset("primary").phi0)
    js = tmp_path / "out.json"
    run_cli("simulate", "--preset", "free", "--model", "exact", "--t-end", "2", "--points", "11", "--out", str(js),
            check_rc=0)
    doc = json.loads(js.read_text())
    assert set(doc["columns"]) == {"t", "phi", "dphi", "u", "du"} and len(doc["columns"]["t"]) == 11
    assert doc["trajectory"]["status"] == "success"


def test_simulate_stdout_csv():
    proc = run_cli("simulate", "--t-end", "1", "--points", "3", "--out", "-", check_rc=0)
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "t,phi,dphi,u,du" and len(lines) == 4


@pytest.mark.parametrize("args,fragment", [
    (["--points", "1"], "--points"), (["--t-end", "-1"], "--t-end"), (["--out", "x.txt"], "--out"),
    (["--rtol", "5"], "rtol"),
])
def test_simulate_bad_options(args, fragment, tmp_path):
    proc = run_cli("simulate", "--t-end", "1", *args)
    assert proc.returncode == 2 and fragment in proc.stderr and "Traceback" not in proc.stderr


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from pendabsorb.cli import parse_set  # noqa: E402
from pendabsorb.errors import ParameterError  # noqa: E402
from pendabsorb.model.parameters import PHYSICAL_NAMES, SCALED_NAMES, apply_overrides  # noqa: E402


@given(items=st.lists(st.text(alphabet=st.characters(codec="ascii"), max_size=12), max_size=4))
@settings(max_examples=300, deadline=None)
def test_set_parser_accepts_or_names_the_problem(items):
    """Any --set list either parses into a valid Parameters or raises ParameterError with a name."""
    try:
        p = apply_overrides(Parameters(), parse_set(items))
    except ParameterError as exc:
        assert exc.name and "allowed" in str(exc)
    else:
        hash(p)


@given(key=st.sampled_from(PHYSICAL_NAMES + SCALED_NAMES), value=st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=300, deadline=None)
def test_set_values_are_validated(key, value):
    try:
        p = apply_overrides(Parameters(), parse_set([f"{key}={value!r}"]))
    except ParameterError as exc:
        assert exc.name in (key, "k2", "u0") or exc.name in ("C1", "C2", "F", "a", "b", "phi0", "u0", "dphi0", "du0")
    else:
        import math

        assert all(math.isfinite(v) for v in p.as_dict().values())


@pytest.mark.parametrize("method", ["mst", "orbits"])
def test_resonance_columns_by_method(method, capsys):
    assert main(["resonance", "--preset", "primary", "--resonance", "primary", "--vary", "Omega1", "--from", "2.5",
                 "--to", "2.6", "--points", "10", "--method", method, "--out", "-"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    header = lines[0].split(",")
    assert header[:8] == ["Omega1", "branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label"]
    assert ("multipliers" in header) == (method == "orbits")
    for line in lines[1:]:
        row = line.split(",")
        assert len(row) == len(header) and 2.5 - 1e-9 <= float(row[0]) <= 2.6 + 1e-9 and float(row[2]) > 0
        if method == "orbits":  # four Floquet multipliers; a stable orbit has all |mu| <= 1
            mu = [complex(x) for x in row[8].split(";")]
            assert len(mu) == 4 and (max(abs(m) for m in mu) <= 1 + 1e-6) == (row[6] == "1")


# ---- outputs that cannot be written, files that are not parameter files ---------------------------
BAD_OUTS = ["/nonexistent/dir/x.csv", "/proc/nope/o.csv", "/proc/o.csv", "/", "/tmp", "/dev/null/x.json"]
OUT_COMMANDS = [
    ["simulate", "--t-end", "1", "--points", "3"],
    ["poincare", "--periods", "2"],
    ["spectrum", "--t-end", "10", "--points", "64"],
    ["sweep", "--x", "Omega1", "--x-from", "2", "--x-to", "3", "--x-points", "2", "--no-progress"],
]


@pytest.mark.parametrize("cmd", OUT_COMMANDS, ids=lambda c: c[0])
def test_an_output_that_cannot_be_written_is_one_line_naming_out_before_any_work(cmd, capsys):
    for out in BAD_OUTS:
        rc = main(cmd + ["--out", out])
        err = capsys.readouterr().err.strip()
        assert rc == 2, (out, err)
        assert err.startswith("pendabsorb: error: --out") and len(err.splitlines()) == 1, (out, err)


def test_an_unwritable_output_in_a_real_process_has_no_traceback():
    for out in ("/nonexistent/dir/x.csv", "/proc/nope/o.csv"):
        proc = run_cli("simulate", "--out", out, check_rc=2)
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
        assert "--out" in proc.stderr


def _bad_params_files(tmp_path):
    big_int = tmp_path / "bigint.json"
    big_int.write_text('{"k1": ' + "1" * 5000 + "}")
    huge = tmp_path / "huge.json"
    huge.write_text('{"k1": 20' + " " * (2 << 20) + "}")
    latin = tmp_path / "latin.json"
    latin.write_bytes(b'{"k1": 20, "x\xe9": 1}')
    return [str(big_int), str(huge), str(latin), "/dev/zero", "/dev/null", "/proc/self/mem", str(tmp_path), "/",
            "/nonexistent.json", "x" * 5000, "\udcff.json"]


def test_params_that_are_not_a_parameter_file_are_refused_by_name(tmp_path, capsys):
    files = _bad_params_files(tmp_path)
    for path in files:
        rc = main(["info", "--params", path])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and err.startswith("pendabsorb: error: --params"), (path[:40], err)
        assert len(err.splitlines()) == 1 and len(err) < 600, (path[:40], err[:300])


def test_params_dev_zero_and_a_huge_integer_in_a_real_process(tmp_path):
    big = tmp_path / "big.json"
    big.write_text('{"k1": ' + "9" * 5000 + "}")
    for path in ("/dev/zero", str(big)):
        proc = run_cli("simulate", "--params", path, check_rc=2)
        assert "Traceback" not in proc.stderr and "--params" in proc.stderr


# ---- parameter JSON: float noise rounded, data columns at full precision -------------------------
def _floats(obj):
    if isinstance(obj, float):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _floats(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _floats(v)


def test_parameter_json_has_no_float_noise_but_columns_keep_full_precision(tmp_path, capsys):
    assert main(["info", "--preset", "internal-2to1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["parameters"]["C1"] == 0.015 and doc["parameters"]["k1"] == 26.16
    for v in _floats(doc):
        assert len(repr(v).lstrip("-").replace(".", "").lstrip("0").split("e")[0]) <= 12, v
    out = tmp_path / "run.json"
    assert main(["simulate", "--preset", "internal-2to1", "--t-end", "3", "--points", "7", "--out", str(out)]) == 0
    run = json.loads(out.read_text())
    assert run["trajectory"]["parameters"]["C1"] == 0.015
    from pendabsorb import simulate

    ref = simulate(Parameters.preset("internal-2to1"), t_end=3.0, points=7)
    assert run["columns"]["phi"] == ref.phi.tolist()  # bit for bit
    csv = tmp_path / "run.csv"
    assert main(["simulate", "--preset", "internal-2to1", "--t-end", "3", "--points", "7", "--out", str(csv)]) == 0
    assert np.array_equal(np.loadtxt(csv, delimiter=",", skiprows=1)[:, 1], ref.phi)


def test_simulate_order_reaches_the_engine(tmp_path):
    """``simulate --order 4`` writes the fourth-order solution the Python API gives (its accuracy is
    proved in test_mst_higher_order), not the default third-order one; a bad order exits 2."""
    from pendabsorb import perturbation
    from pendabsorb.model.presets import preset

    out = {}
    for order in (3, 4):
        f = tmp_path / f"o{order}.csv"
        assert main(["simulate", "--preset", "primary", "--solution", "both", "--resonance", "primary",
                     "--order", str(order), "--t-end", "20", "--points", "401", "--out", str(f)]) == 0
        out[order] = np.genfromtxt(f, delimiter=",", names=True)
    p = preset("primary", "centered")
    api = perturbation.solve(p, model="centered", resonance="primary", t=out[4]["t"], order=4)
    np.testing.assert_allclose(out[4]["phi_mst"], np.asarray(api.columns()["phi_mst"]), rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(out[4]["phi_mst"] - out[3]["phi_mst"])) > 1e-9
    r = subprocess.run([sys.executable, "-m", "pendabsorb.cli", "simulate", "--preset", "primary", "--solution",
                        "mst", "--order", "7", "--out", "-"], capture_output=True, text=True)
    assert r.returncode == 2 and "--order" in r.stderr and "Traceback" not in r.stderr
