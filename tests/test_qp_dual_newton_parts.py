"""Pieces of the fast recruitment solver (qp/dual_newton.py, qp/diagonal_qp.py) against plain
evaluations: the line search's maximiser of the dual along a ray, evaluated on the columns that
change side only, equals the one found from the full primal map; the QP's data checks refuse
NaN and infinite data as the element-wise tests did. Random data, no tuned constants."""

import numpy as np
import pytest

from exo_core.qp.diagonal_qp import DiagonalQP, QPDataError
from exo_core.qp.dual_newton import DualNewtonOptions, _line_search, _Primal
from exo_core.qp.factored import FactoredMatrix, MatrixBlock


def _qp(rng, m=7, n=400, with_g=False):
    C = FactoredMatrix(m, (MatrixBlock(None, rng.normal(size=(m, 40))),
                           MatrixBlock(rng.normal(size=(m, 5)), rng.normal(size=(5, n - 40)))))
    h = rng.uniform(0.1, 10.0, n)
    lower = np.where(rng.random(n) < 0.2, -rng.uniform(0.1, 2.0, n), 0.0)
    upper = rng.uniform(0.5, 3.0, n)
    g = rng.normal(size=n) if with_g else np.zeros(n)
    return DiagonalQP(h, g, C, rng.normal(size=m), lower, upper)


def _slope_full_map(qp, primal, s, t, d_delta, alpha):
    x, _ = primal(s + alpha * t)
    return d_delta - float(t @ x)


@pytest.mark.parametrize("with_g", [False, True])
def test_line_search_finds_the_maximiser_of_the_dual_along_the_ray(with_g):
    rng = np.random.default_rng(11 + with_g)
    found = 0
    for _ in range(40):
        qp = _qp(rng, with_g=with_g)
        primal = _Primal(qp, 1.0 / qp.h)
        lam, delta = rng.normal(size=qp.m), 3.0 * rng.normal(size=qp.m)
        s, t = qp.C.rmatvec(lam), qp.C.rmatvec(delta)
        x0, z0 = primal(s)
        x1, z1 = primal(s + t)
        d_delta = float(qp.d @ delta)
        slope0, slope1 = d_delta - float(t @ x0), d_delta - float(t @ x1)
        if not (slope0 > 0.0 > slope1):  # the search runs on overshooting full steps only
            continue
        found += 1
        alpha, x, z = _line_search(primal, s, t, d_delta, slope0, slope1, (x0, z0, x1, z1), DualNewtonOptions())
        # the slope from the full primal map vanishes there (to the search's tolerance, up to
        # the kink it may sit on: then it changes sign across alpha)
        g = _slope_full_map(qp, primal, s, t, d_delta, alpha)
        eps = 1e-9
        left = _slope_full_map(qp, primal, s, t, d_delta, alpha - eps)
        right = _slope_full_map(qp, primal, s, t, d_delta, alpha + eps)
        assert abs(g) <= 1e-9 * slope0 or (left >= -1e-9 * slope0 and right <= 1e-9 * slope0), (alpha, g, left, right)
        ref_x, ref_z = primal(s + alpha * t)
        np.testing.assert_array_equal(x, ref_x)
        np.testing.assert_array_equal(z, ref_z)
    assert found >= 10  # the random rays did overshoot often enough to test something


@pytest.mark.parametrize("field, value", [("h", np.nan), ("h", 0.0), ("lower", -np.inf), ("upper", np.inf),
                                          ("lower", np.nan), ("upper", np.nan)])
def test_qp_data_checks_refuse_bad_values(field, value):
    rng = np.random.default_rng(3)
    good = _qp(rng)
    data = {k: getattr(good, k).copy() for k in ("h", "g", "lower", "upper")}
    data[field][17] = value
    with pytest.raises(QPDataError):
        DiagonalQP(data["h"], data["g"], good.C, good.d, data["lower"], data["upper"])


def test_qp_data_checks_refuse_crossed_bounds():
    rng = np.random.default_rng(4)
    good = _qp(rng)
    lower = good.lower.copy()
    lower[5] = good.upper[5] + 1.0
    with pytest.raises(QPDataError):
        DiagonalQP(good.h, good.g, good.C, good.d, lower, good.upper)
