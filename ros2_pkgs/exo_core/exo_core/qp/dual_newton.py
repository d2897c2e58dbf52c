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

Warm start from the previous frame (`_start`): its bound pattern gives one Newton step on the
free set it implies (exact when the free set is still right), kept if it leaves a smaller
residual than a cold start; its final grams seed this frame's for the blocks
whose right factor (a device's constant actuator wrenches) is the same array. On the demo
recording's chair frames (measured mode, legs on their feet) this takes 3 Newton steps a frame
(median) where the multipliers alone took 7 and a cold start 5 (`exo bench qp`).
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg.lapack import dposv

from exo_core.qp.diagonal_qp import DiagonalQP, QPSolution
from exo_core.qp.factored import GramSeed
from exo_core.qp.infeasible import CERTIFICATE_RTOL, closest_reachable, proves_infeasible


@dataclass(frozen=True)
class DualNewtonOptions:
    tol_rel: float = 1e-10  # stop when max|C x - d| <= tol_rel * (1 + max|d|)
    max_iterations: int = 100
    max_backtracks: int = 60  # regula-falsi steps of the line search
    ridge_rel: float = 1e-10  # Levenberg term relative to each row's curvature
    # Rebuild the grams when more columns than this fraction change, else update them. An update
    # with c changed columns of a seat's 10 x 4,000 right factor costs ~100 c multiply-adds, a
    # rebuild ~440,000, so updating pays up to most of the block; the chair frames' Newton steps
    # change 10-45 % of the seat columns. Measured (warm pass over the demo recording's frames,
    # same process, interleaved, thread CPU, 10 passes each): median of the full-grid frames'
    # medians 2.59 ms at 0.1, 2.41 ms at 0.5. The solution does not depend on it (the stop test
    # is on |C x - d| with C itself, never on the grams).
    rebuild_fraction: float = 0.5


# A step that leaves more than this fraction of the residual counts as stalled: feasible frames
# converge by ~50x per step, an infeasible d's residual levels off at its distance.
STALL_RATIO = 0.5


class _Primal:
    """x(lam) = clip(z, l, u), z = (s - g) / h, for s = C^T lam: the map every iterate and
    line-search point goes through, so it avoids np.clip's dispatch and a zero g."""

    def __init__(self, qp: DiagonalQP, inv_h: np.ndarray) -> None:
        self.qp, self.inv_h = qp, inv_h
        self.shift = qp.g * inv_h if np.any(qp.g) else None

    def __call__(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = s * self.inv_h
        if self.shift is not None:
            z -= self.shift
        x = np.maximum(z, self.qp.lower)
        np.minimum(x, self.qp.upper, out=x)
        return x, z


class _Curvature:
    """C diag(w) C^T for the weights w = 1/h on the free set, kept up to date incrementally."""

    def __init__(self, qp: DiagonalQP, inv_h: np.ndarray, options: DualNewtonOptions,
                 seed: GramSeed | None = None) -> None:
        self.qp, self.inv_h, self.options, self.seed = qp, inv_h, options, seed
        self.free: np.ndarray | None = None
        self.grams: list[np.ndarray] = []

    @cached_property
    def sqrt_inv_h(self) -> np.ndarray:
        """sqrt(1/h), for grams built from scratch (a seeded frame mostly never needs it)."""
        return np.sqrt(self.inv_h)

    def build(self, free: np.ndarray) -> None:
        """The grams of free set `free`, from the seed (a previous solve's) where it applies."""
        if self.seed is None:
            self.grams = self.qp.C.block_grams(np.where(free, self.sqrt_inv_h, 0.0))
        else:
            self.grams = self.qp.C.reseed_block_grams(np.where(free, self.inv_h, 0.0), self.seed,
                                                      self.options.rebuild_fraction)
        self.free = free

    def snapshot(self) -> GramSeed | None:
        """The current grams as a seed for the next QP (None before any was built)."""
        if self.free is None:
            return None
        return self.qp.C.gram_seed(np.where(self.free, self.inv_h, 0.0), self.grams)

    def matrix(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        # Free = unclipped (x == z). Coordinates exactly on a kink count as free: that Clarke
        # element makes the first step from lam = 0 (all x at 0) a real Newton step instead of
        # a singular one.
        free = x == z
        changed = None if self.free is None else np.flatnonzero(free != self.free)
        if changed is None:
            self.build(free)
        elif changed.size > self.options.rebuild_fraction * free.size:
            self.grams = self.qp.C.block_grams(np.where(free, self.sqrt_inv_h, 0.0))
        elif changed.size:
            dw = self.inv_h[changed]
            self.qp.C.update_block_grams(self.grams, changed, np.where(free[changed], dw, -dw))
        self.free = free
        return self.qp.C.assemble_gram(self.grams)

    def forget(self) -> None:
        """Drop the grams: the next `matrix` rebuilds them (after a rejected trial free set)."""
        self.free, self.grams = None, []


def _newton_direction(M: np.ndarray, r: np.ndarray, ridge_rel: float) -> np.ndarray:
    """Solve (M + ridge) delta = r. M is a positive semidefinite gram, positive definite once
    ridged: LAPACK's Cholesky solve (dposv) directly, a quarter of np.linalg.solve's overhead on
    an m ~ 30 system; LU if rounding left it indefinite."""
    diag = M.reshape(-1)[:: M.shape[0] + 1]  # a view: the ridge goes on in place
    level = max(float(diag.sum()) / diag.size, 1e-300)
    diag *= 1.0 + ridge_rel
    diag += 1e-14 * level
    _, delta, info = dposv(M, r)
    if info == 0:
        return delta
    try:
        return np.linalg.solve(M, r)
    except np.linalg.LinAlgError:
        return r / level


def solve_dual_newton(
    qp: DiagonalQP, lam0: np.ndarray | None = None, options: DualNewtonOptions = DualNewtonOptions(),
    pattern0: np.ndarray | None = None, seed: GramSeed | None = None,
) -> QPSolution:
    """Solve `qp` from the multipliers lam0 (zero if None); pattern0: a previous solution's bound
    pattern to start from (see `_start`); seed: a previous solution's grams (`QPSolution.seed`),
    reused for the blocks whose right factors are the same arrays."""
    inv_h = 1.0 / qp.h
    tol = options.tol_rel * (1.0 + float(np.max(np.abs(qp.d), initial=0.0)))
    primal = _Primal(qp, inv_h)
    curvature = _Curvature(qp, inv_h, options, seed)
    lam, s, x, z, r = _start(qp, primal, curvature, lam0, pattern0, options)
    r_prev = np.inf
    for it in range(options.max_iterations):
        if it:
            r = qp.d - qp.C.matvec(x)
        r_max = float(np.abs(r).max()) if r.size else 0.0
        if r_max <= tol:
            return QPSolution(x, lam, "optimal", it, r_max, curvature.snapshot())
        stalled, r_prev = r_max > STALL_RATIO * r_prev, r_max
        delta = _newton_direction(curvature.matrix(x, z), r, options.ridge_rel)
        t = qp.C.rmatvec(delta)
        d_delta = float(qp.d @ delta)
        s_full = s + t
        x_full, z_full = primal(s_full)
        slope_full = d_delta - float(t @ x_full)
        # Only an infeasible d makes the dual unbounded: the residual then stalls at d's
        # distance from the reachable set and the Newton direction soon becomes a certificate.
        # So the test (n-vector passes) runs on stalled steps only, and only if the slope at the
        # full step allows one: a certificate has d . delta - t . x > CERTIFICATE_RTOL |d . delta|
        # for every x in the box, x_full included.
        if stalled and slope_full > CERTIFICATE_RTOL * abs(d_delta) and proves_infeasible(qp, delta, t):
            return _infeasible(qp, lam, it + 1)
        if slope_full >= 0.0:  # the full step does not overshoot: take it
            lam, s, x, z = lam + delta, s_full, x_full, z_full
            continue
        alpha, x, z = _line_search(primal, s, t, d_delta, float(r @ delta), slope_full, (x, z, x_full, z_full), options)
        lam = lam + alpha * delta
        s = s + alpha * t
    if proves_infeasible(qp, lam):
        return _infeasible(qp, lam, options.max_iterations)
    r_max = float(np.max(np.abs(qp.d - qp.C.matvec(x)), initial=0.0))
    return QPSolution(x, lam, "max_iterations", options.max_iterations, r_max)


def _start(qp: DiagonalQP, primal: _Primal, curvature: _Curvature, lam0: np.ndarray | None,
           pattern0: np.ndarray | None, options: DualNewtonOptions):
    """(lam, s, x, z, r) of the start, r = d - C x: the warm multipliers `lam0` (zero if None);
    with a bound pattern `pattern0` (-1 at the lower bound, +1 at the upper, 0 free: a previous
    frame's solution), whichever of one Newton step on its free set and zero leaves the smaller
    residual.

    Why: a frame's multipliers are a poor start for the next one when strong actuators (the
    chair feet, ~body weight per node) turn small changes of C^T lam into large forces; the
    previous pattern is usually right to a few hundred of thousands of columns, but wrong after
    a jump, and zero is then the better start (free to evaluate). Offering the multipliers as
    well changed no step count on the demo recording and cost two matrix products a frame
    (CPU median 1.63 against 1.40 ms). Without a pattern the multipliers are kept: there the
    residual proved a poor guide (sitting down, where the loaded cells change every frame)."""
    with_pattern = pattern0 is not None and pattern0.shape == (qp.n,)
    lam = np.zeros(qp.m) if lam0 is None or with_pattern else np.array(lam0, dtype=float)
    s = qp.C.rmatvec(lam) if lam.any() else np.zeros(qp.n)  # C^T 0 = 0 and C 0 = 0: no products
    if lam.any() or primal.shift is not None or not qp.lower.max(initial=0.0) <= 0.0 <= qp.upper.min(initial=0.0):
        x, z = primal(s)
        start = (lam, s, x, z, qp.d - qp.C.matvec(x) if x.any() else qp.d.copy())
    else:  # x(0) = clip(0, lower, upper) = 0 = z(0): no primal map, no product
        start = (lam, s, np.zeros(qp.n), np.zeros(qp.n), qp.d.copy())
    if not with_pattern:
        return start
    stepped = _pattern_step(qp, primal, curvature, pattern0, start, options)
    if _size(stepped[4]) < _size(start[4]):
        return stepped
    curvature.forget()  # the grams are the pattern step's: wrong for the other start
    return start


def _size(r: np.ndarray) -> float:
    """max |r|, infinite if r is not finite (a pattern with no free actuator on some row)."""
    size = float(np.abs(r).max(initial=0.0))
    return size if np.isfinite(size) else np.inf


def _pattern_step(qp: DiagonalQP, primal: _Primal, curvature: _Curvature, pattern: np.ndarray, start,
                  options: DualNewtonOptions):
    """The multipliers that solve C x = d if `pattern` is this QP's (one Newton step on its free
    set, exact when the pattern is right); its grams stay in `curvature` for the next step."""
    lam, s, x, z, r = start
    free = pattern == 0
    guess = np.where(free, z, np.where(pattern > 0, qp.upper, qp.lower))
    curvature.build(free)
    # The guess is mostly zero (free columns at z(0) = -g/h = 0, bound ones at a zero lower bound):
    # on the demo recording always, and C 0 = 0 needs no product.
    rhs = qp.d - qp.C.matvec(guess) if guess.any() else qp.d
    delta = _newton_direction(qp.C.assemble_gram(curvature.grams), rhs, options.ridge_rel)
    if not np.all(np.isfinite(delta)):
        return lam, s, x, z, np.full_like(r, np.inf)
    s_new = s + qp.C.rmatvec(delta)
    x_new, z_new = primal(s_new)
    return lam + delta, s_new, x_new, z_new, qp.d - qp.C.matvec(x_new)


def _line_search(primal: _Primal, s, t, d_delta: float, slope0: float, slope1: float, ends, options: DualNewtonOptions):
    """Exact maximisation of theta along lam + alpha delta, alpha in (0, 1), once the full step
    overshoots (slope1 < 0 at alpha = 1); ends = (x, z, x_full, z_full) at alpha = 0 and 1.

    theta's slope along the ray, g(alpha) = delta . d - t . x(alpha), is non-increasing and
    piecewise linear, so the maximiser is found from slopes alone (Illinois regula falsi), free
    of the rounding that makes comparisons of theta values unreliable when the curvatures h span
    ten decades (the cubic criterion's SQP steps).

    Each x_i(alpha) is the clipped value of a linear z_i(alpha), so a column whose side (free, at
    its lower or at its upper bound) is the same at both ends keeps it all along the ray and its
    t_i x_i is linear in alpha. Only the columns that change side are evaluated at the trial
    points (on a full-grid chair frame a few hundred of ~8,000), the others enter through
    t . x at the two ends; x(alpha) in full once, at the end.
    """
    x0, z0, x1, z1 = ends
    side0 = (z0 > x0).view(np.int8) - (z0 < x0).view(np.int8)
    side1 = (z1 > x1).view(np.int8) - (z1 < x1).view(np.int8)
    k = np.flatnonzero(side0 != side1)
    s_k, t_k, inv_h_k = s[k], t[k], primal.inv_h[k]
    lower_k, upper_k = primal.qp.lower[k], primal.qp.upper[k]
    shift_k = None if primal.shift is None else primal.shift[k]
    # t . x(alpha) off k: linear between its values at the ends.
    rest0 = float(t @ x0) - float(t_k @ x0[k])
    rest1 = (d_delta - slope1) - float(t_k @ x1[k])

    def slope(alpha: float) -> float:
        z_k = (s_k + alpha * t_k) * inv_h_k
        if shift_k is not None:
            z_k -= shift_k
        x_k = np.minimum(np.maximum(z_k, lower_k), upper_k)
        return d_delta - (rest0 + alpha * (rest1 - rest0)) - float(t_k @ x_k)

    lo, g_lo, hi, g_hi = 0.0, slope0, 1.0, slope1
    alpha, kept = 1.0, 0
    for _ in range(options.max_backtracks):
        alpha = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        g = slope(alpha)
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
    x, z = primal(s + alpha * t)
    return alpha, x, z


def _infeasible(qp: DiagonalQP, lam: np.ndarray, iterations: int) -> QPSolution:
    x = closest_reachable(qp)
    r = float(np.max(np.abs(qp.C.matvec(x) - qp.d)))
    return QPSolution(x, lam, "infeasible", iterations, r)
