"""The dashboard's resonance figure holds every branch, its stability, its branch points and the
stretch outside the expansion's range -- read from the figure's named sources, as a user sees it.

Known answers, none taken from the code under test:

* the 1:1 absorber (``tests/data/oracle_1to1.csv``, up/down sweeps of the full equations with
  long settling, see its .json): the absorber-active states the sweep settles into (u ≈ 0.157 m)
  must lie on a stable stretch of the drawn u curve within 3 % (docs/physics.md §8), and
  the up sweep leaves the symmetric state (absorber at rest, u ≈ 1 mm) between two grid values,
  where the symmetry-breaking branch point must be drawn;
* the pivot pendulum at ε = 0.05, b̂ = 4 (its upper branch reaches φ ≈ 0.22 rad): the grey band
  is drawn exactly where the scaled amplitude φ/ε passes the expansion's documented range
  (a1 ≲ 2.5, docs/physics.md §6), and the page says so in words;
* the full-equation overlay streams the points of more than one branch (each point carries its
  branch number) and marks the BP.
"""

from __future__ import annotations

import csv
from pathlib import Path
from types import MappingProxyType, SimpleNamespace

import numpy as np
import pytest

from pendabsorb.ui import App

DATA = Path(__file__).parents[1] / "data"
ORACLE = DATA / "oracle_1to1.csv"

def _oracle():
    with ORACLE.open() as fh:
        rows = list(csv.DictReader(fh))
    return [{k: (r[k] if k == "direction" else float(r[k])) for k in r} for r in rows]


def _finite(a):
    a = np.asarray(a, float)
    return a[np.isfinite(a)]


def _segments(data):
    """The NaN-separated polylines of a source as (x, y, branch) arrays."""
    x, y = np.asarray(data["x"], float), np.asarray(data["y"], float)
    b = np.asarray(data["branch"], float)
    cuts = np.flatnonzero(~np.isfinite(x))
    out, lo = [], 0
    for c in list(cuts) + [len(x)]:
        if c - lo >= 2:
            out.append((x[lo:c], y[lo:c], b[lo:c]))
        lo = c + 1
    return out


def _on_polyline(data, x0, y0, rtol):
    """Whether (x0, y0) lies on one of the polylines of ``data`` within ``rtol`` in y."""
    for xs, ys, _ in _segments(data):
        for i in range(len(xs) - 1):
            a, b = sorted((xs[i], xs[i + 1]))
            if a <= x0 <= b and b > a:
                y = ys[i] + (ys[i + 1] - ys[i]) * (x0 - xs[i]) / (xs[i + 1] - xs[i])
                if abs(y - y0) <= rtol * abs(y0):
                    return True
    return False


def _legend(app) -> dict:
    return {item.label.value: item.visible for item in app.resonance.figure.legend[0].items}


_W1 = 2.5573423705088847  # the centered model's ω1 of the 1:1 preset (oracle_1to1.json)


def _one_to_one_page() -> App:
    """The page of the 1:1 case (f̂ = 6, Ω1 inside the oracle's window), curve applied."""
    app = App(t_end=40.0, points=801)
    app.controls.w_preset.value = "internal-1to1"
    app.state.param.update(model="centered", resonance="primary,internal-1to1", eps=0.05, c1_hat=0.5,
                           c2_hat=0.5, f_hat=6.0, Omega1=round(0.9994 * _W1, 6))
    return app


@pytest.fixture(scope="module")
def one_to_one():
    """What the 1:1 page draws, copied out of its sources (immutable: shared by the tests that
    only read it; a test that acts on the page builds its own)."""
    app = _one_to_one_page()
    try:
        v = app.resonance
        data = {k: {c: np.array(col, copy=True) if not isinstance(col, list) else tuple(col)
                    for c, col in getattr(v, k).data.items()}
                for k in ("curve_s", "curve_u", "curve_s2", "curve_u2", "folds", "branch_points")}
        snap = SimpleNamespace(**{k: SimpleNamespace(data=MappingProxyType(d)) for k, d in data.items()},
                               legend=MappingProxyType(_legend(app)), curve_msg=app.resonance.curve_msg.object)
    finally:
        app._shutdown()
    return snap, _W1


