"""Hostile input over the API and the CLI: every bad value gets a clear message, never a crash.

The threat model is a student on a shared server (docs/class-server.md, "Security note"): anything they can type --
URL values, widget values, ``--params`` files, CLI flags -- must end in either a valid result
or a :class:`~pendabsorb.errors.ParameterError` naming what was wrong (exit code 2 and one line
on stderr for the CLI), never a traceback, a hang or NaN output.  Hypothesis generates the
inputs; the properties are "ParameterError or a finite, valid result".
"""

import io
import json
import math
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pendabsorb import cli
from pendabsorb.errors import ParameterError
from pendabsorb.model.parameters import PHYSICAL_NAMES, SCALED_NAMES, Parameters, apply_overrides, load_parameters
from pendabsorb.service.limits import BudgetExceeded, Deadline, Limits
from pendabsorb.serving import options_from_env

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# values a student (or a script) can put anywhere a number is expected
hostile_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-320, 5e-324, 1e308, -1e308, 1e6, 1e6 + 1, -1e6 - 1]),
    st.integers(min_value=-(10**400), max_value=10**400),
)
hostile_value = st.one_of(hostile_number, st.booleans(), st.none(), st.text(max_size=12),
                          st.lists(st.floats(), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(),
                                                                              max_size=2))
hostile_text = st.one_of(
    st.text(max_size=30),
    st.sampled_from(["nan", "NaN", "inf", "-inf", "Infinity", "1e400", "-1e400", "0x10", "1_000", " 5 ", "",
                     "1e-400", "10" * 40, "\x00", "5;rm -rf /", "<script>alert(1)</script>", "1,5", "½"]),
)


def _finite(p: Parameters) -> bool:
    return all(math.isfinite(v) for v in p.as_dict().values())


def _param_error_names_something(exc: ParameterError) -> None:
    assert isinstance(exc, ValueError)
    # the name is what the user typed (possibly an empty key), followed by the allowed range
    shown = exc.name if exc.name.isprintable() else repr(exc.name)
    assert isinstance(exc.name, str) and str(exc).startswith(shown) and "is not allowed:" in str(exc)
    assert "\n" not in str(exc).split("is not allowed:")[0]
    assert str(exc).split("is not allowed:", 1)[1].strip()


# ---- API: parameters -------------------------------------------------------------------------
@FAST
@given(st.dictionaries(st.sampled_from(PHYSICAL_NAMES), hostile_value, max_size=6))
def test_parameters_are_valid_or_refused_by_name(kw):
    try:
        p = Parameters(**kw)
    except ParameterError as exc:
        _param_error_names_something(exc)
        assert exc.name in PHYSICAL_NAMES
    else:
        assert _finite(p)
        r = p.reduced
        assert all(math.isfinite(v) for v in (r.beta, r.ellc, r.W1, r.omega1_eq5, r.omega2))


@FAST
@given(st.dictionaries(st.one_of(st.sampled_from(PHYSICAL_NAMES + SCALED_NAMES), st.text(max_size=8)),
                       hostile_value, max_size=5))
def test_overrides_with_unknown_keys_and_bad_values(kw):
    try:
        p = apply_overrides(Parameters(), kw)
    except ParameterError as exc:
        _param_error_names_something(exc)
    else:
        assert _finite(p)


json_leaf = st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True, allow_infinity=True),
                      st.integers(min_value=-(10**400), max_value=10**400), st.text(max_size=8))
json_value = st.recursive(json_leaf, lambda c: st.one_of(st.lists(c, max_size=3),
                                                         st.dictionaries(st.text(max_size=6), c, max_size=3)),
                          max_leaves=8)
