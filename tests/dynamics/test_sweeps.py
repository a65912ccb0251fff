"""Sweeps against periodic orbits and Floquet stability; Poincare sections; spectra."""

import math

import numpy as np
import pytest

from pendabsorb import Parameters
from pendabsorb.dynamics.orbits import follow_orbits, periodic_orbit
from pendabsorb.dynamics.sweeps import SweepOptions, poincare, settle, spectrum, sweep, trajectory_spectrum
from pendabsorb.errors import ParameterError
from pendabsorb.model.presets import preset


@pytest.fixture(scope="module")
def hysteresis():
    """A hardening primary resonance with a wide fold window, computed both ways."""
    p = preset("primary", "centered", eps=0.1).with_values(f_hat=3.0)
    w1 = p.Omega1
    br = follow_orbits(p, model="centered", vary="Omega1", start=0.995 * w1, stop=1.02 * w1, points=80)
    vals = w1 * np.array([0.998, 1.000, 1.002, 1.004, 1.0055, 1.007, 1.009, 1.012])
    sw = sweep(p, model="centered", vary="Omega1", values=vals, options=SweepOptions(settle_tol=1e-5))
    return p, br, sw


def _orbit_amps_at(br, lam):
    """Amplitudes and stability of every branch point-pair bracketing ``lam`` (interpolated)."""
    out = []
    for i in range(len(br) - 1):
        l0, l1 = br.lam[i], br.lam[i + 1]
        if min(l0, l1) <= lam <= max(l0, l1) and l0 != l1:
            w = (lam - l0) / (l1 - l0)
            amp = br.phi_amp[i] + w * (br.phi_amp[i + 1] - br.phi_amp[i])
            out.append((amp, bool(br.stable[i] and br.stable[i + 1]), bool(br.stable[i] or br.stable[i + 1])))
    return out


def test_sweeps_settle_only_on_floquet_stable_orbits(hysteresis):
    p, br, sw = hysteresis
    assert sw.status == "done" and sw.up.settled.all() and sw.down.settled.all()
    for part in (sw.up, sw.down):
        for lam, A, x in zip(part.values, part.phi_amp, part.states):
            # the settled state is a periodic orbit (shooting from it converges to it) and
            # its Floquet multipliers call it stable
            orb = periodic_orbit(p.with_values(Omega1=float(lam)), model="centered", x0=x)
            assert orb.success and orb.stable, (lam, A, orb.multipliers)
            assert orb.stats["phi_amp"] == pytest.approx(A, rel=1e-4)
            # settled to within ~10 settle_tol of the orbit (phi and dphi scaled as phi_amp, w phi_amp)
            assert np.max(np.abs(orb.x0 - x)[:2] / (A * np.array([1.0, lam]))) < 1e-4
            cands = _orbit_amps_at(br, lam)
            assert cands, lam
            for amp, _st, any_st in cands:
                if not any_st:  # never where the branch's unstable orbit is
                    assert abs(amp - A) > 0.05 * A


def test_hysteresis_in_the_fold_window(hysteresis):
    p, br, sw = hysteresis
    f1, f2 = sorted(br.lam[br.indices("fold")])
    up = dict(zip(np.round(sw.up.values, 12), sw.up.phi_amp))
    down = dict(zip(np.round(sw.down.values, 12), sw.down.phi_amp))
    inside = [v for v in up if f1 < v < f2]
    outside = [v for v in up if not f1 - 1e-3 < v < f2 + 1e-3]
    assert inside and outside
    # hardening: the up sweep rides the upper branch (until, with finite steps, it jumps a
    # little before the fold), the down sweep the lower one
    assert sum(up[v] > 2 * down[v] for v in inside) >= 2
    assert all(up[v] >= down[v] * (1 - 1e-4) for v in inside)
    for v in outside:
        assert up[v] == pytest.approx(down[v], rel=1e-4)


def test_scipy_engine_same_point():
    # the baseline engine runs the same algorithm: same settled amplitudes
    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=3.0, c2_hat=3.0)
    opts = SweepOptions(settle_tol=1e-4, chunk_periods=10)
    a = settle(p, model="centered", options=opts)
    b = settle(p, model="centered", options=SweepOptions(settle_tol=1e-4, chunk_periods=10, engine="scipy"))
    assert a["settled"] and b["settled"]
    assert a["phi_amp"] == pytest.approx(b["phi_amp"], rel=1e-6)
    assert a["periods"] == b["periods"]


def test_period_two_response_recognised():
    p = preset("saturation", "centered", eps=0.1).with_values(a=1e-4, phi0=0.01)
    r = settle(p, model="centered")
    assert r["settled"] and r["response_periods"] == 2 and r["phi_amp"] > 1e-3