def test_every_mst_branch_is_drawn_with_its_stability_and_the_absorber_active_state(one_to_one):
    v, w1 = one_to_one
    branches = set(_finite(np.concatenate([v.curve_s.data["branch"], v.curve_u.data["branch"]])))
    assert len(branches) >= 2, branches
    active = [r for r in _oracle() if r["settled"] and r["u_amp"] > 0.1]
    assert len(active) >= 10  # the oracle's absorber-active stretch (u ≈ 0.157 m)
    missing = [r["ratio"] for r in active if not _on_polyline(v.curve_s2.data, r["Omega1"], r["u_amp"], 0.03)]
    assert not missing, f"settled absorber-active states not on a stable u stretch within 3 %: {missing}"
    # and on the φ curve too, on a stable stretch
    missing = [r["ratio"] for r in active if not _on_polyline(v.curve_s.data, r["Omega1"], r["phi_amp"], 0.03)]
    assert not missing, missing
    # that stable stretch is a switched branch, not the one the curve started on
    on_b = {int(b[0]) for xs, ys, b in _segments(v.curve_s2.data) if np.nanmax(ys) > 0.1}
    assert on_b and 0 not in on_b


def test_branch_point_is_marked_where_the_sweep_leaves_the_symmetric_state(one_to_one):
    v, w1 = one_to_one
    bp = v.branch_points.data
    assert len(bp["x"]) >= 1 and set(bp["label"]) == {"BP"}
    assert "BP" not in v.folds.data["label"] and "fold" in v.folds.data["label"]  # folds apart from BPs
    up = [r for r in _oracle() if r["direction"] == "up" and r["settled"]]
    first = next(i for i, r in enumerate(up) if r["u_amp"] > 0.1)
    lo, hi = up[first - 2]["ratio"], up[first + 1]["ratio"]  # the jump's bracket, one grid step wider
    ratios = np.asarray(bp["x"], float) / w1
    assert np.any((ratios >= lo) & (ratios <= hi)), (ratios, lo, hi)
    leg = v.legend
    assert leg["BP: branch point (another branch starts)"] and leg["fold (jump)"]
    assert "branch point" in v.curve_msg and "2 branches" in v.curve_msg


def test_legend_names_only_what_is_drawn():
    app = App(t_end=40.0, points=801)  # the primary preset: one branch, no branch point
    try:
        v = app.resonance
        assert len(_finite(v.curve_s.data["x"])) > 0
        leg = _legend(app)
        assert len(v.branch_points.data["x"]) == 0 and not leg["BP: branch point (another branch starts)"]
        drawn_out = len(_finite(v.curve_out.data["x"])) + len(_finite(v.curve_out2.data["x"])) > 0
        assert leg["grey band: outside the expansion's range"] == drawn_out
        assert leg["fold (jump)"] == (len(v.folds.data["x"]) > 0)
        # the full-equation entries appear with their points only
        assert not any(leg[k] for k in leg if k.startswith("full eqs"))
    finally:
        app._shutdown()


def test_stretch_outside_the_expansion_range_is_drawn_apart_and_said_in_words():
    app = App(t_end=40.0, points=801)
    try:
        app.controls.w_preset.value = "pivot"
        app.state.param.update(model="centered", eps=0.05, b_hat=4.0)
        v, eps = app.resonance, 0.05
        band = _finite(v.curve_out.data["y"]) / eps
        assert len(band) > 0
        a1_max = 2.5  # the documented range of the scaled amplitude (docs/physics.md §6)
        # the band holds the stretch beyond the range (and the one point at each of its ends)
        assert np.sum(band > a1_max * 1.02) >= 0.8 * len(band)
        drawn = np.concatenate([_finite(v.curve_s.data["y"]), _finite(v.curve_u.data["y"])]) / eps
        beyond = np.sort(drawn[drawn > a1_max * 1.05])
        assert len(beyond) > 0 and np.all(np.isin(beyond, np.sort(band)))  # every such point is banded
        assert _legend(app)["grey band: outside the expansion's range"]
        msg = app.resonance.curve_msg.object
        assert "outside the expansion" in msg and "not reliable" in msg and "for Ω from" in msg
    finally:
        app._shutdown()