param_doc = st.one_of(
    st.dictionaries(st.sampled_from(PHYSICAL_NAMES), json_value, max_size=5),
    st.builds(lambda b, m: {"format": "pendabsorb-parameters", "parameters": b, "model": m},
              st.one_of(json_value, st.dictionaries(st.sampled_from(PHYSICAL_NAMES), json_leaf, max_size=5)),
              st.one_of(json_leaf, st.sampled_from(["exact", "centered", "printed", "linear"]))),
    json_value,
)
nasty_text = st.one_of(
    st.text(max_size=60),
    st.sampled_from(["", "{", "}", "{}", "[]", "null", '{"k1": }', '{"k1": NaN}', '{"k1": Infinity}',
                     '{"k1": -Infinity}', '{"k1": 1' + "0" * 400 + "}", '{"k1": 1e400}', "[" * 50_000,
                     '{"a":' * 50_000, '{"k1": 20, "k1": "x"}', "\ufeff{}", '{"parameters": 5}',
                     '{"format": "pendabsorb-parameters"}', '{"model": "warp"}', '{"eps": 0.1}\x00',
                     # text that is taken as a file name: NUL bytes, devices, directories, lone surrogates,
                     # names too long for the OS, an integer beyond Python's 4300-digit limit
                     "\x00", "a\x00b.json", "/dev/zero", "/dev/null", "/dev/urandom", "/proc/self/mem", "/", ".",
                     "\udcff", "\ud800.json", "x" * 5000, "/" + "a/" * 3000, '{"k1": ' + "1" * 5000 + "}",
                     '{"parameters": {"k1": ' + "9" * 4301 + "}}"]),
    # deliberately, not by luck: names with NUL and other control characters (a bare ValueError before)
    st.builds(lambda a, c, b: a + c + b, st.text(max_size=6), st.sampled_from(["\x00", "\n", "\x7f", "\udcff"]),
              st.text(max_size=6)),
)


@FAST
@given(st.one_of(param_doc.map(lambda d: json.dumps(d, allow_nan=True)), nasty_text))
def test_params_text_is_loaded_or_refused_by_name(text):
    try:
        p, model = load_parameters(text if text.lstrip().startswith("{") else "{}" if not text else text)
    except ParameterError as exc:
        _param_error_names_something(exc)
    else:
        assert _finite(p)
        assert model is None or model in ("printed", "centered", "exact", "linear")


FILE_NAME_TEXT = ["\x00", "a\x00b.json", "/dev/zero", "/dev/null", "/dev/urandom", "/proc/self/mem", "/", ".",
                  "\udcff", "\ud800.json", "x" * 5000, "/" + "a/" * 3000, '{"k1": ' + "1" * 5000 + "}",
                  '{"parameters": {"k1": ' + "9" * 4301 + "}}"]


@pytest.mark.parametrize("text", FILE_NAME_TEXT, ids=lambda t: repr(t[:12]))
def test_params_text_that_names_no_parameter_file_is_refused_by_name(text):
    """Every case, every run (hypothesis above may or may not draw them)."""
    with pytest.raises(ParameterError) as info:
        load_parameters(text)
    assert info.value.name == "--params" and len(str(info.value)) < 600


@FAST
@given(param_doc)
def test_params_mapping_is_loaded_or_refused(doc):
    try:
        p, _ = load_parameters(doc) if isinstance(doc, dict) else load_parameters(json.dumps(doc))
    except ParameterError as exc:
        _param_error_names_something(exc)
    else:
        assert _finite(p)


# ---- API: per-request limits and server options ------------------------------------------------
LIMIT_VARS = ("PENDABSORB_MAX_T_END", "PENDABSORB_MAX_POINTS", "PENDABSORB_MAX_SWEEP_POINTS",
              "PENDABSORB_MAX_CONTINUATION_POINTS", "PENDABSORB_COMPUTE_BUDGET_S")


@FAST
@given(st.dictionaries(st.sampled_from(LIMIT_VARS), hostile_text, max_size=3))
def test_limits_from_hostile_environment(env):
    try:
        lim = Limits.from_env(env)
    except ParameterError as exc:
        assert exc.name in env  # the message names the variable the operator must fix
    else:
        assert all(math.isfinite(v) and v > 0 for v in lim.as_dict().values())


