"""Every branch of an MST resonance curve: branch points, switching, global search, and the
amplitude window / range checks of the curve's points.

Independent references: a root of the B2-block determinant found by Newton at fixed detuning
on the generated equations (no table, no continuation); multistart Newton (``steady_states``);
the full equations' up/down sweeps (tests/data/oracle_*.csv, made by scripts/make_oracle.py, see
the .json beside each); the MST series summed over a long window.
"""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from pendabsorb import Parameters
from pendabsorb.errors import ParameterError
from pendabsorb.perturbation import (
    AMPLITUDE_RANGE,
    bifurcation_diagram,
    resonance_curve,
    steady_states,
)
from pendabsorb.perturbation import numeric as N
from pendabsorb.perturbation.cases import get_case
from pendabsorb.perturbation.solution import evaluate, series_at

DATA = Path(__file__).parents[1] / "data"
RES11 = "primary,internal-1to1"


def absorber_1to1(f_hat=5.0, eps=0.05):
    return Parameters.preset("internal-1to1", "centered").with_values(eps=eps, c1_hat=0.5, c2_hat=0.5, f_hat=f_hat)


@pytest.fixture(scope="module")
def curve11():
    p = absorber_1to1()
    return p, resonance_curve(p, model="centered", resonance=RES11, vary="sigma1", start=-1.5, stop=0.0, points=400)


def states_at(curve, lam):
    """(branch, a1, a2, stable) of every curve state at lam, interpolated on the crossing segments."""
    out = []
    for b in curve.branches:
        v = b.values
        for i in np.flatnonzero((v[:-1] - lam) * (v[1:] - lam) <= 0):
            if v[i + 1] == v[i]:
                continue
            w = (lam - v[i]) / (v[i + 1] - v[i])
            out.append((b.index, (1 - w) * b.a1[i] + w * b.a1[i + 1], (1 - w) * b.a2[i] + w * b.a2[i + 1],
                        bool(b.stable[i] and b.stable[i + 1]), (1 - w) * b.phi_amp[i] + w * b.phi_amp[i + 1],
                        (1 - w) * b.u_amp[i] + w * b.u_amp[i + 1]))
    return out


