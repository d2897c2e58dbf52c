"""The QP every recruitment back-end solves: diagonal Hessian, equality rows, box bounds.

    minimize   sum_i 1/2 h_i x_i^2 + g_i x_i
    subject to C x = d,   lower <= x <= upper,   h > 0.

KKT conditions (the tests check these, whatever back-end produced x):
    h x + g - C^T lam - z = 0,   C x = d,   z_i >= 0 at the lower bound, z_i <= 0 at the
    upper bound, z_i = 0 strictly inside.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np

from exo_core.qp.factored import FactoredMatrix

QPStatus = Literal["optimal", "infeasible", "max_iterations", "solver_failed"]


class QPDataError(ValueError):
    """Inconsistent QP data (shapes, non-positive curvature, crossed bounds)."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"QP field {field!r}: {problem}")
        self.field = field
        self.problem = problem


@dataclass(frozen=True)
class DiagonalQP:
    h: np.ndarray  # (n,) > 0
    g: np.ndarray  # (n,)
    C: FactoredMatrix  # (m, n)
    d: np.ndarray  # (m,)
    lower: np.ndarray  # (n,), finite
    upper: np.ndarray  # (n,), finite

    def __post_init__(self) -> None:
        m, n = self.C.shape
        for name in ("h", "g", "lower", "upper"):
            if getattr(self, name).shape != (n,):
                raise QPDataError(name, f"shape {getattr(self, name).shape}, expected ({n},)")
        if self.d.shape != (m,):
            raise QPDataError("d", f"shape {self.d.shape}, expected ({m},)")
        # Reductions rather than element-wise tests (a NaN propagates through min and max, so
        # it fails them too): the recruitment builds one QP a frame, and the boolean arrays
        # of np.all(h > 0) and np.isfinite cost more than the rest of its set-up.
        if not self.h.min(initial=np.inf) > 0:
            raise QPDataError("h", "curvature must be strictly positive")
        if not all(np.isfinite(b.min(initial=0.0)) and np.isfinite(b.max(initial=0.0)) for b in (self.lower, self.upper)):
            raise QPDataError("lower/upper", "bounds must be finite")
        if np.any(self.lower > self.upper):
            raise QPDataError("lower/upper", "a lower bound exceeds its upper bound")

    @property
    def n(self) -> int:
        return self.C.shape[1]

    @property
    def m(self) -> int:
        return self.C.shape[0]

    def objective(self, x: np.ndarray) -> float:
        return float(np.sum(0.5 * self.h * x * x + self.g * x))


@dataclass(frozen=True)
class QPSolution:
    x: np.ndarray
    multipliers: np.ndarray  # lam of the equality rows (sign as in the KKT above)
    status: QPStatus
    iterations: int
    equality_residual: float  # max |C x - d|
    seed: object | None = None  # the fast path's grams at the end (qp.factored.GramSeed), for the next frame


@dataclass(frozen=True)
class KKTResiduals:
    stationarity: float  # max |h x + g - C^T lam - z| with z the bound multipliers implied by x
    primal: float  # max |C x - d|
    bounds: float  # max violation of lower <= x <= upper
    complementarity: float  # max |z_i| on coordinates strictly inside their bounds


def kkt_residuals(qp: DiagonalQP, x: np.ndarray, lam: np.ndarray, inside_tol: float) -> KKTResiduals:
    """KKT residuals of (x, lam); a coordinate within `inside_tol` of a bound counts as on it."""
    z = qp.h * x + qp.g - qp.C.rmatvec(lam)
    at_lower = x <= qp.lower + inside_tol
    at_upper = x >= qp.upper - inside_tol
    # Multipliers of active bounds absorb z if its sign is right; what is left is a violation.
    # A fixed coordinate (lower == upper) absorbs any z.
    stat = np.where(at_lower, np.minimum(z, 0.0), 0.0) + np.where(at_upper, np.maximum(z, 0.0), 0.0)
    stat = np.where(at_lower & at_upper, 0.0, stat)
    inside = ~(at_lower | at_upper)
    return KKTResiduals(
        stationarity=float(np.max(np.abs(stat), initial=0.0)),
        primal=float(np.max(np.abs(qp.C.matvec(x) - qp.d), initial=0.0)),
        bounds=float(max(np.max(qp.lower - x, initial=0.0), np.max(x - qp.upper, initial=0.0), 0.0)),
        complementarity=float(np.max(np.abs(z[inside]), initial=0.0)),
    )
