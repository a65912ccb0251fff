"""Pseudo-arclength continuation against closed-form branches."""

import math

import numpy as np
import pytest

from pendabsorb.dynamics.continuation import ContinuationOptions, continuation, newton
from pendabsorb.errors import ParameterError


def s_curve(x, lam):
    return np.array([x[0] ** 3 - x[0] - lam])


def test_s_curve_folds_located_exactly():
    br = continuation(s_curve, [-1.3], -1.0, 1.0, ContinuationOptions(ds=0.05))
    assert br.status == "done"
    # every point is on the curve
    assert np.max(np.abs(br.x[:, 0] ** 3 - br.x[:, 0] - br.lam)) < 1e-9
    folds = br.folds()
    assert len(folds) == 2
    lam_f = 2 / (3 * math.sqrt(3))
    # the branch passes the lower fold (x = -1/sqrt 3, lam = +2/(3 sqrt 3)) first
    np.testing.assert_allclose(br.lam[folds[0]], lam_f, rtol=1e-10)
    np.testing.assert_allclose(br.x[folds[0], 0], -1 / math.sqrt(3), atol=1e-6)
    np.testing.assert_allclose(br.lam[folds[1]], -lam_f, rtol=1e-10)
    np.testing.assert_allclose(br.x[folds[1], 0], 1 / math.sqrt(3), atol=1e-6)
    # ends exactly at lam_end on the upper branch (real root of x^3 - x - 1)
    assert br.lam[-1] == 1.0
    np.testing.assert_allclose(br.x[-1, 0], 1.324717957244746, rtol=1e-12)
    assert br.n_residual > 0 and br.n_jacobian > 0 and br.n_steps == len(br) - 1


def test_analytic_jacobian_matches_fd_branch():
    jac = lambda x, lam: (np.array([[3 * x[0] ** 2 - 1]]), np.array([-1.0]))
    b1 = continuation(s_curve, [-1.3], -1.0, 1.0, ContinuationOptions(ds=0.05), jacobian=jac)
    b2 = continuation(s_curve, [-1.3], -1.0, 1.0, ContinuationOptions(ds=0.05))
    assert b1.folds() and len(b1.folds()) == len(b2.folds())
    np.testing.assert_allclose(b1.lam[b1.folds()], b2.lam[b2.folds()], rtol=1e-9)


def test_circle_two_dimensional_with_scaling_and_bounds():
    # x = (r cos s, r sin s) stays on a circle of radius 2 in (x1, lam): folds at lam = +-2
    def res(x, lam):
        return np.array([x[0] ** 2 + lam**2 - 4.0, x[1] - 3.0 * x[0]])

    br = continuation(res, [1.0, 3.0], 0.0, 5.0, ContinuationOptions(ds=0.1, lam_scale=2.0, x_scale=(2.0, 6.0)))
    assert br.status == "done"
    assert len(br.folds()) == 1
    np.testing.assert_allclose(br.lam[br.folds()[0]], 2.0, rtol=1e-12)
    np.testing.assert_allclose(br.x[br.folds()[0]], [0.0, 0.0], atol=1e-4)
    # folds back and stops where it re-crosses lam0 = 0 on the lower half (x1 = -2)
    assert br.lam[-1] == 0.0
    np.testing.assert_allclose(br.x[-1], [-2.0, -6.0], rtol=1e-10)


def test_direction_minus_one_and_monitor():
    seen = []

    def mon(x, lam):
        seen.append(lam)
        return {"stable": 3 * x[0] ** 2 - 1 > 0}

    br = continuation(s_curve, [1.3], 1.0, 2.0, ContinuationOptions(ds=0.05, direction=-1, max_steps=15), monitor=mon)
    assert br.status == "max_steps"
    assert br.lam[1] < br.lam[0]
    assert br.stable is not None and len(br.stable) == len(br) == len(seen)
    # stability of x^3 - x = lam as the gradient flow dx/dt = -(x^3 - x - lam): stable iff 3x^2 - 1 > 0
    np.testing.assert_array_equal(br.stable, 3 * br.x[:, 0] ** 2 - 1 > 0)