@FAST
@given(st.dictionaries(st.sampled_from(["t_end", "points", "sweep_points", "continuation_points"]), hostile_value,
                       min_size=1, max_size=4))
def test_limit_checks_refuse_by_name_and_clip_to_the_cap(req):
    lim = Limits(max_t_end=100.0, max_points=1000, max_sweep_points=10, max_continuation_points=50)
    try:
        lim.check(**req)
    except ParameterError as exc:
        assert exc.name in req
        over = [k for k in req if "of this server" in str(exc)]
        if over:
            assert "PENDABSORB_MAX_" in str(exc)  # the user learns the cap, the operator its knob
    try:
        values, notes = lim.clip(**req)
    except ParameterError as exc:
        assert exc.name in req
    else:
        caps = {"t_end": 100.0, "points": 1000, "sweep_points": 10, "continuation_points": 50}
        for k, v in values.items():
            assert v is None or 0 < v <= caps[k]
        assert len(notes) == sum(1 for k, v in req.items() if v is not None and float(v) > caps[k])


def test_deadline_cancels_with_a_message():
    now = [0.0]
    d = Deadline(2.0, clock=lambda: now[0])
    d.check()
    now[0] = 2.5
    with pytest.raises(BudgetExceeded) as ei:
        d.check("the sweep")
    assert isinstance(ei.value, ParameterError) and "the sweep was cancelled after 2.5 s" in str(ei.value)
    assert "PENDABSORB_COMPUTE_BUDGET_S" in str(ei.value)


SERVE_VARS = ("PENDABSORB_ADDRESS", "PENDABSORB_PORT", "PENDABSORB_ALLOW_WEBSOCKET_ORIGIN", "PENDABSORB_NUM_PROCS",
              "PENDABSORB_MAX_SESSIONS", "PENDABSORB_UNUSED_SESSION_LIFETIME", "PENDABSORB_DASK_SCHEDULER",
              "PENDABSORB_USE_XHEADERS", "PENDABSORB_SESSION_TOKEN_EXPIRATION")


@FAST
@given(st.dictionaries(st.sampled_from(SERVE_VARS), hostile_text, max_size=3))
def test_serve_options_from_hostile_environment(env):
    try:
        o = options_from_env(env)
    except ParameterError as exc:
        assert exc.name in env
    else:
        assert 0 <= o.port <= 65535 and 1 <= o.num_procs <= 32 and o.max_sessions >= 1


# ---- API: the integrator and the dashboard's service ------------------------------------------
@FAST
@given(t_end=hostile_value, points=hostile_value)
def test_simulate_refuses_bad_spans_by_name(t_end, points):
    from pendabsorb import simulate

    # keep the legal corner cheap: a valid request may not ask for a long run in this test
    if isinstance(t_end, (int, float)) and not isinstance(t_end, bool) and 0 < t_end and t_end > 50:
        t_end = -abs(t_end)
    if isinstance(points, int) and not isinstance(points, bool) and points > 5000:
        points = -points
    try:
        tr = simulate(Parameters(), t_end=t_end, points=points)
    except ParameterError as exc:
        _param_error_names_something(exc)
    else:
        assert np.all(np.isfinite(tr.phi)) and np.all(np.isfinite(tr.u))


def test_a_diverging_simulation_is_reported_not_plotted_as_nan():
    from pendabsorb import simulate

    # a strongly forced, undamped pendulum on a soft spring: the state runs away
    p = Parameters(F=2e4, Omega1=3.0, k1=0.5, k2=-0.001, m=0.1, phi0=3.0, dphi0=1e3)
    tr = simulate(p, model="printed", t_end=50.0, points=501)
    assert not tr.success and tr.status != "ok" and tr.message
    assert np.all(np.isfinite(tr.phi)) and np.all(np.isfinite(tr.u))


