"""Multiple scales with another ordering of the small parameters, and beyond third order.

* ``ordering={"c2": 1}`` puts the absorber damping at eps (c2 = eps c2_hat): the hatted value
  read from the physical one changes, the scaled equations change, a drive that would grow
  without bound is refused with a reason, and the committed default modules are untouched.
* The ordering stress case of docs/physics.md §4 (c2 = 0.05 held at eps = 0.05, c2_hat = 20) against
  the full equations' up/down sweeps stored in ``tests/data/mst_order_c2.csv`` (made by
  ``bench/mst_order_oracle.py``; its ``.json`` says how).
"""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from pendabsorb import ParameterError
from pendabsorb.model.presets import preset
from pendabsorb.perturbation import cases, derive, modulation_equations, resonance_curve, solve
from pendabsorb.perturbation.cases import DEFAULT_ORDERING, get_case, module_name, normalize_ordering
from pendabsorb.perturbation.derive import s_add

DATA = Path(__file__).parents[1] / "data"


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Derived modules go to a per-session directory, not the user's cache."""
    monkeypatch.setenv("PENDABSORB_CACHE", str(tmp_path_factory.getbasetemp() / "mst-cache"))


@pytest.mark.parametrize("bad", [{"c3": 1}, {"c2": 0}, {"c2": 4}, {"c2": 1.5}, {"f": 1}, {"a": 1}, {"b": 1}, "c2=1"])
def test_ordering_is_checked_and_named(bad):
    with pytest.raises(ParameterError) as exc:
        normalize_ordering(bad)
    assert exc.value.name == "ordering"
    if isinstance(bad, dict) and list(bad) in (["f"], ["a"], ["b"]):
        assert "zeroth order" in str(exc.value)  # says why: a hard excitation of gamma = phi/eps


def test_default_ordering_is_the_committed_case():
    assert normalize_ordering(None) == normalize_ordering({"c2": 2}) == DEFAULT_ORDERING
    assert get_case("centered", "primary").source == "generated"
    assert get_case("centered", "primary", {"c1": 2, "f": 3}) is get_case("centered", "primary")
    assert module_name("centered", "primary", (2, 1, 3, 3, 3)) == "centered__primary__ord_c21"


def test_committed_higher_order_cases_are_what_they_say():
    from pendabsorb.perturbation.codegen import EXTRA_CASES

    for model, res, ordering, order in EXTRA_CASES:
        c = get_case(model, res, dict(zip(cases.ORDER_NAMES, ordering)), order)
        assert c.source == "generated" and c.order == order and c.ordering == ordering
        # D3 A_j of the default ordering vanishes (odd orders; c2 at eps gives one): the series reaches eps^(N-1)
        assert c.ORDER == order and max(c.MOD_ORDER) <= order - 1 and max(c.SER_GRADE) == order - 1


def test_unbalanced_drive_is_refused_with_the_reason():
    # torque at eps^2 with the damping at eps^2: D1 A1 = forcing alone, A1 grows like T1
    # (solvability conditions as derive builds them: {(n, slow m, monomial): coefficient})
    Z = (0, 0, 0, 0)
    forcing = {(Z, (-1, 0, 0, 1), Z): 1}
    damping = {(Z, Z, (1, 0, 0, 0)): -1}
    why = derive.nonuniform({1: [forcing, {}], 2: [damping, {}]}, (2, 2, 2, 3, 3))
    assert "grow without bound" in why and "D1A1" in why and "f at eps^2" in why
    assert derive.nonuniform({1: [s_add(forcing, damping), {}]}, (1, 2, 2, 3, 3)) == ""
    assert derive.nonuniform({1: [{}, {}], 2: [s_add(forcing, damping), {}]}, DEFAULT_ORDERING) == ""
    # the engine turns it into ParameterError("ordering") (cases._derived); the 2:1 coupling
    # A1^2 in D1A2 depends on an amplitude, so it is not refused
    assert derive.nonuniform({1: [{}, {(Z, Z, (2, 0, 0, 0)): 1}]}, DEFAULT_ORDERING) == ""