def test_start_failure_and_newton():
    br = continuation(lambda x, lam: np.array([x[0] ** 2 + 1.0 + lam * 0]), [0.3], 0.0, 1.0)
    assert br.status == "start_failed" and len(br) == 0
    x, ok, _ = newton(lambda x, lam: np.array([x[0] ** 2 - lam]), [1.0], 2.0)
    assert ok
    np.testing.assert_allclose(x[0], math.sqrt(2.0), rtol=1e-10)


@pytest.mark.parametrize("kw", [dict(ds=-1.0), dict(ds=1.0, ds_max=0.5), dict(direction=0), dict(max_steps=0),
                                dict(x_scale=(1.0, -1.0))])
def test_bad_options(kw):
    with pytest.raises(ParameterError):
        ContinuationOptions(**kw)


def test_bad_inputs():
    with pytest.raises(ParameterError):
        continuation(s_curve, [np.nan], 0.0, 1.0)
    with pytest.raises(ParameterError):
        continuation(s_curve, [0.0], 1.0, 1.0)


def test_chord_corrector_same_folds():
    jac = lambda x, lam: (np.array([[3 * x[0] ** 2 - 1]]), np.array([-1.0]))
    b1 = continuation(s_curve, [-1.3], -1.0, 1.0, ContinuationOptions(ds=0.05, corrector="chord"), jacobian=jac)
    assert b1.status == "done" and len(b1.folds()) == 2
    np.testing.assert_allclose(np.abs(b1.lam[b1.folds()]), 2 / (3 * math.sqrt(3)), rtol=1e-9)
    assert np.max(np.abs(b1.x[:, 0] ** 3 - b1.x[:, 0] - b1.lam)) < 1e-9
    with pytest.raises(ParameterError):
        ContinuationOptions(corrector="broyden")


# ---- branch points ---------------------------------------------------------------------------------
def pitchfork(x, lam):
    """Normal form x' = lam x - x^3: the trivial branch x = 0 meets x = +-sqrt(lam) at lam = 0."""
    return np.array([lam * x[0] - x[0] ** 3])


def test_pitchfork_branch_point_located_and_switched():
    from pendabsorb.dynamics.continuation import branch_switch

    opts = ContinuationOptions(ds=0.05, detect_branch_points=True)
    br = continuation(pitchfork, [0.0], -1.0, 1.0, opts, name="mu")
    assert br.status == "done" and "mu = 1" in br.message
    assert not br.folds()
    (i,) = br.branch_points()
    assert abs(br.lam[i]) < 1e-9 and abs(br.x[i, 0]) < 1e-12  # analytic: lam = 0, x = 0
    for side in (1, -1):
        x, lam, t = branch_switch(pitchfork, br, i, side=side)
        assert abs(lam - x[0] ** 2) < 1e-10 and side * x[0] > 0
        sw = continuation(pitchfork, x, lam, 1.0, opts, tangent0=t, bounds=(-1.0, 1.0))
        assert sw.status == "done" and sw.lam[-1] == 1.0
        np.testing.assert_allclose(sw.x[:, 0] ** 2, sw.lam, atol=1e-9)  # on x = +-sqrt(lam)
        assert not sw.branch_points()


def test_transcritical_branch_point_and_folds_are_not_branch_points():
    from pendabsorb.dynamics.continuation import branch_switch

    def trans(x, lam):  # x = 0 and x = lam cross at lam = 0
        return np.array([lam * x[0] - x[0] ** 2])

    def jac(x, lam):  # analytic: forward differences would move the branch point by their step (1e-7)
        return np.array([[lam - 2 * x[0]]]), np.array([x[0]])

    opts = ContinuationOptions(ds=0.05, detect_branch_points=True)
    br = continuation(trans, [0.0], -1.0, 1.0, opts, jacobian=jac)
    (i,) = br.branch_points()
    assert abs(br.lam[i]) < 1e-9
    x, lam, t = branch_switch(trans, br, i, jacobian=jac)
    assert abs(x[0] - lam) < 1e-10 and abs(lam) > 0.01
    # an S-curve folds twice and has no branch point
    s = continuation(s_curve, [-1.3], -1.0, 1.0, opts)
    assert len(s.folds()) == 2 and not s.branch_points()