def b2_block_det(p, sigma, x0):
    """det of the B2 block of the Jacobian at the a2 = 0 fixed point near x0 (Newton at fixed sigma)."""
    case = get_case("centered", RES11)
    w1 = p.omega_linear("centered")[0]
    ev = evaluate(case, p.with_values(Omega1=w1 + p.eps**2 * sigma))
    x, r, J = np.array(x0, float), np.empty(4), np.empty((4, 4))
    x[2:] = 0.0
    for _ in range(50):
        N.mod_rhs(x, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, r)
        N.mod_jac(x, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
        dx = np.linalg.solve(J[:2, :2], -r[:2])  # B2 = 0 is invariant: Newton in B1 only
        x[:2] += dx
        if np.max(np.abs(dx)) < 1e-14:
            break
    N.mod_jac(x, ev.modc, case.MOD_AMP, case.MOD_MONO, ev.lam, J)
    return float(np.linalg.det(J[2:, 2:]))


def test_pitchfork_of_the_1to1_absorber_is_located(curve11):
    """Both pitchforks a2 = 0 -> a2 != 0 on the a2 = 0 branch, at the root of the B2-block determinant."""
    p, c = curve11
    assert len(c.branch_points) == 2, c.branch_points
    for bp in c.branch_points:
        assert bp["a2"] < 1e-12 and bp["a1"] > 1.0
        br, k = bp["on"][0]
        assert c.branches[br].labels[k] == "BP" and c.branches[br].values[k] == pytest.approx(bp["value"], abs=0)
        s = bp["value"]
        root = brentq(lambda q, x=bp["x"]: b2_block_det(p, q, x), s - 1e-3, s + 1e-3, xtol=1e-13)
        print(f"BP at sigma1 = {s:.12f}, root of det J22 at {root:.12f}: gap {abs(s - root):.2e}")
        # (bracket inside the branch: the second BP is 0.005 from a fold)
        # continuation tolerance: the corrector's 1e-11 (scaled); the secant brackets to 1e-10 of the arclength
        assert abs(s - root) < 1e-8 * (c.stop - c.start), (s, root)
    # a fold is not a branch point: the a2 = 0 branch folds twice too
    b0 = c.branches[c.branch_points[0]["branch"]]
    assert b0.labels.count("fold") == 2 and b0.labels.count("BP") == 2


def test_switched_branch_holds_every_fixed_point(curve11):
    """The bifurcating branch joins the two pitchforks; every fixed point that multistart Newton
    finds at sampled detunings lies on some branch of the curve, with the same stability."""
    p, c = curve11
    sw = [b for b in c.branches if b.origin == "switch"]
    assert len(sw) == 1
    b = sw[0]
    assert b.parent == c.branch_points[0]["branch"] and b.status == "done"
    assert b.labels[0] == b.labels[-1] == "BP" and b.a2.max() > 3.0 and b.stable.any()
    assert {bp["value"] for bp in c.branch_points} == {b.values[0], b.values[-1]}
    w1 = p.omega_linear("centered")[0]
    for s in (-1.25, -1.0, -0.75, -0.5, -0.2):
        q = p.with_values(Omega1=w1 + p.eps**2 * s)
        on = states_at(c, s)
        for st in steady_states(q, model="centered", resonance=RES11):
            near = min(on, key=lambda o: abs(o[1] - st.a1) + abs(o[2] - st.a2))
            assert abs(near[1] - st.a1) + abs(near[2] - st.a2) < 2e-3 * (1 + st.a1 + st.a2), (s, st.a1, st.a2)
            assert near[3] == st.stable, (s, st.a1, st.a2)


def test_depth_zero_labels_without_switching_and_search_finds_the_rest():
    p = absorber_1to1()
    kw = dict(model="centered", resonance=RES11, vary="sigma1", start=-1.5, stop=0.0, points=200)
    c0 = resonance_curve(p, depth=0, **kw)
    assert not any(b.origin == "switch" for b in c0.branches)
    # two branch points, each labelled on the a2 = 0 branch and on the absorber-active branch through it
    assert len(c0.branch_points) == 2 and all(len({b for b, _ in bp["on"]}) == 2 for bp in c0.branch_points)
    # not connected to the seeds at the ends: the sampled fixed points give the absorber-active states
    assert any(b.origin in ("seed", "search") and b.parent == -1 and b.a2.max() > 3.0 for b in c0.branches)
    d = bifurcation_diagram(p, **kw)
    assert d.depth == 3 and d.counts["branch_points"] == 2
    assert [b.index for b in d.branches] == list(range(len(d.branches)))
    rows = d.rows()
    assert {r["branch"] for r in rows} == set(range(len(d.branches))) and "BP" in {r["label"] for r in rows}
    json.dumps(d.summary())  # plain data for the dashboard and the CLI's JSON
    with pytest.raises(ParameterError):
        resonance_curve(p, depth=-1, **kw)
    with pytest.raises(ParameterError):
        bifurcation_diagram(p, depth=9, **kw)


def oracle(name):
    meta = json.loads((DATA / f"oracle_{name}.json").read_text())
    rows = list(csv.DictReader((DATA / f"oracle_{name}.csv").open()))
    p = Parameters.preset(meta["preset"], "centered").with_values(eps=meta["eps"], c1_hat=meta["c1_hat"],
                                                                 c2_hat=meta["c2_hat"], f_hat=meta["f_hat"])
    return meta, rows, p


@pytest.mark.parametrize("name", ["1to1", "2to1"])
def test_every_settled_state_of_the_full_equations_is_on_the_curve(name):
    """Up/down sweeps of the full equations (oracle): each settled state is a stable MST state
    within 3 % in phi and u amplitude (points within 1e-6 Omega1/omega1 of a branch point, where
    the sweep's transient barely decays, are left out)."""
    meta, rows, p = oracle(name)
    assert p.omega_linear("centered")[0] == pytest.approx(meta["omega1"], rel=1e-12)
    om = [float(r["Omega1"]) for r in rows]
    pad = 0.1 * (max(om) - min(om))
    c = resonance_curve(p, model="centered", resonance=meta["resonance"], vary="Omega1", start=min(om) - pad,
                        stop=max(om) + pad, points=400)
    bps = [bp["value"] for bp in c.branch_points]
    n_checked = 0
    for r in rows:
        lam, ph, u = float(r["Omega1"]), float(r["phi_amp"]), float(r["u_amp"])
        if r["settled"] != "1" or any(abs(lam - v) < 1e-6 * meta["omega1"] for v in bps):
            continue
        on = states_at(c, lam)
        gap = [max(abs(o[4] - ph) / ph, abs(o[5] - u) / u) for o in on]
        i = int(np.argmin(gap))
        assert gap[i] < 0.03 and on[i][3], (name, r["direction"], r["ratio"], ph, u, on)
        n_checked += 1
    assert n_checked >= 60
    if name == "1to1":  # the absorber-active state (u ~ 0.16 m) is among them, on a branch of its own
        assert any(float(r["u_amp"]) > 0.1 for r in rows if r["settled"] == "1")
        assert len(c.branch_points) >= 1


def test_two_drive_amplitudes_are_read_over_the_common_period():
    """Omega = 9/5 Omega1: the response repeats after 5 periods of Omega1, and the amplitudes are
    the half peak-to-peak of the MST's own series over that window (the full equations give
    u_amp = 0.0135 m on this state)."""
    p = Parameters.preset("pivot", "exact").with_values(eps=0.05, c1_hat=0.5, c2_hat=0.5, a_hat=0.2, b_hat=0.0,
                                                        f_hat=1.0, Omega1=2.572063009895559, Omega=4.629713417812006)
    c = resonance_curve(p, model="exact", resonance="primary,pivot-absorber", vary="F", start=3.75e-05,
                        stop=0.0015, points=200)
    case = get_case("exact", "primary,pivot-absorber")
    F = 0.00133
    cands = [(b, i) for b in c.branches for i in range(len(b.values) - 1)
             if (b.values[i] - F) * (b.values[i + 1] - F) <= 0 and b.stable[i]]
    b, i = max(cands, key=lambda bi: bi[0].phi_amp[bi[1]])  # the upper stable branch
    q = p.with_values(F=float(b.values[i]))
    ev = evaluate(case, q)
    T = 5 * 2 * math.pi / q.Omega1
    t = np.linspace(0.0, 4 * T, 40001)
    y = series_at(ev, t, np.tile(b.x[i], (len(t), 1)))
    phi_amp, u_amp = q.eps * 0.5 * np.ptp(y[0]), q.eps * 0.5 * np.ptp(y[2])
    assert b.phi_amp[i] == pytest.approx(phi_amp, rel=2e-3)
    assert b.u_amp[i] == pytest.approx(u_amp, rel=2e-3)
    assert b.u_amp[i] == pytest.approx(0.0135, rel=0.03)


def test_amplitude_beyond_the_expansions_range_is_flagged(capsys):
    """Pivot-pendulum drive at eps = 0.05, b_hat = 4: the upper branch reaches a1 ~ 5 (phi ~ 0.25 rad)."""
    from pendabsorb.cli import main

    p = Parameters.preset("pivot", "centered").with_values(eps=0.05, b_hat=4.0)
    w1 = p.omega_linear("centered")[0]
    c = resonance_curve(p, model="centered", resonance="pivot-pendulum", vary="Omega", start=w1 - 4 * p.eps**2,
                        stop=w1 + 12 * p.eps**2, points=200)
    top = max(c.branches, key=lambda b: b.a1.max())
    assert top.a1.max() > 4.0
    lim = AMPLITUDE_RANGE["a1"]
    np.testing.assert_array_equal(top.valid, (top.a1 <= lim) & (top.a2 <= AMPLITUDE_RANGE["a2"]))
    assert top.notes and all("amplitude beyond the expansion's range (a1" in n["reason"] for n in top.notes)
    assert all(not top.valid[n["from"]:n["to"] + 1].any() for n in top.notes)
    assert any("beyond the expansion's range" in w for w in c.validity)
    rows = c.rows()
    assert any(not r["valid"] for r in rows) and any(r["valid"] for r in rows)
    # small forcing: nothing flagged
    low = resonance_curve(p.with_values(b_hat=0.5), model="centered", resonance="pivot-pendulum", vary="Omega",
                          start=w1 - 4 * p.eps**2, stop=w1 + 4 * p.eps**2, points=100)
    assert all(b.valid.all() for b in low.branches) and not any("expansion's range" in w for w in low.validity)
    # CLI: one stderr line, and the CSV's valid column
    assert main(["resonance", "--preset", "pivot", "--resonance", "pivot-pendulum", "--set", "eps=0.05", "--set",
                 "b_hat=4", "--vary", "Omega", "--from", str(w1 - 4 * p.eps**2), "--to", str(w1 + 12 * p.eps**2),
                 "--points", "100", "--out", "-"]) == 0
    out, err = capsys.readouterr()
    assert sum("beyond the expansion's range" in line for line in err.splitlines()) == 1
    head = out.splitlines()[0].split(",")
    assert head[-1] == "valid" and {line.split(",")[-1] for line in out.splitlines()[1:]} == {"0", "1"}


def test_modulation_help_lists_only_the_msts_models(capsys):
    from pendabsorb.cli import main
    from pendabsorb.perturbation.cases import MST_MODELS

    with pytest.raises(SystemExit):
        main(["modulation", "--help"])
    out = capsys.readouterr().out
    assert "{" + ",".join(MST_MODELS) + "}" in out and "linear" not in out


def test_cli_prints_every_branch_and_the_diagram(tmp_path, capsys):
    from pendabsorb.cli import main

    base = ["resonance", "--preset", "internal-1to1", "--resonance", RES11, "--set", "eps=0.05", "--set",
            "c1_hat=0.5", "--set", "c2_hat=0.5", "--set", "f_hat=5", "--vary", "sigma1", "--from", "-1.5", "--to", "0",
            "--points", "100"]
    out = tmp_path / "d.csv"
    assert main(base + ["--diagram", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    rows = [dict(zip(lines[0].split(","), r.split(","))) for r in lines[1:]]
    assert len({r["branch"] for r in rows}) >= 2 and sum(r["label"] == "BP" for r in rows) >= 4
    assert "branch point(s)" in capsys.readouterr().err
    assert main(base + ["--depth", "9"]) == 2
    assert "--depth" in capsys.readouterr().err


def test_shared_continuation_locates_the_same_branch_points(curve11):
    """pendabsorb.dynamics.continuation (detect_branch_points) on the same tables: same BPs, labelled, no switching."""
    p, c = curve11
    s = resonance_curve(p, model="centered", resonance=RES11, vary="sigma1", start=-1.5, stop=0.0, points=200,
                        engine="shared")
    b0 = s.branches[0]
    got = sorted(b0.values[i] for i, lab in enumerate(b0.labels) if lab == "BP")
    want = sorted(bp["value"] for bp in c.branch_points)
    assert len(got) == 2 and np.allclose(got, want, atol=1e-8 * 1.5)
    assert not any(b.origin == "switch" for b in s.branches)


@pytest.mark.parametrize("vary,span", [("F", None), ("sigma3", (-2.0, 2.0))])
def test_no_branch_is_traced_twice(vary, span):
    """Switching at both ends of a branch joining two branch points gives it once (not also reversed),
    and mirror images (B2 -> -B2) are listed once."""
    from pendabsorb.perturbation.branches import _polyline_distance

    p = absorber_1to1()
    p = p.with_values(Omega1=p.omega_linear("centered")[0] - 0.6 * p.eps**2)
    a, b = span or (0.0, 2 * p.F)
    c = resonance_curve(p, model="centered", resonance=RES11, vary=vary, start=a, stop=b, points=150)
    assert len(c.branch_points) >= 2 and any(br.origin == "switch" for br in c.branches)
    P = [np.column_stack([br.values / (b - a), br.a1, br.a2]) for br in c.branches]
    for i, Pi in enumerate(P):
        for j, Pj in enumerate(P):
            if i != j:
                on = np.mean([_polyline_distance(Pj, q) < 1e-3 for q in Pi])
                assert on < 0.2, (vary, i, j, on)