def test_poincare_of_linear_response_is_a_point_and_matches_closed_form():
    p = preset("primary", "linear", eps=0.1).with_values(c1_hat=5.0, phi0=0.0)
    sec = poincare(p, model="linear", periods=5, skip_periods=400)
    assert sec.status == "success" and len(sec.t) == 5
    T = 2 * math.pi / p.Omega1
    np.testing.assert_allclose(np.diff(sec.t), T, rtol=1e-12)
    r = p.reduced
    I0 = r.inertia0["linear"]
    k = p.g * (1 / r.ellc + r.beta * r.u_s["linear"])
    Q = r.f / (k - I0 * p.Omega1**2 + 1j * r.c1 * p.Omega1)
    np.testing.assert_allclose(sec.phi, Q.real, atol=1e-7 * abs(Q))  # transient left: ~exp(-c t)
    with pytest.raises(ParameterError):
        poincare(p, model="linear", phase=1.0)


def test_poincare_quasi_periodic_forcing_fills_a_curve():
    p = Parameters(F=0.05, Omega1=2.5, Omega=2.5 * math.sqrt(2), b=0.003, C1=0.3, C2=0.3, phi0=0.0)
    sec = poincare(p, model="centered", periods=50, skip_periods=200)
    assert not sec.periodic_forcing and "quasi-periodic" in sec.message
    assert np.std(sec.phi) > 1e-4  # a closed curve, not a fixed point


@pytest.mark.parametrize("window", ["hann", "hamming", "blackman", "rect"])
def test_spectrum_recovers_amplitude_and_frequency(window):
    dt, n = 0.01, 4096
    t = np.arange(n) * dt
    k = 137  # on a bin: exact for every window
    w = 2 * math.pi * k / (n * dt)
    sp = spectrum(0.3 + 0.7 * np.cos(w * t + 0.4) + 0.05 * np.sin(3 * w * t), dt, window=window)
    wp, ap = sp.peak()
    assert wp == pytest.approx(w, rel=1e-12)
    assert ap == pytest.approx(0.7, rel=1e-10)
    assert sp.amplitude[3 * k] == pytest.approx(0.05, rel=1e-8)
    assert sp.amplitude[0] == pytest.approx(0.3, rel=1e-12)
    with pytest.raises(ParameterError):
        spectrum([1.0, 2.0], dt)


def test_trajectory_spectrum_peak_at_forcing():
    from pendabsorb.integrate import simulate

    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=5.0)
    tr = simulate(p, model="centered", t_end=400.0, points=8001)
    sp = trajectory_spectrum(tr, t_from=200.0)
    j = 1 + np.argmax(sp["phi"][1:])
    assert abs(sp["omega"][j] - p.Omega1) <= sp["omega"][1] - sp["omega"][0]


def test_sweep_validation():
    p = preset("primary", "centered", eps=0.1)
    with pytest.raises(ParameterError):
        sweep(p, vary="k1", values=[1, 2])
    with pytest.raises(ParameterError):
        sweep(p, vary="Omega1", values=[np.nan])
    with pytest.raises(ParameterError):
        sweep(p, vary="Omega1", values=[1.0, 2.0], direction="sideways")
    with pytest.raises(ParameterError):
        SweepOptions(engine="fortran")
    with pytest.raises(ParameterError):
        settle(Parameters(), model="centered")  # nothing forces it: no stroboscopic map


def test_cli_poincare_spectrum_and_1d_sweep(tmp_path, capsys):
    from pendabsorb.cli import main

    out = tmp_path / "sec.csv"
    assert main(["poincare", "--preset", "primary", "--periods", "4", "--skip", "2", "--out", str(out)]) == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert open(out).readline().strip() == "k,t,phi,dphi,u,du" and data.shape == (4, 6)
    p = preset("primary", "centered")
    np.testing.assert_allclose(np.diff(data[:, 1]), 2 * math.pi / p.Omega1, rtol=1e-12)
    out = tmp_path / "sp.csv"
    assert main(["spectrum", "--preset", "primary", "--t-end", "100", "--points", "2048", "--out", str(out)]) == 0
    assert open(out).readline().strip() == "omega,freq,phi,u"
    out = tmp_path / "sw.csv"
    assert main(["sweep", "--preset", "primary", "--set", "c1_hat=20", "--set", "c2_hat=20", "--x", "Omega1",
                 "--x-from", "2.4", "--x-to", "2.6", "--x-points", "3", "--no-progress", "--settle-tol", "1e-4",
                 "--out", str(out)]) == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == 6 and set(data[:, 0]) == {0.0, 1.0}
    # bad input: one line on stderr, exit 2
    assert main(["poincare", "--preset", "primary", "--phase", "1.5"]) == 2
    assert "phase" in capsys.readouterr().err
    assert main(["sweep", "--preset", "primary", "--x", "Omega1", "--x-from", "2", "--x-to", "2",
                 "--x-points", "3"]) == 2


