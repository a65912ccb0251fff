"""Variational kernels, shooting, Floquet multipliers and branch following of periodic orbits."""

import numpy as np
import pytest
import sympy as sp

from pendabsorb import Parameters, models
from pendabsorb import symbolic as S

PARAMS = Parameters(C1=0.3, C2=0.2, F=0.5, Omega=2.3, Omega1=3.1, a=0.05, b=0.07, k2=3.0)


def _fd_jacobian(mid, t, y, pk, h=1e-6):
    Jf = np.empty((4, 4))
    for j in range(4):
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        a, b = np.empty(4), np.empty(4)
        models.rhs(mid, t, yp, pk, a)
        models.rhs(mid, t, ym, pk, b)
        Jf[:, j] = (a - b) / (2 * h)
    return Jf


@pytest.mark.parametrize("model", ["printed", "centered", "exact", "linear"])
def test_jacobian_matches_finite_differences(model):
    pk = models.pack(PARAMS, model)
    mid = models.model_id(model)
    y = np.array([0.4, -0.3, PARAMS.u_s(model) + 0.1, 0.2])
    J = np.empty((4, 4))
    models.jacobian(mid, 0.7, y, pk, J)
    np.testing.assert_allclose(J, _fd_jacobian(mid, 0.7, y, pk), atol=1e-8)


@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_jacobian_matches_sympy(model):
    ap, au = S.accelerations(model)
    subs = {S.PARAMETER_SYMBOLS[k]: getattr(PARAMS, k) for k in S.PARAMETER_SYMBOLS}
    st = (S.phi, S.dphi, S.u, S.du)
    f = sp.lambdify((S.t,) + st, sp.Matrix([ap, au]).jacobian(st).subs(subs), "numpy")
    y = np.array([0.4, -0.3, PARAMS.u_s(model) + 0.1, 0.2])
    J = np.empty((4, 4))
    models.jacobian(models.model_id(model), 0.7, y, models.pack(PARAMS, model), J)
    np.testing.assert_allclose(J[[1, 3]], np.array(f(0.7, *y), dtype=float), rtol=1e-12, atol=1e-12)


def test_linear_jacobian_is_exact_jacobian_at_equilibrium():
    p = Parameters(C1=0.3, C2=0.2, k2=3.0)
    y = np.array([0.0, 0.0, p.u_s("exact"), 0.0])
    Je, Jl = np.empty((4, 4)), np.empty((4, 4))
    models.jacobian(2, 0.0, y, models.pack(p, "exact"), Je)
    models.jacobian(3, 0.0, y, models.pack(p, "linear"), Jl)
    np.testing.assert_allclose(Jl, Je, rtol=1e-13, atol=1e-14)


def test_variational_rhs_layout():
    mid = models.model_id("exact")
    pk = models.pack(PARAMS, "exact")
    x = np.array([0.2, 0.1, PARAMS.u_s("exact"), -0.1])
    Phi = np.arange(16.0).reshape(4, 4) / 7.0
    y = np.concatenate([x, Phi.ravel()])
    dy = np.empty(20)
    models.rhs(models.VARIATIONAL + mid, 1.1, y, pk, dy)
    d4 = np.empty(4)
    models.rhs(mid, 1.1, x, pk, d4)
    J = np.empty((4, 4))
    models.jacobian(mid, 1.1, x, pk, J)
    np.testing.assert_allclose(dy[:4], d4, rtol=1e-15)
    np.testing.assert_allclose(dy[4:].reshape(4, 4), J @ Phi, rtol=1e-13)
