"""Infeasible frames, residual actuators, warm starts, and problem assembly errors."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from exo_core.qp.factored import FactoredMatrix, MatrixBlock
from exo_core.qp.synthetic_chair import sparse_chair_frame, synthetic_chair_frames
from exo_core.estimation.recruitment import ColumnBlock, ProblemBuildError, build_problem, residual_block, solve


def _block(kind, C, strength):
    C, strength = np.asarray(C, float), np.asarray(strength, float)
    return ColumnBlock(kind, FactoredMatrix(C.shape[0], (MatrixBlock(None, C),)), strength,
                       np.zeros_like(strength), strength.copy(), tuple(f"{kind}{i}" for i in range(len(strength))))


def _out_of_reach():
    # Two joints, three muscles; joint 1 needs 500 N m but its muscles give at most 0.05 * 3000.
    C = np.array([[0.05, 0.04, 0.0], [0.0, 0.03, -0.04]])
    return build_problem(np.array([500.0, 10.0]), [_block("muscle", C, [3000.0, 2000.0, 1500.0])]), C


@pytest.mark.parametrize("backend", ["fast", "clarabel", "osqp"])
@pytest.mark.parametrize("criterion", ["quadratic", "cubic"])
def test_out_of_reach_is_reported_not_raised(backend, criterion):
    problem, C = _out_of_reach()
    result = solve(problem, criterion, backend)
    assert result.status == "infeasible"
    best = lsq_linear(C, problem.d, bounds=(problem.lower, problem.upper))
    assert result.equality_residual == pytest.approx(np.max(np.abs(C @ best.x - problem.d)), rel=1e-6)
    assert np.all(result.forces >= problem.lower) and np.all(result.forces <= problem.upper)


def test_residuals_keep_the_pelvis_rows_feasible():
    # A free-floating body pushed by a muscle-free load: only the pelvis residuals can balance it.
    J = np.eye(6)
    d = np.array([-3.0, 0.0, 2.0, 0.0, 0.5, 0.0])  # the most used residual pushes negatively
    problem = build_problem(d, [residual_block(J)])
    result = solve(problem)
    assert result.status == "optimal"
    np.testing.assert_allclose(result.forces, d, atol=1e-9)  # the only way to balance d
    assert result.residual_use == pytest.approx(max(3.0 / 5.0, 2.0 / 5.0, 0.5 / 2.0))  # |activation|


def test_chair_uses_little_residual():
    frame = synthetic_chair_frames(1)[0]
    result = solve(frame, "cubic")
    assert result.status == "optimal"
    residual = frame.spans["residual"]
    strength = frame.strength[residual]
    # The residuals carry a small part of the load: < 2 % of body weight as force.
    assert np.max(np.abs(result.forces[residual][:3])) < 0.02 * frame.d[2]
    assert result.residual_use == pytest.approx(np.max(np.abs(result.forces[residual]) / strength))


def test_warm_start_gives_the_same_answer_in_fewer_steps():
    frames = synthetic_chair_frames(3)
    previous = solve(frames[1])
    cold, warm = solve(frames[2]), solve(frames[2], warm_start=previous)
    assert cold.status == warm.status == "optimal"
    assert warm.objective == pytest.approx(cold.objective, rel=1e-9)
    np.testing.assert_allclose(warm.forces, cold.forces, atol=1e-6 * np.max(frames[2].strength))
    assert warm.iterations < cold.iterations


def test_cubic_warm_start_lands_on_the_same_optimum():
    frames = synthetic_chair_frames(3)
    previous = solve(frames[1], "cubic")
    cold, warm = solve(frames[2], "cubic"), solve(frames[2], "cubic", warm_start=previous)
    assert cold.status == warm.status == "optimal"
    assert warm.objective == pytest.approx(cold.objective, rel=1e-8)
    assert warm.qp_iterations < cold.qp_iterations


def test_warm_start_of_another_model_is_ignored():
    frame = sparse_chair_frame(20)
    result = solve(frame, warm_start=np.ones(frame.shape[0] + 3))
    assert result.status == "optimal"


def test_build_problem_rejects_mismatched_pieces():
    with pytest.raises(ProblemBuildError, match="rows"):
        build_problem(np.zeros(3), [_block("muscle", np.ones((2, 2)), [1.0, 1.0])])
    with pytest.raises(ProblemBuildError, match="strengths"):
        build_problem(np.zeros(2), [_block("muscle", np.ones((2, 2)), [1.0, 0.0])])
    with pytest.raises(ProblemBuildError, match="adjacent"):
        b = _block("muscle", np.ones((2, 1)), [1.0])
        build_problem(np.zeros(2), [b, _block("torque", np.ones((2, 1)), [1.0]), b])


def test_unknown_criterion_or_backend_is_a_typed_error():
    from exo_core.estimation.recruitment import UnknownOptionError

    problem = build_problem(np.array([1.0]), [_block("muscle", np.ones((1, 2)), [2.0, 2.0])])
    with pytest.raises(UnknownOptionError) as err:
        solve(problem, criterion="quartic")
    assert err.value.option == "criterion"
    with pytest.raises(UnknownOptionError):
        solve(problem, backend="gurobi")


def test_sqp_step_failure_reports_the_residual_of_the_forces_it_returns():
    from exo_core.qp.diagonal_qp import QPSolution
    from exo_core.qp.dual_newton import solve_dual_newton
    from exo_core.qp.sqp import PolynomialCriterion, solve_polynomial_sqp

    frame = sparse_chair_frame(20, seed=1)
    calls = []

    def second_step_fails(qp, lam0):
        calls.append(1)
        sol = solve_dual_newton(qp, lam0)
        if len(calls) == 2:  # a step QP that gives up far from C x = d
            return QPSolution(sol.x + 1e3, sol.multipliers, "max_iterations", 5, 1e9)
        return sol

    result = solve_polynomial_sqp(PolynomialCriterion(frame.strength, 3), frame.C, frame.d, frame.lower,
                                  frame.upper, second_step_fails)
    assert result.status == "max_iterations"
    assert result.equality_residual == pytest.approx(np.max(np.abs(frame.C.matvec(result.x) - frame.d)))
    assert result.equality_residual < 1e-6 * np.max(np.abs(frame.d))  # the last good iterate
