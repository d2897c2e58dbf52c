"""What to say when d lies outside the set {C x : lower <= x <= upper}.

A Farkas certificate proves infeasibility: a direction delta with d . delta larger than the
support function of the box image, max_x (C^T delta) . x = sum_i max(l_i t_i, u_i t_i). A
feasible d never admits one, so a positive gap beyond rounding is a proof, not a heuristic.
"""

import numpy as np
from scipy.optimize import lsq_linear

from exo_core.qp.diagonal_qp import DiagonalQP

CERTIFICATE_RTOL: float = 1e-9


def farkas_gap(qp: DiagonalQP, delta: np.ndarray, t: np.ndarray | None = None) -> float:
    """Relative gap d . delta - sigma(C^T delta); > 0 proves infeasibility. t = C^T delta if known."""
    t = qp.C.rmatvec(delta) if t is None else t
    up, down = np.maximum(t, 0.0), np.minimum(t, 0.0)
    support = float(qp.upper @ up + qp.lower @ down)
    magnitude = float(np.abs(qp.upper) @ up - np.abs(qp.lower) @ down)  # >= sum |max(l t, u t)|
    lhs = float(qp.d @ delta)
    return (lhs - support) / (abs(lhs) + magnitude + 1e-300)


def proves_infeasible(qp: DiagonalQP, delta: np.ndarray, t: np.ndarray | None = None) -> bool:
    return farkas_gap(qp, delta, t) > CERTIFICATE_RTOL


def closest_reachable(qp: DiagonalQP) -> np.ndarray:
    """x in the box minimising |C x - d| (bounded least squares, dense: the rare path)."""
    res = lsq_linear(qp.C.dense(), qp.d, bounds=(qp.lower, qp.upper), method="bvls", tol=1e-12)
    return np.clip(res.x, qp.lower, qp.upper)
