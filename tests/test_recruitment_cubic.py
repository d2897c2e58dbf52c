"""Polynomial criterion of power 3 (seed 000) by SQP: KKT point, scipy agreement, back-ends."""

import numpy as np
import pytest
from scipy.optimize import minimize

from exo_core.qp.factored import FactoredMatrix, MatrixBlock
from exo_core.qp.synthetic_chair import sparse_chair_frame
from exo_core.estimation.recruitment import ColumnBlock, build_problem, solve


def _small_problem(seed: int):
    rng = np.random.default_rng(seed)
    m, n = 3, 12
    C = rng.normal(size=(m, n))
    N = rng.uniform(20.0, 200.0, size=n)
    d = C @ (rng.uniform(0.0, 0.4, size=n) * N)  # reachable: the image of a point in the box
    block = ColumnBlock("muscle", FactoredMatrix(m, (MatrixBlock(None, C),)), N, np.zeros(n), N.copy(),
                        tuple(f"a{i}" for i in range(n)))
    return build_problem(d, [block]), C, N, d


def _cubic_kkt(C, N, d, f, lam, tol):
    """max violation of 3 f^2/N^3 - C^T lam - z = 0 with z >= 0 at 0, z <= 0 at N, else z = 0."""
    z = 3.0 * f**2 / N**3 - C.T @ lam
    at_lo, at_hi = f <= tol * N, f >= (1 - tol) * N
    viol = np.where(at_lo, np.minimum(z, 0.0), np.where(at_hi, np.maximum(z, 0.0), z))
    return float(np.max(np.abs(viol))), float(np.max(np.abs(C @ f - d)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sqp_reaches_the_kkt_point_scipy_finds(seed):
    problem, C, N, d = _small_problem(seed)
    result = solve(problem, "cubic", "fast")
    assert result.status == "optimal"
    stat, prim = _cubic_kkt(C, N, d, result.forces, result.multipliers, 1e-9)
    grad_scale = np.max(3.0 / N)
    assert stat <= 1e-8 * grad_scale and prim <= 1e-8 * np.max(np.abs(d))
    ref = minimize(lambda f: np.sum((f / N) ** 3), x0=0.5 * N, jac=lambda f: 3 * f**2 / N**3,
                   bounds=list(zip(np.zeros_like(N), N)), method="SLSQP",
                   constraints=[{"type": "eq", "fun": lambda f: C @ f - d, "jac": lambda f: C}],
                   options={"ftol": 1e-12, "maxiter": 1000})
    assert ref.success
    assert abs(result.objective - ref.fun) <= 1e-6 * ref.fun
    np.testing.assert_allclose(result.forces / N, ref.x / N, atol=1e-4)


def test_cubic_differs_from_quadratic():
    # The criteria have different optima: a test that a cubic solve is not the quadratic one.
    problem, C, N, d = _small_problem(0)
    quad, cub = solve(problem, "quadratic"), solve(problem, "cubic")
    assert np.max(np.abs(quad.forces - cub.forces) / N) > 1e-3
    assert np.sum((cub.forces / N) ** 3) < np.sum((quad.forces / N) ** 3)


def test_cubic_backends_agree_on_the_chair():
    # The cubic criterion is flat where activations are small (phi'' ~ a), so forces are only
    # as well determined as the KKT conditions: check those, and the objective against Clarabel.
    frame = sparse_chair_frame(40, seed=2)
    fast, ref = solve(frame, "cubic", "fast"), solve(frame, "cubic", "clarabel")
    assert fast.status == ref.status == "optimal"
    assert abs(fast.objective - ref.objective) <= 1e-6 * ref.objective
    f, N = fast.forces, frame.strength
    a = f / N
    z = 3.0 * np.sign(a) * a**2 / N - frame.C.rmatvec(fast.multipliers)
    at_lo, at_hi = f <= frame.lower + 1e-9 * N, f >= frame.upper - 1e-9 * N
    viol = np.where(at_lo, np.minimum(z, 0.0), np.where(at_hi, np.maximum(z, 0.0), z))
    assert np.max(np.abs(viol) * N) <= 1e-6  # in units of activation^2
    assert np.max(np.abs(frame.C.matvec(f) - frame.d)) <= 1e-8 * np.max(np.abs(frame.d))
