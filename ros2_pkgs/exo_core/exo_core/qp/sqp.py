"""Polynomial criterion sum_i |x_i / N_i|^p (AnyBody's polynomial recruitment, seed 000: p = 3)
by sequential QP, every step a `DiagonalQP` solved by whichever back-end is given.

Step k: expand the separable criterion to second order about a linearisation point y,
    phi_i(x) ~ phi_i(y) + phi_i'(y)(x - y) + 1/2 c_i (x - y)^2,   c_i = max(phi_i''(y), floor_i),
i.e. the QP h = c, g = phi'(y) - c y, with the recruitment's own rows and box. Its solution xq is
feasible, so the segment from a feasible iterate to xq stays feasible and the criterion (convex)
is minimised along it exactly. At a fixed point xq = y the QP's KKT conditions are those of the
polynomial problem (phi'(x) = C^T lam + z), whatever the curvature floor; the floor only keeps
h > 0 where phi'' vanishes (p > 2 at x = 0).

Warm start: y may be infeasible, e.g. the polynomial dual map x(lam) of the previous frame's
multipliers; the first QP then lands on a feasible point, taken as the first iterate.
"""

from dataclasses import dataclass
from typing import Callable

import numpy as np

from exo_core.qp.diagonal_qp import DiagonalQP, QPSolution, QPStatus
from exo_core.qp.factored import FactoredMatrix

QPSolver = Callable[[DiagonalQP, np.ndarray | None], QPSolution]


def _abs_pow(a: np.ndarray, k: float) -> np.ndarray:
    """|a|^k; small integer k by multiplication (np.power with a float exponent is ~10x slower,
    and the line search evaluates this a dozen times per SQP step)."""
    if k == 0:
        return np.ones_like(a)
    if k == 1:
        return np.abs(a)
    if k == 2:
        return a * a
    return np.abs(a) ** k


@dataclass(frozen=True)
class PolynomialCriterion:
    strength: np.ndarray  # N_i > 0
    power: float  # p >= 2

    def value(self, x: np.ndarray) -> float:
        return self.value_at(x / self.strength)

    def value_at(self, activations: np.ndarray) -> float:
        """sum |a_i|^p of the activations a = x / N (p = 2: one dot product, no temporaries)."""
        a = activations
        if self.power == 2:
            return float(a @ a)
        return float(np.sum(_abs_pow(a, self.power - 1) * np.abs(a)))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        a = x / self.strength
        return self.power * a * _abs_pow(a, self.power - 2) / self.strength

    def curvature(self, x: np.ndarray) -> np.ndarray:
        a = x / self.strength
        return self.power * (self.power - 1) * _abs_pow(a, self.power - 2) / self.strength**2

    def dual_map(self, s: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """argmin over the box of phi_i(x) - s_i x: the x a multiplier vector asks for."""
        q = 1.0 / (self.power - 1.0)
        root = np.sqrt(np.abs(s) / self.power) if q == 0.5 else (np.abs(s) / self.power) ** q
        x = np.sign(s) * self.strength ** (self.power * q) * root
        return np.clip(x, lower, upper)


@dataclass(frozen=True)
class SQPOptions:
    tol: float = 1e-9  # stop when max |xq - x| / N <= tol ...
    decrease_tol: float = 1e-13  # ... or the step's predicted decrease <= this * criterion
    max_iterations: int = 60
    floor_activation: float = 1e-4  # curvature floor: phi'' at this activation


@dataclass(frozen=True)
class SQPSolution:
    x: np.ndarray
    multipliers: np.ndarray
    status: QPStatus
    iterations: int  # SQP steps
    qp_iterations: int  # summed over the QP solves
    equality_residual: float


def _step_qp(crit: PolynomialCriterion, y, C, d, lower, upper, floor) -> DiagonalQP:
    c = np.maximum(crit.curvature(y), floor)
    return DiagonalQP(c, crit.gradient(y) - c * y, C, d, lower, upper)


def _exact_line_search(crit: PolynomialCriterion, x: np.ndarray, step: np.ndarray) -> float:
    """argmin over [0, 1] of the convex F(a) = phi(x + a step): safeguarded Newton on F'."""
    def slope(a: float) -> tuple[float, float]:
        y = x + a * step
        return float(crit.gradient(y) @ step), float(crit.curvature(y) @ (step * step))

    lo, hi = 0.0, 1.0
    if slope(1.0)[0] <= 0.0:
        return 1.0
    a = 1.0
    for _ in range(60):
        f1, f2 = slope(a)
        if f1 > 0.0:
            hi = a
        else:
            lo = a
        newton = a - f1 / f2 if f2 > 0.0 else -1.0
        a = newton if lo < newton < hi else 0.5 * (lo + hi)
        if hi - lo <= 1e-14:
            break
    return a


def solve_polynomial_sqp(
    crit: PolynomialCriterion,
    C: FactoredMatrix,
    d: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    qp_solver: QPSolver,
    lam0: np.ndarray | None = None,
    options: SQPOptions = SQPOptions(),
) -> SQPSolution:
    floor = crit.curvature(options.floor_activation * crit.strength)
    y = np.zeros(C.shape[1]) if lam0 is None else crit.dual_map(C.rmatvec(lam0), lower, upper)
    sol = qp_solver(_step_qp(crit, y, C, d, lower, upper, floor), lam0)
    total = sol.iterations
    if sol.status != "optimal":
        return SQPSolution(sol.x, sol.multipliers, sol.status, 1, total, sol.equality_residual)
    x, lam = sol.x, sol.multipliers
    for k in range(1, options.max_iterations + 1):
        sol = qp_solver(_step_qp(crit, x, C, d, lower, upper, floor), lam)
        total += sol.iterations
        if sol.status != "optimal":
            # Report the last good iterate with its own residual, not the failed QP's point's.
            return SQPSolution(x, lam, sol.status, k, total, _residual(C, x, d))
        step = sol.x - x
        lam = sol.multipliers
        # The QP is solved to ~1e-10 of |d|, so steps stall at that noise level: stop as well
        # when the step can no longer lower the criterion measurably.
        small = float(np.max(np.abs(step) / crit.strength, initial=0.0)) <= options.tol
        flat = -float(crit.gradient(x) @ step) <= options.decrease_tol * max(crit.value(x), 1e-300)
        if small or flat:
            return SQPSolution(sol.x, lam, "optimal", k, total, sol.equality_residual)
        x = x + _exact_line_search(crit, x, step) * step
    return SQPSolution(x, lam, "max_iterations", options.max_iterations, total, _residual(C, x, d))


def _residual(C: FactoredMatrix, x: np.ndarray, d: np.ndarray) -> float:
    return float(np.max(np.abs(C.matvec(x) - d), initial=0.0))