def test_full_equation_overlay_streams_every_branch_and_marks_the_bp():
    """Points of more than one branch arrive with their branch number; the BP is labelled once
    per branch point; the status line counts branches; the overlay's legend entries appear."""
    app, w1 = _one_to_one_page(), _W1
    fc = app.full  # the page's overlay on the page's figure, over the MST curve's range
    fc.opts.points = 40
    fc.compute()
    pts = fc.points.data
    assert fc.last["status"] == "done", fc.message.object
    assert len(set(np.asarray(pts["branch"]).astype(int))) >= 2
    texts = list(fc.labels.data["text"])
    assert texts.count("BP") >= 1 and "fold" in texts
    assert "branches" in fc.message.object and "branch point" in fc.message.object
    assert all(v for k, v in _legend(app).items() if k.startswith("full eqs"))
    # the absorber-active states of the sweep oracle are among the streamed stable points (1 %,
    # docs/physics.md §8; a streamed point within its spacing).  The first two lie next
    # to the BP, where a multiplier is 1 - 1e-5 and the sweep's transient barely decays
    # (oracle notes): left out, as tests/dynamics/test_orbit_branches.py does
    x, u, st = (np.asarray(pts[k], float) for k in ("x", "u", "stable"))
    for r in [r for r in _oracle() if r["settled"] and r["u_amp"] > 0.1][2::5]:
        near = (st > 0) & (np.abs(x - r["Omega1"]) < 2e-4 * w1)
        assert np.any(np.abs(u[near] - r["u_amp"]) <= 0.01 * r["u_amp"]), r["ratio"]
    app._shutdown()


def test_overlay_says_where_a_branch_stopped_and_why(monkeypatch):
    """A curve cut short (the API's status "incomplete") is said on the page in the page's
    symbols: which branch, where, and the reason the API gives -- not "done"."""
    from bokeh.plotting import figure

    from pendabsorb.model.presets import preset
    from pendabsorb.service.fullcurves import curve as full_curve
    from pendabsorb.ui.fullcurves import FullCurves, Target

    lam = np.linspace(2.50, 2.569, 5)
    br = SimpleNamespace(lam=lam, phi_amp=np.full(5, 0.05), u_amp=np.full(5, 0.001), stable=np.ones(5, bool),
                         labels=[(2, "fold")], n_steps=5, n_integrations=20, success=False)
    branch = type("Branch", (), {"__len__": lambda self: 5})()  # an OrbitBranch's shape
    branch.__dict__.update(vars(br))
    why = "the step cap max_steps = 10000 was reached before the end of the range"

    def fake(params, *, on_point=None, **kw):
        for x in lam:
            on_point(x, {"branch": 0, "phi_amp": 0.05, "u_amp": 0.001, "stable": True})  # dynamics.callback
        problem = f"branch 0 stopped at Omega1 = 2.569: {why}"  # an OrbitCurve's shape
        return SimpleNamespace(status="incomplete", branches=[branch], branch_points=[], problems=(problem,),
                               message=f"1 branch, 0 branch points; {problem}")

    monkeypatch.setattr(full_curve, "resonance_orbits", fake)
    p = preset("primary", "centered")
    fc = FullCurves(figure(), lambda: Target(p, "centered", "Omega1", 2.50, 2.65), sync=True)
    fc.compute()
    assert fc.last["status"] == "partial"
    assert f"branch 0 stopped at Ω₁ = 2.569: {why}" in fc.message.object
    assert "Omega1" not in fc.message.object and "branch ended early" in fc.progress_text.object
    fc.shutdown()