def test_c2_at_eps_changes_the_equations_and_the_hatted_value():
    p = preset("primary", "centered", eps=0.05).with_values(c2_hat=20.0)
    case = get_case("centered", "primary", {"c2": 1})
    assert case.source in ("derived", "cached") and case.exponent("c2") == 1
    cases._get_case.cache_clear()  # a new process: read from the (per-session) user cache
    again = get_case("centered", "primary", {"c2": 1})
    assert again.source == "cached" and again.MOD_AMP.tolist() == case.MOD_AMP.tolist()
    # the hatted value the module sees is c2/eps, not c2/eps^2
    assert case.inputs(p)[9] == pytest.approx(p.reduced.c2 / 0.05)
    assert get_case("centered", "primary").inputs(p)[9] == pytest.approx(p.reduced.c2 / 0.05**2)
    eq = modulation_equations("centered", "primary", {"c2": 1}).text()
    dA2 = [ln for ln in eq.splitlines() if ln.startswith("dA2/dt")][0]
    assert "A_2*epsilon*" in dA2.replace(" ", "") or "epsilon*k_" in dA2  # damping of A2 now at order eps
    # the absorber's damping is below the validity flag's threshold when ordered at eps
    s = solve(p, model="centered", resonance="primary", t_end=5.0, points=51, ordering={"c2": 1})
    assert not any("c2_hat" in w for w in s.validity)
    s0 = solve(p, model="centered", resonance="primary", t_end=5.0, points=51)
    assert any("ordering={'c2': 1}" in w for w in s0.validity)  # the default names the remedy
    # physical entry: the physical answer does not depend on eps with this ordering either
    w1 = p.omega_linear("centered")[0]
    p1 = p.with_values(Omega1=1.0002 * w1)
    p2 = p1.with_values(eps=0.1)  # physical values kept
    kw = dict(model="centered", resonance="primary", t_end=40.0, points=401, entry="physical",
              ordering={"c2": 1})
    a, b = solve(p1, **kw).phi, solve(p2, **kw).phi
    assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(a))


def oracle():
    meta = json.loads((DATA / "mst_order_c2.json").read_text())
    rows = list(csv.DictReader((DATA / "mst_order_c2.csv").open()))
    return meta, rows


def _mst_peak(p, **kw):
    w1 = p.omega_linear("centered")[0]
    c = resonance_curve(p, model="centered", resonance="primary", vary="Omega1", start=0.998 * w1,
                        stop=1.003 * w1, points=400, **kw)
    return max(float(np.nanmax(b.phi_amp)) for b in c.branches if len(b.phi_amp))


def test_stress_case_peak_against_the_sweep_oracle():
    meta, rows = oracle()
    assert meta["c2_hat"] == pytest.approx(20.0) and meta["eps"] == 0.05
    settled = [float(r["phi_amp"]) for r in rows if r["settled"] == "1"]
    assert len(settled) >= 0.9 * len(rows)
    full = max(settled)
    p = preset(meta["preset"], meta["model"], eps=meta["eps"]).with_values(c2_hat=meta["c2_hat"])
    assert p.scaled.f_hat == pytest.approx(meta["f_hat"]) and p.scaled.c1_hat == pytest.approx(meta["c1_hat"])
    gap3 = _mst_peak(p) / full - 1
    gap3c = _mst_peak(p, ordering={"c2": 1}) / full - 1
    print(f"full-equation peak {full:.6f} rad; MST order 3: {100 * gap3:+.2f} %; order 3, c2 at eps: "
          f"{100 * gap3c:+.2f} %")
    # at third order the lag of the absorber's 2 Omega1 response reaches the pendulum only at
    # eps^3 (D3 A1) whichever way c2 is ordered: the peak stays high
    assert gap3 > 0.03 and abs(gap3c - gap3) < 0.005
    # fourth order with c2 at eps carries it (with c2 at eps^2 it would arrive only at eps^4)
    gap4 = _mst_peak(p, order=4, ordering={"c2": 1}) / full - 1
    print(f"order 4, c2 at eps: {100 * gap4:+.2f} %")
    assert abs(gap4) < 0.005
    # with c2 at eps^2 the lag needs two orders more: order 4 keeps the gap, order 5 removes it
    gap4d = _mst_peak(p, order=4) / full - 1
    gap5 = _mst_peak(p, order=5) / full - 1
    print(f"order 4, c2 at eps^2: {100 * gap4d:+.2f} %; order 5, c2 at eps^2: {100 * gap5:+.2f} %")
    assert abs(gap4d - gap3) < 0.005 and abs(gap5) < 0.005