def test_resonance_rows_sweep_method():
    from pendabsorb.dynamics.orbits import resonance_rows

    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=20.0, c2_hat=20.0)
    rows = resonance_rows(p, model="centered", vary="Omega1", start=0.98 * p.Omega1, stop=1.02 * p.Omega1, points=3,
                          method="sweep")
    assert len(rows) == 6 and [r["branch"] for r in rows] == [0, 0, 0, 1, 1, 1]
    assert set(rows[0]) == {"Omega1", "branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label", "multipliers"}
    assert all(r["stable"] for r in rows)  # settled
    # heavily damped: no hysteresis, up and down agree
    up = {round(r["Omega1"], 12): r["phi_amp"] for r in rows if r["branch"] == 0}
    down = {round(r["Omega1"], 12): r["phi_amp"] for r in rows if r["branch"] == 1}
    for k in up:
        assert up[k] == pytest.approx(down[k], rel=1e-3)


def test_sweep_progress_and_stop():
    p = preset("primary", "centered", eps=0.1).with_values(c1_hat=20.0, c2_hat=20.0)
    calls = []

    def on_point(value, record):
        calls.append((record["done"], record["total"]))
        return record["done"] < 3

    r = sweep(p, model="centered", vary="Omega1", values=p.Omega1 * np.linspace(0.98, 1.02, 4), on_point=on_point,
              options=SweepOptions(settle_tol=1e-4))
    assert r.status == "stopped" and r.n_points == 3 and calls[-1] == (3, 8)
    assert len(r.up) == 3 and r.down is None


# ---- the CLI sweep: caps, rows streamed as they come, Ctrl-C keeps them -----------------------------
def test_cli_sweep_is_capped_like_the_server_unless_told_otherwise(tmp_path, capsys, monkeypatch):
    from pendabsorb.cli import main

    base = ["sweep", "--preset", "primary", "--x", "Omega1", "--x-from", "2.4", "--x-to", "2.6", "--no-progress"]
    assert main(base + ["--x-points", "100000"]) == 2
    err = capsys.readouterr().err
    assert "--x-points" in err and "PENDABSORB_MAX_SWEEP_POINTS" in err and "--no-caps" in err
    assert main(base + ["--x-points", "30", "--y", "F", "--y-from", "0.001", "--y-to", "0.002", "--y-points", "30",
                        "--out", str(tmp_path / "m.csv")]) == 2
    assert "--y-points" in capsys.readouterr().err
    monkeypatch.setenv("PENDABSORB_MAX_SWEEP_POINTS", "2")
    out = tmp_path / "sw.csv"
    args = base + ["--set", "c1_hat=20", "--set", "c2_hat=20", "--settle-tol", "1e-4", "--x-points", "3",
                   "--direction", "up", "--out", str(out)]
    assert main(args) == 2 and "at most 2" in capsys.readouterr().err
    assert main(args + ["--no-caps"]) == 0
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape == (3, 13)


@pytest.mark.parametrize("extra, flag", [
    (["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler"), (["--workers", "0"], "--workers"),
    (["--workers", "4"], "--workers"), (["--chunk", "0"], "--chunk"),
])
def test_cli_1d_sweep_refuses_the_2d_options(extra, flag, capsys):
    from pendabsorb.cli import main

    assert main(["sweep", "--x", "Omega1", "--x-from", "2", "--x-to", "3", "--x-points", "2", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"pendabsorb: error: {flag}") and "--y" in err and len(err.splitlines()) == 1


def test_cli_sweep_streams_rows_and_keeps_them_on_ctrl_c(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "sw.csv"
    proc = subprocess.Popen([sys.executable, "-m", "pendabsorb.cli", "sweep", "--preset", "primary", "--x", "Omega1",
                             "--x-from", "2.3", "--x-to", "2.8", "--x-points", "400", "--max-periods", "300",
                             "--no-progress", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end and proc.poll() is None:
            if out.exists() and len(out.read_text().splitlines()) >= 4:  # header + 3 points, as they come
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()[1]
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (130, 2), err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "interrupted" in err, err
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:2] == ["direction", "Omega1"]
    rows = [line.split(",") for line in lines[1:]]
    assert len(rows) >= 3 and all(len(r) == 13 for r in rows)  # complete rows only
    data = np.array(rows, dtype=float)
    assert np.all(np.diff(data[:, 1]) > 0) and set(data[:, 0]) == {0.0}  # the up sweep, in order
    assert out.read_text().endswith("\n")
