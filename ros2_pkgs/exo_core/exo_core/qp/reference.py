"""General-purpose QP solvers on the full `DiagonalQP`: the references the fast path is checked
against, and the fallback for problems the dual method does not cover.

`qpsolvers` back-ends (Clarabel, OSQP, ProxQP) receive the problem as qpsolvers.Problem with a
sparse diagonal P and box bounds; `proxsuite_dense` calls ProxSuite directly with its native box
constraints and diagonal-Hessian mode, the most favourable dense formulation it offers.
Multipliers are returned in the sign of `diagonal_qp` (qpsolvers' y is -lam).

The first-order / proximal back-ends (OSQP, ProxSuite) get the problem in scaled variables
y = x sqrt(h) (for the recruitment: the activations up to a constant), so their Hessian is the
identity: strengths from 2 N m to 6 kN otherwise spread h over eight decades, OSQP stalls at a
visibly worse objective and ProxSuite takes 12x longer (900-actuator test frame). Clarabel gets
the problem as it is: scaled, it ends "AlmostSolved" on the SQP steps of the cubic criterion.
"""

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import proxsuite
import qpsolvers
import scipy.sparse as sp

from exo_core.qp.diagonal_qp import DiagonalQP, QPSolution
from exo_core.qp.infeasible import closest_reachable


@dataclass(frozen=True)
class ReferenceTolerances:
    """Tight settings so that the references agree to well below the 1e-6 objective test."""

    clarabel: dict = field(default_factory=lambda: {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10})
    osqp: dict = field(
        default_factory=lambda: {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 200000}
    )
    proxqp: dict = field(default_factory=lambda: {"eps_abs": 1e-9, "eps_rel": 0.0})


TOLERANCES = ReferenceTolerances()


def _finish(qp: DiagonalQP, x: np.ndarray | None, lam: np.ndarray | None, iterations: int) -> QPSolution:
    if x is None or not np.all(np.isfinite(x)):
        return _failed(qp, iterations)
    residual = float(np.max(np.abs(qp.C.matvec(x) - qp.d), initial=0.0))
    lam = np.zeros(qp.m) if lam is None else lam
    return QPSolution(x, lam, "optimal", iterations, residual)


def _failed(qp: DiagonalQP, iterations: int) -> QPSolution:
    """No solution: "infeasible" with the closest reachable point if d is out of reach, else
    "solver_failed"."""
    x = closest_reachable(qp)
    residual = float(np.max(np.abs(qp.C.matvec(x) - qp.d), initial=0.0))
    reachable = residual <= 1e-7 * (1.0 + float(np.max(np.abs(qp.d), initial=0.0)))
    return QPSolution(x, np.zeros(qp.m), "solver_failed" if reachable else "infeasible", iterations, residual)


@dataclass(frozen=True)
class _Scaled:
    """The QP in y = x / sigma, sigma = 1 / sqrt(h): Hessian I, A = C diag(sigma)."""

    sigma: np.ndarray
    g: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def _scaled(qp: DiagonalQP, scale: bool = True) -> _Scaled:
    sigma = 1.0 / np.sqrt(qp.h) if scale else np.ones(qp.n)
    return _Scaled(sigma, qp.g * sigma, qp.C.dense() * sigma, qp.lower / sigma, qp.upper / sigma)


def solve_qpsolvers(qp: DiagonalQP, solver: str, settings: dict | None = None) -> QPSolution:
    """qpsolvers back-end `solver`; `settings` replaces the tight default tolerances."""
    sc = _scaled(qp, scale=solver != "clarabel")
    problem = qpsolvers.Problem(
        P=sp.diags(qp.h * sc.sigma**2, format="csc"), q=sc.g, A=sp.csc_matrix(sc.A), b=qp.d, lb=sc.lower, ub=sc.upper
    )
    settings = getattr(TOLERANCES, solver, {}) if settings is None else settings
    solution = qpsolvers.solve_problem(problem, solver=solver, **settings)
    if not solution.found:
        return _finish(qp, None, None, 0)
    lam = None if solution.y is None else -np.asarray(solution.y)
    return _finish(qp, sc.sigma * np.asarray(solution.x), lam, _iterations(solution))


def _iterations(solution) -> int:
    extras = solution.extras or {}
    info = extras.get("info")
    return int(getattr(info, "iter", 0) or getattr(info, "iterations", 0) or extras.get("iterations", 0) or 0)


def solve_proxsuite_dense(qp: DiagonalQP, scale: bool = True, tolerances: bool = True) -> QPSolution:
    """ProxSuite dense back-end: diagonal Hessian, equality rows, native box constraints.
    scale=False, tolerances=False is the naive call: the QP as given, ProxSuite's defaults."""
    solver = proxsuite.proxqp.dense.QP(
        qp.n, qp.m, 0, True, proxsuite.proxqp.dense.HessianType.Diagonal
    )
    _proxsuite_tolerances(solver, tolerances)
    sc = _scaled(qp, scale)
    solver.init(np.diag(qp.h * sc.sigma**2), sc.g, sc.A, qp.d, None, None, None, sc.lower, sc.upper)
    solver.solve()
    return _proxsuite_solution(qp, solver, sc)


def solve_proxsuite_sparse(qp: DiagonalQP, scale: bool = True, tolerances: bool = True) -> QPSolution:
    """ProxSuite sparse back-end; the box enters as the inequality block I x in [l, u]."""
    solver = proxsuite.proxqp.sparse.QP(qp.n, qp.m, qp.n)
    _proxsuite_tolerances(solver, tolerances)
    sc = _scaled(qp, scale)
    eye = sp.identity(qp.n, format="csc")
    solver.init(sp.diags(qp.h * sc.sigma**2, format="csc"), sc.g, sp.csc_matrix(sc.A), qp.d, eye, sc.lower, sc.upper)
    solver.solve()
    return _proxsuite_solution(qp, solver, sc)


def _proxsuite_tolerances(solver, tight: bool) -> None:
    if tight:
        solver.settings.eps_abs = TOLERANCES.proxqp["eps_abs"]
        solver.settings.eps_rel = TOLERANCES.proxqp["eps_rel"]


def _proxsuite_solution(qp: DiagonalQP, solver, sc: _Scaled) -> QPSolution:
    """Back to the unscaled variables; ProxSuite's Lagrangian adds +y^T (A x - b): lam = -y."""
    found = solver.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    x = sc.sigma * np.array(solver.results.x) if found else None
    return _finish(qp, x, -np.array(solver.results.y), int(solver.results.info.iter))


REFERENCE_BACKENDS: dict[str, Callable[[DiagonalQP], QPSolution]] = {
    "clarabel": lambda qp: solve_qpsolvers(qp, "clarabel"),
    "osqp": lambda qp: solve_qpsolvers(qp, "osqp"),
    "proxsuite": solve_proxsuite_dense,
    "proxsuite_sparse": solve_proxsuite_sparse,
}