@pytest.mark.parametrize("name,order", [("primary", 4), ("primary", 5), ("internal-2to1", 4)])
def test_higher_order_time_solution_converges_like_eps_n(name, order):
    """The third-order test's set-up (tests/perturbation/test_mst_order.py) at order N: fitted order >= N - 0.5
    (2:1: its detuning and coupling act on T1, so every order has solvability terms)."""
    from test_mst_order import EPSILONS, fitted_order, scaled_at

    from pendabsorb import simulate
    from pendabsorb.model.presets import PRESETS

    errs = []
    for eps in EPSILONS:
        p = scaled_at(name, "centered", eps)
        w1, _ = p.omega_linear("centered")
        tr = simulate(p, model="centered", t_end=10 * 2 * np.pi / w1, points=1501, rtol=1e-12, atol=1e-14)
        sol = solve(p, model="centered", resonance=PRESETS[name].resonance, t=tr.t, order=order)
        xi = (tr.u - p.u_s("centered")) / eps
        errs.append((np.max(np.abs(tr.phi / eps - sol.gamma)), np.max(np.abs(xi - sol.xi))))
    e = np.array(errs)
    og, ox = fitted_order(e[:, 0]), fitted_order(e[:, 1])
    print(f"{name} order {order}: gamma errors {e[:, 0]}, order {og:.2f}; xi errors {e[:, 1]}, order {ox:.2f}")
    assert og >= order - 0.5 and ox >= order - 0.5, (e, og, ox)


def test_cli_order_and_ordering(tmp_path, capsys):
    from pendabsorb.cli import main

    js = tmp_path / "r.json"
    assert main(["resonance", "--preset", "primary", "--set", "c2_hat=20", "--vary", "sigma1", "--from", "-1",
                 "--to", "1", "--points", "40", "--order", "4", "--ordering", "c2=1", "--out", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert doc["order"] == 4 and doc["ordering"] == {"c2": 1}
    assert main(["modulation", "--order", "4", "--ordering", "c2=1"]) == 0
    assert "epsilon**3" in capsys.readouterr().out  # the fourth-order terms D3 A_j
    capsys.readouterr()
    assert main(["modulation", "--ordering", "f=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ordering" in err[0] and "Traceback" not in err[0]
    assert main(["modulation", "--ordering", "c2"]) == 2
    assert "--ordering" in capsys.readouterr().err


def test_convergence_table(capsys):
    from pendabsorb.cli import main
    from pendabsorb.perturbation import convergence

    # the stress case: c2 at eps, orders 3 and 4, time window and steady amplitude
    p = preset("primary", "centered", eps=0.05).with_values(c2_hat=20.0)
    c = convergence(p, "centered", "primary", orders=(3, 4), ordering={"c2": 1})
    r3, r4 = c.rows
    assert (r3.order, r4.order) == (3, 4) and c.full_settled
    assert r4.phi_error < 0.2 * r3.phi_error and r4.u_error < 0.2 * r3.u_error
    assert r4.steady_error_rel < 0.2 * r3.steady_error_rel
    json.dumps(c.as_dict())
    with pytest.raises(ParameterError) as exc:
        convergence(p, orders=(3, 6))
    assert exc.value.name == "order"
    assert main(["convergence", "--preset", "primary", "--orders", "3,5", "--no-steady"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:2] == ["order", "max|dphi|"] and [ln.split()[0] for ln in lines[2:]] == ["3", "5"]
    e3, e5 = (float(ln.split()[1]) for ln in lines[2:])
    assert e5 < 0.1 * e3