@FAST
@given(t_end=hostile_value, points=hostile_value, model=st.one_of(st.text(max_size=8), hostile_value))
def test_service_requests_refuse_bad_values_by_name(t_end, points, model):
    svc = pytest.importorskip("pendabsorb.service")
    try:
        svc.RunRequest(Parameters(), model=model, t_end=t_end, points=points)
    except ParameterError as exc:
        _param_error_names_something(exc)


# ---- CLI -----------------------------------------------------------------------------------------
def _main(argv):
    """Run the CLI in-process: (exit code, stdout, stderr); any exception but SystemExit fails."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def _check_cli(rc, err):
    assert rc in (0, 2), (rc, err)
    assert "Traceback" not in err
    if rc == 2:
        lines = err.strip().split("\n")
        assert lines and lines[-1].startswith("pendabsorb: error:")
        # argparse prints usage above its one-line error; ours is the single line
        assert len([ln for ln in lines if not ln.startswith("usage:") and not ln.startswith(" ")]) == 1, err


@FAST
@given(st.one_of(param_doc.map(lambda d: json.dumps(d, allow_nan=True)), nasty_text))
def test_cli_params_file_never_tracebacks(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("p") / "p.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass") if False else path.write_bytes(
        text.encode("utf-8", "surrogatepass"))
    rc, out, err = _main(["info", "--json", "--params", str(path)])
    _check_cli(rc, err)
    if rc == 0:
        doc = json.loads(out)
        assert all(math.isfinite(v) for v in doc["parameters"].values())


flag_value = st.one_of(hostile_text, hostile_number.map(repr))


@FAST
@given(st.lists(st.tuples(st.sampled_from(["--set", "--preset", "--model", "--t-end", "--points", "--rtol",
                                           "--atol", "--solution", "--resonance", "--bogus", "--params"]),
                          flag_value), max_size=3),
       st.sampled_from(["simulate", "info"]))
def test_cli_hostile_flags_exit_0_or_2_with_one_line(tmp_path_factory, flags, command):
    argv = [command]
    for flag, value in flags:
        if flag == "--set" and "=" not in value:
            value = f"{np.random.default_rng(len(value)).choice(PHYSICAL_NAMES + SCALED_NAMES)}={value}"
        argv += [flag, value]
    if command == "simulate":
        # bound the legal corner: at most a short run, written to a temp file
        argv = [a for a in argv]
        argv += ["--t-end", "0.5", "--points", "11"] if "--t-end" not in argv else []
        argv += ["--out", str(tmp_path_factory.mktemp("o") / "o.csv")]
    rc, out, err = _main(argv)
    if command == "simulate" and rc == 0 and "--t-end" in argv:
        pass
    _check_cli(rc, err)


@pytest.mark.parametrize("text", ['{"k1": 1' + "0" * 400 + "}", "[" * 100_000, '{"k1": NaN}', '{"zz": 1}',
                                  '{"k1": "20"}', "not json", '{"model": "warp"}', "\xff\xfe".encode("latin-1")
                                  .decode("latin-1")])
def test_cli_process_bad_params_file_exit_2_one_line(tmp_path, text):
    path = tmp_path / "p.json"
    path.write_bytes(text.encode("latin-1") if "\xff" in text else text.encode())
    r = subprocess.run([sys.executable, "-m", "pendabsorb.cli", "info", "--params", str(path)],
                       capture_output=True, text=True, timeout=120, env=dict(os.environ, PYTHONFAULTHANDLER="0"))
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("pendabsorb: error:")


def test_cli_missing_and_directory_params_file(tmp_path):
    for path in (tmp_path / "nope.json", tmp_path):
        rc, _, err = _main(["info", "--params", str(path)])
        assert rc == 2 and "--params" in err
        _check_cli(rc, err)


def test_cli_huge_points_and_span_are_refused(tmp_path):
    for argv in (["--points", str(10**12)], ["--t-end", "1e300"], ["--t-end", "nan"], ["--t-end", "-inf"],
                 ["--points", "1e3"], ["--rtol", "nan"], ["--atol", "-1"]):
        rc, _, err = _main(["simulate", *argv, "--out", str(tmp_path / "x.csv")])
        assert rc == 2, (argv, err)
        _check_cli(rc, err)


def test_fixture_paths_exist():
    assert Path(__file__).parents[1].joinpath("fixtures").is_dir()


# ---- browser: hostile URL parameters against the served dashboard ------------------------------
HOSTILE_QUERY = ("?eps=nan&points=1e12&t_end=-5&k1=abc&M=1e400&phi0=inf&preset=zzz&locked=maybe&vary=__class__"
                 "&model=%3Cimg%20src%3Dx%20onerror%3Dalert(1)%3E&resonance=%22%3E%3Cscript%3Ealert(2)%3C/script%3E"
                 "&entry=../../etc/passwd&C1=-1&Omega=1e308&u0=" + "9" * 500)


@pytest.mark.ui
@pytest.mark.slow
def test_browser_hostile_url_parameters_never_break_the_page():
    """Open the dashboard with a URL full of hostile values: the page must render its plots, run no
    injected script, raise no page error, and stay usable (a slider still updates the plots)."""
    pw = pytest.importorskip("playwright.sync_api")
    app = Path(__file__).resolve().parents[2] / "app" / "app.py"
    if not app.exists():
        pytest.skip("the dashboard (app/app.py) is not there")
    from fixtures import serving

    args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    # Panel renders into shadow roots: collect their text too -- of shown elements only (innerText
    # of a display:none element is still its text, so a hidden error box would seem to stay)
    deep_text = """window.__deepText = () => { const out = []; const walk = (n) => {
        if (n.nodeType === 1 && getComputedStyle(n).display === 'none') return;  // display:contents is shown
        if (n.shadowRoot) for (const c of n.shadowRoot.children) { out.push(c.innerText || ''); walk(c); }
        for (const c of (n.children || [])) walk(c); }; walk(document.body); return out.join('\\n'); };"""
    run_rows = "() => (window.Bokeh && Bokeh.documents.length && Bokeh.documents[0].get_model_by_name('run')) ? " \
               "Bokeh.documents[0].get_model_by_name('run').data.t.length : -1"
    phi_js = "() => Array.from(Bokeh.documents[0].get_model_by_name('run').data.phi)"
    with serving.Server(app=app) as s, pw.sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=args)
        try:
            page = browser.new_page()
            page.add_init_script(deep_text)
            problems = []
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("dialog", lambda d: (problems.append(f"injected script ran: {d.message}"), d.dismiss()))
            page.on("console", lambda m: problems.append(f"console error: {m.text}") if m.type == "error" else None)
            page.goto(s.url + HOSTILE_QUERY, timeout=300_000)
            # the message, not merely the first plot: the run can arrive before the message is drawn
            page.wait_for_function("() => window.__deepText && window.__deepText().includes('Not applied')",
                                   timeout=300_000)
            text = page.evaluate("() => window.__deepText()")
            assert "Not applied" in text and "eps" in text  # a clear message naming the bad value
            if page.evaluate(run_rows) > 0:
                assert all(math.isfinite(x) for x in page.evaluate(phi_js))  # never a NaN plot
            # the page stays usable: typing a valid epsilon is accepted (the message about eps goes;
            # another hostile value may still be reported, by name)
            box = page.locator(".ctl-eps input").first
            box.fill("0.08")
            box.press("Enter")
            page.wait_for_function("() => { const t = window.__deepText(); "
                                   "return !t.includes('eps = nan') && !t.includes(\"eps = 'nan'\"); }",
                                   timeout=120_000)
            if page.evaluate(run_rows) > 0:
                assert all(math.isfinite(x) for x in page.evaluate(phi_js))
            assert not problems, problems
        finally:
            browser.close()
        assert "Traceback" not in s.output(), s.output()[-3000:]
