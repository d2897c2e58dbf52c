"""Structure-exploiting solver of `DiagonalQP`: semismooth Newton on the m-dimensional dual.

With a diagonal Hessian, the Lagrangian separates: for multipliers lam (s = C^T lam) the
minimising x is x_i(lam) = clip((s_i - g_i) / h_i, l_i, u_i). The dual function
theta(lam) = d . lam + sum_i [1/2 h_i x_i^2 + (g_i - s_i) x_i] is concave, piecewise quadratic
and C^1, with gradient d - C x(lam) and generalised Hessian -C_F diag(1/h_F) C_F^T on the free
set F. So a recruitment frame with ~6,000 actuators is an m ~ 30 problem: each Newton step costs
one C^T product and one m x m solve, and once the free set is right the step is exact.

Globalised by an exact line search on theta (from its slope). A small Levenberg term, relative
to each row's curvature, keeps the system solvable while a row has no free actuator. Every iterate satisfies
stationarity and the bounds exactly; only C x = d is approached, so the stop test is on
|C x - d|. The Hessian's per-block grams are updated with the columns whose free status changed
instead of being rebuilt: late iterations change few columns.
"""

from dataclasses import dataclass

import numpy as np

from exo_core.qp.diagonal_qp import DiagonalQP, QPSolution
from exo_core.qp.infeasible import closest_reachable, proves_infeasible


@dataclass(frozen=True)
class DualNewtonOptions:
    tol_rel: float = 1e-10  # stop when max|C x - d| <= tol_rel * (1 + max|d|)
    max_iterations: int = 100
    max_backtracks: int = 60  # regula-falsi steps of the line search
    ridge_rel: float = 1e-10  # Levenberg term relative to each row's curvature
    rebuild_fraction: float = 0.1  # rebuild the grams when more columns than this change


def _primal(qp: DiagonalQP, inv_h: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x(lam) for s = C^T lam, and the unclipped minimiser z."""
    z = (s - qp.g) * inv_h
    return np.clip(z, qp.lower, qp.upper), z


class _Curvature:
    """C diag(w) C^T for the weights w = 1/h on the free set, kept up to date incrementally."""

    def __init__(self, qp: DiagonalQP, inv_h: np.ndarray, options: DualNewtonOptions) -> None:
        self.qp, self.inv_h, self.options = qp, inv_h, options
        self.sqrt_inv_h = np.sqrt(inv_h)
        self.w: np.ndarray | None = None
        self.grams: list[np.ndarray] = []

    def matrix(self, z: np.ndarray) -> np.ndarray:
        # Coordinates exactly on a kink count as free: that Clarke element makes the first step
        # from lam = 0 (all x at 0) a real Newton step instead of a singular one.
        free = (z >= self.qp.lower) & (z <= self.qp.upper)
        w = np.where(free, self.inv_h, 0.0)
        changed = None if self.w is None else np.flatnonzero(w != self.w)
        if changed is None or changed.size > self.options.rebuild_fraction * w.size:
            self.grams = self.qp.C.block_grams(np.where(free, self.sqrt_inv_h, 0.0))
        elif changed.size:
            self.qp.C.update_block_grams(self.grams, changed, w[changed] - self.w[changed])
        self.w = w
        return self.qp.C.assemble_gram(self.grams)


def _newton_direction(M: np.ndarray, r: np.ndarray, ridge_rel: float) -> np.ndarray:
    diag = np.diag(M).copy()
    level = max(float(diag.mean()), 1e-300)
    M.flat[:: M.shape[0] + 1] += ridge_rel * diag + 1e-14 * level
    try:
        return np.linalg.solve(M, r)
    except np.linalg.LinAlgError:
        return r / level


def solve_dual_newton(
    qp: DiagonalQP, lam0: np.ndarray | None = None, options: DualNewtonOptions = DualNewtonOptions()
) -> QPSolution:
    inv_h = 1.0 / qp.h
    tol = options.tol_rel * (1.0 + float(np.max(np.abs(qp.d), initial=0.0)))
    lam = np.zeros(qp.m) if lam0 is None else np.array(lam0, dtype=float)
    s = qp.C.rmatvec(lam)
    x, z = _primal(qp, inv_h, s)
    curvature = _Curvature(qp, inv_h, options)
    for it in range(options.max_iterations):
        r = qp.d - qp.C.matvec(x)
        r_max = float(np.abs(r).max()) if r.size else 0.0
        if r_max <= tol:
            return QPSolution(x, lam, "optimal", it, r_max)
        delta = _newton_direction(curvature.matrix(z), r, options.ridge_rel)
        t = qp.C.rmatvec(delta)
        # Only an infeasible d makes the dual unbounded, and then the Newton direction soon
        # becomes a certificate; checking it costs three n-vector operations.
        if proves_infeasible(qp, delta, t):
            return _infeasible(qp, lam, it + 1)
        alpha, x, z = _line_search(qp, inv_h, s, delta, t, float(r @ delta), options)
        lam = lam + alpha * delta
        s = s + alpha * t
    if proves_infeasible(qp, lam):
        return _infeasible(qp, lam, options.max_iterations)
    r_max = float(np.max(np.abs(qp.d - qp.C.matvec(x)), initial=0.0))
    return QPSolution(x, lam, "max_iterations", options.max_iterations, r_max)


def _line_search(qp, inv_h, s, delta, t, slope0: float, options: DualNewtonOptions):
    """Exact maximisation of theta along lam + alpha delta, alpha in (0, 1].

    theta's slope along the ray, g(alpha) = delta . d - t . x(alpha), is non-increasing and
    piecewise linear, so the maximiser is found from slopes alone (Illinois regula falsi), free
    of the rounding that makes comparisons of theta values unreliable when the curvatures h span
    ten decades (the cubic criterion's SQP steps). The full step is taken whenever it does not
    overshoot.
    """
    d_delta = float(qp.d @ delta)

    def at(alpha: float):
        x, z = _primal(qp, inv_h, s + alpha * t)
        return x, z, d_delta - float(t @ x)

    x, z, g = at(1.0)
    if g >= 0.0:
        return 1.0, x, z
    lo, g_lo, hi, g_hi = 0.0, slope0, 1.0, g
    alpha, kept = 1.0, 0
    for _ in range(options.max_backtracks):
        alpha = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        x, z, g = at(alpha)
        if abs(g) <= 1e-12 * slope0 or hi - lo <= 1e-15:
            break
        if g > 0.0:
            lo, g_lo = alpha, g
            kept = kept + 1 if kept >= 0 else 1
            if kept >= 2:
                g_hi *= 0.5  # Illinois: the same end kept twice, halve the other's weight
        else:
            hi, g_hi = alpha, g
            kept = kept - 1 if kept <= 0 else -1
            if kept <= -2:
                g_lo *= 0.5
    return alpha, x, z


def _infeasible(qp: DiagonalQP, lam: np.ndarray, iterations: int) -> QPSolution:
    x = closest_reachable(qp)
    r = float(np.max(np.abs(qp.C.matvec(x) - qp.d)))
    return QPSolution(x, lam, "infeasible", iterations, r)
