"""Every back-end solves the same recruitment QP: agreement with Clarabel, KKT, analytic cases."""

import numpy as np
import pytest

from exo_core.qp.diagonal_qp import kkt_residuals
from exo_core.qp.factored import FactoredMatrix, MatrixBlock
from exo_core.qp.synthetic_chair import sparse_chair_frame, synthetic_chair_frames
from exo_core.estimation.recruitment import ColumnBlock, build_problem, quadratic_qp, solve

BACKENDS = ("fast", "proxsuite", "osqp")


@pytest.fixture(scope="module")
def small_frame():
    # 60 loaded cells per pad: ~900 actuators, the chair's structure at a size ProxSuite takes.
    return sparse_chair_frame(60, seed=1)


@pytest.fixture(scope="module")
def clarabel_small(small_frame):
    return solve(small_frame, "quadratic", "clarabel")


def _dense_block(kind, C, strength, lower=None):
    strength = np.asarray(strength, float)
    lower = np.zeros_like(strength) if lower is None else np.asarray(lower, float)
    labels = tuple(f"{kind}{i}" for i in range(len(strength)))
    return ColumnBlock(kind, FactoredMatrix(C.shape[0], (MatrixBlock(None, np.asarray(C, float)),)),
                       strength, lower, strength.copy(), labels)


@pytest.mark.parametrize("backend", BACKENDS)
def test_backends_agree_with_clarabel(small_frame, clarabel_small, backend):
    assert clarabel_small.status == "optimal"
    result = solve(small_frame, "quadratic", backend)
    assert result.status == "optimal"
    assert abs(result.objective - clarabel_small.objective) <= 1e-6 * clarabel_small.objective
    assert np.max(np.abs(result.forces - clarabel_small.forces) / small_frame.strength) <= 1e-4


@pytest.mark.parametrize("backend", ("clarabel", "osqp", "proxsuite"))
def test_reference_multipliers_are_in_the_fast_paths_sign(small_frame, backend):
    # They warm-start the next frame, so with the wrong sign C^T lam would point away from the optimum.
    result = solve(small_frame, "quadratic", backend)
    kkt = kkt_residuals(quadratic_qp(small_frame), result.forces, result.multipliers, inside_tol=1e-6)
    assert kkt.stationarity <= 1e-6 and kkt.complementarity <= 1e-6


def test_fast_kkt_on_the_chair(small_frame):
    result = solve(small_frame, "quadratic", "fast")
    qp = quadratic_qp(small_frame)
    kkt = kkt_residuals(qp, result.forces, result.multipliers, inside_tol=1e-12)
    scale = np.max(np.abs(small_frame.d))
    assert kkt.primal <= 1e-8 * scale
    assert kkt.bounds == 0.0
    assert kkt.stationarity <= 1e-12 and kkt.complementarity <= 1e-12


def test_full_grid_frame_matches_clarabel():
    frame = synthetic_chair_frames(1)[0]
    assert frame.shape[1] > 6000  # both pads, ~75 % of the 40 x 20 cells, 5 actuators each
    fast, ref = solve(frame, "quadratic", "fast"), solve(frame, "quadratic", "clarabel")
    assert fast.status == ref.status == "optimal"
    assert abs(fast.objective - ref.objective) <= 1e-6 * ref.objective
    assert np.max(np.abs(fast.forces - ref.forces) / frame.strength) <= 1e-4


@pytest.mark.parametrize("backend", ("fast", "clarabel", "osqp", "proxsuite"))
def test_two_actuators_with_a_bound_active(backend):
    # f1 + 0.1 f2 = 2.8, N = (2, 10). Along the constraint the criterion is f1^2/4 + (2.8 - f1)^2,
    # minimal at f1 = 2.24 > N1: so f1 = N1 = 2, f2 = 8, criterion 1 + 0.64.
    problem = build_problem(np.array([2.8]), [_dense_block("muscle", np.array([[1.0, 0.1]]), [2.0, 10.0])])
    result = solve(problem, "quadratic", backend)
    np.testing.assert_allclose(result.forces, [2.0, 8.0], atol=1e-6)
    assert result.objective == pytest.approx(1.64, rel=1e-7)


@pytest.mark.parametrize("backend", ("fast", "clarabel"))
def test_interior_optimum_has_the_closed_form(backend):
    # With no bound active, min sum (f/N)^2 s.t. C f = d has f = D C^T (C D C^T)^-1 d, D = diag(N^2).
    rng = np.random.default_rng(3)
    C = rng.uniform(0.5, 1.5, size=(2, 8))
    N = rng.uniform(50.0, 100.0, size=8)
    d = C @ (0.3 * N)
    D = N**2
    expected = D * (C.T @ np.linalg.solve((C * D) @ C.T, d))
    assert np.all((expected > 0) & (expected < N))  # the case is interior, as claimed
    result = solve(build_problem(d, [_dense_block("muscle", C, N)]), "quadratic", backend)
    np.testing.assert_allclose(result.forces, expected, rtol=1e-7)


@pytest.mark.parametrize("seed", range(5))
def test_random_postures_and_footprints_match_clarabel(seed):
    rng = np.random.default_rng(seed)
    frame = sparse_chair_frame(int(rng.integers(30, 200)), seed=seed, sway=float(rng.uniform(-0.15, 0.15)))
    fast, ref = solve(frame, "quadratic", "fast"), solve(frame, "quadratic", "clarabel")
    assert fast.status == ref.status == "optimal"
    assert abs(fast.objective - ref.objective) <= 1e-6 * ref.objective
    assert np.max(np.abs(fast.forces - ref.forces) / frame.strength) <= 1e-4
