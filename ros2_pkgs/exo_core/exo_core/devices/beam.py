"""Carbon fibre back beam of the spinal exoskeleton: a cantilever loaded at its free end.

Seed 001, section 3.2.2, eqs. (9)-(17). The beam is clamped at the pelvis module (s = 0,
along +x when unloaded) and its free end sits at a known position (L_x, L_y), where the
torso-interface connector slides on it. A force F acts at the end in the direction alpha,
measured from the unloaded beam axis, so the bending moment is eq. (9)

    EI dphi/ds = M(s) = F [sin(alpha) (L_x - x(s)) + cos(alpha) (L_y - y(s))],

with I = pi r^4 / 4 (circular cross section). Because the connector slides, the beam length L
is an unknown as well as F; the end position fixes both.

Two solvers, both returning a `BeamSolution` (they never raise on a failed solve):

- `solve_elastica`: the exact nonlinear problem, eq. (11) with x' = cos phi, y' = sin phi and
  the boundary conditions (12), as a boundary value problem with two unknown parameters
  (q = F/EI and L) solved by `scipy.integrate.solve_bvp` on the normalised arc s/L in [0, 1].
- `solve_polynomial`: the paper's approximation v(x) = sum_{i=2..N} a_i x^i (a_0 = a_1 = 0
  from v(0) = v'(0) = 0), eqs. (13)-(16): the end condition plus the curvature law (14) at
  N - 1 equally spaced points, solved by Newton's method from the linear model (17).

The linear model. With alpha = 90 deg the N = 3 system solves in closed form to
v(x) = F/(EI) (L_x x^2 / 2 - x^3 / 6), the textbook small-deflection cantilever, so
F = 3 EI L_y / L_x^3. Eq. (17) as printed has 1/3 instead of 1/6 in front of x^3; that
contradicts the paper's own statement that N = 3 reproduces it (P''(L_x) = 0 forces the
1/6), so we read it as a typo and use 1/6. Newton iterates in the scaled coefficients
b_i = a_i L_x^i (x = L_x xi), which keeps the Jacobian well conditioned up to N = 9.

The torque the beam applies at its clamp (at lumbar joint level, Fig. 5) is M(0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_bvp


class BeamInputError(ValueError):
    """The beam end position or load direction cannot be solved for."""

    def __init__(self, problem: str, l_x: float, l_y: float, alpha: float) -> None:
        super().__init__(f"{problem} (L_x={l_x:.4g} m, L_y={l_y:.4g} m, alpha={alpha:.4g} rad)")
        self.problem = problem
        self.l_x, self.l_y, self.alpha = l_x, l_y, alpha


@dataclass(frozen=True)
class BeamParameters:
    """Material and cross section of one beam and how many act in parallel."""

    youngs_modulus: float  # Pa
    radius: float  # m, of the circular cross section
    count: int = 1  # beams side by side (the prototype has three, section 3.2)

    @property
    def second_moment(self) -> float:
        """I = pi r^4 / 4 (section 3.2.2)."""
        return np.pi * self.radius**4 / 4.0

    @property
    def bending_stiffness(self) -> float:
        """EI of one beam, N m^2."""
        return self.youngs_modulus * self.second_moment

    @classmethod
    def from_mapping(cls, beam: dict[str, Any]) -> "BeamParameters":
        """From the `beam` block of config/spinal_exo.yaml."""
        return cls(float(beam["youngs_modulus"]), float(beam["radius"]), int(beam["count"]))

    @classmethod
    def prototype(cls) -> "BeamParameters":
        """The prototype beams (r = 1.98 mm, Table 6 O) as config/spinal_exo.yaml holds them."""
        from exo_core.config import load

        return cls.from_mapping(load("spinal_exo", ("beam",))["beam"])


@dataclass(frozen=True)
class BeamSolution:
    """The load on one beam whose end sits at (l_x, l_y), and how it was found."""

    force: float  # N, magnitude along direction alpha (signed)
    length: float  # m, beam length from the clamp to the connector
    base_torque: float  # N m, moment M(0) of one beam at its clamp
    tip_angle: float  # rad, beam direction phi at the end
    converged: bool
    iterations: int
    method: str  # "elastica" or "polynomial N=<order>"
    message: str = ""
    coefficients: np.ndarray | None = None  # a_2..a_N of the polynomial, SI units


def _check_inputs(l_x: float, l_y: float, alpha: float) -> None:
    if not (np.isfinite(l_x) and np.isfinite(l_y) and np.isfinite(alpha)):
        raise BeamInputError("non-finite input", l_x, l_y, alpha)
    if l_x <= 0.0:
        raise BeamInputError("the end must lie in front of the clamp (L_x > 0)", l_x, l_y, alpha)
    # The linear start needs a transverse load component; a purely axial load buckles instead.
    if abs(np.sin(alpha)) < 1e-3:
        raise BeamInputError("load direction along the beam (sin alpha ~ 0)", l_x, l_y, alpha)


def bending_moment(q: float, x: np.ndarray, y: np.ndarray, l_x: float, l_y: float,
                   alpha: float) -> np.ndarray:
    """M/EI of eq. (9)/(15) at points (x, y) of the beam, for q = F/EI."""
    return q * (np.sin(alpha) * (l_x - x) + np.cos(alpha) * (l_y - y))


def linear_transverse_load(l_x: float, l_y: float) -> float:
    """F sin(alpha)/EI of the small-deflection model (17): v(L_x) = L_y gives 3 L_y / L_x^3.

    Only the load component across the beam bends it in that model; F = this EI / sin(alpha).
    """
    return 3.0 * l_y / l_x**3


def end_position(distance: float, deflection: float) -> tuple[float, float]:
    """(L_x, L_y) of a connector `distance` from the clamp in direction `deflection` (rad).

    The torso connector deflection theta_T^E = atan(l_E8 / l_E7) of eq. (22) is this angle.
    """
    return distance * float(np.cos(deflection)), distance * float(np.sin(deflection))


def _solution(q: float, length: float, tip_angle: float, l_x: float, l_y: float, alpha: float,
              beam: BeamParameters, **kw: Any) -> BeamSolution:
    ei = beam.bending_stiffness
    base = ei * float(bending_moment(q, np.array(0.0), np.array(0.0), l_x, l_y, alpha))
    return BeamSolution(force=q * ei, length=length, base_torque=base, tip_angle=tip_angle, **kw)


def support_torque(solution: BeamSolution, beam: BeamParameters) -> float:
    """Torque of all beams at their clamp (lumbar joint level, seed 001 Fig. 5), N m."""
    return beam.count * solution.base_torque


# --- exact nonlinear model, eqs. (9)-(12) -------------------------------------------------


def solve_elastica(l_x: float, l_y: float, alpha: float, beam: BeamParameters,
                   tol: float = 1e-9, nodes: int = 41) -> BeamSolution:
    """F and L of the nonlinear cantilever whose end is at (l_x, l_y), eqs. (11)-(12)."""
    _check_inputs(l_x, l_y, alpha)
    t = np.linspace(0.0, 1.0, nodes)
    guess = _linear_guess(l_x, l_y, alpha, t)

    def rhs(_t: np.ndarray, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        q, length = p
        _, _, phi, kappa = z
        # z = (x, y, phi, dphi/ds) against t = s/L, eq. (11): EI phi'' = -F sin(alpha + phi)
        return length * np.vstack([np.cos(phi), np.sin(phi), kappa, -q * np.sin(alpha + phi)])

    def bc(za: np.ndarray, zb: np.ndarray, _p: np.ndarray) -> np.ndarray:
        # Eq. (12): clamped start, end at (L_x, L_y), no moment at the end.
        return np.array([za[0], za[1], za[2], zb[3], zb[0] - l_x, zb[1] - l_y])

    sol = solve_bvp(rhs, bc, t, guess.states, p=guess.params, tol=tol, max_nodes=20000)
    q, length = (float(v) for v in sol.p)
    tip = float(sol.sol(1.0)[2])
    return _solution(q, length, tip, l_x, l_y, alpha, beam, converged=bool(sol.success),
                     iterations=int(sol.niter), method="elastica", message=sol.message)


@dataclass(frozen=True)
class _Guess:
    states: np.ndarray  # (4, n) x, y, phi, kappa along t = s/L
    params: np.ndarray  # q, L


def _linear_guess(l_x: float, l_y: float, alpha: float, t: np.ndarray) -> _Guess:
    """States along the small-deflection curve (17), sampled at equal steps of x."""
    q = linear_transverse_load(l_x, l_y)
    x = t * l_x
    y = q * (l_x * x**2 / 2.0 - x**3 / 6.0)
    slope = q * (l_x * x - x**2 / 2.0)
    phi = np.arctan(slope)
    kappa = q * (l_x - x) * np.cos(phi) ** 3
    length = float(np.trapezoid(np.sqrt(1.0 + slope**2), x))
    return _Guess(np.vstack([x, y, phi, kappa]), np.array([q / np.sin(alpha), length]))


# --- polynomial approximation, eqs. (13)-(16) ---------------------------------------------


def collocation_points(order: int) -> np.ndarray:
    """xi_k = x_k / L_x = (k - 1)/(N - 2), k = 1..N-1 (eq. 16)."""
    return np.linspace(0.0, 1.0, order - 1)


def _polynomial_terms(order: int, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """d^j(xi^i)/dxi^j for j = 0, 1, 2 and i = 2..N, each (len(xi), N-1)."""
    i = np.arange(2, order + 1)
    xi = xi[:, None]
    return xi**i, i * xi ** (i - 1), i * (i - 1) * xi ** (i - 2)


def _residual_and_jacobian(z: np.ndarray, order: int, l_x: float, l_y: float,
                           alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (13)-(14) in scaled coefficients b (z = [b_2..b_N, q]) and their Jacobian."""
    b, q = z[:-1], z[-1]
    xi = collocation_points(order)
    v0, v1, v2 = _polynomial_terms(order, xi)
    p, dp, ddp = v0 @ b, (v1 @ b) / l_x, (v2 @ b) / l_x**2
    g = (1.0 + dp**2) ** 1.5
    m = bending_moment(1.0, xi * l_x, p, l_x, l_y, alpha)
    curvature = ddp - g * q * m  # eq. (14)
    end = np.ones(order - 1) @ b - l_y  # eq. (13): P(L_x) = sum b_i
    dg = 3.0 * dp * np.sqrt(1.0 + dp**2)
    d_curv_db = v2 / l_x**2 - q * (dg[:, None] * (v1 / l_x) * m[:, None]
                                    - g[:, None] * np.cos(alpha) * v0)
    jac = np.zeros((order, order))
    jac[0, :-1] = 1.0
    jac[1:, :-1] = d_curv_db
    jac[1:, -1] = -g * m
    return np.concatenate([[end], curvature]), jac


def _linear_start(order: int, l_x: float, l_y: float, alpha: float) -> np.ndarray:
    """Scaled coefficients and q of the linear model (17): b_2 = q L^3/2, b_3 = -q L^3/6."""
    q_t = linear_transverse_load(l_x, l_y)
    z = np.zeros(order)
    z[0], z[1] = q_t * l_x**3 / 2.0, -q_t * l_x**3 / 6.0
    z[-1] = q_t / np.sin(alpha)
    return z


def solve_polynomial(l_x: float, l_y: float, alpha: float, beam: BeamParameters,
                     order: int = 8, tol: float = 1e-12, max_iter: int = 50) -> BeamSolution:
    """F of the order-N polynomial beam, eqs. (13)-(16), by Newton from the linear model."""
    if order < 3:
        raise ValueError(f"polynomial order must be >= 3, got {order}")
    _check_inputs(l_x, l_y, alpha)
    z = _linear_start(order, l_x, l_y, alpha)
    converged, iterations, message = False, 0, "max iterations reached"
    for iterations in range(1, max_iter + 1):
        res, jac = _residual_and_jacobian(z, order, l_x, l_y, alpha)
        try:
            step = np.linalg.solve(jac, -res)
        except np.linalg.LinAlgError:
            message = "singular Jacobian"
            break
        z = z + step
        if not np.all(np.isfinite(z)):
            message = "diverged"
            break
        if np.max(np.abs(step) / np.maximum(np.abs(z), 1e-12)) < tol ** 0.5 and \
                np.max(np.abs(res)) < 1e3 * tol:
            converged, message = True, "converged"
            break
    coefficients = z[:-1] / l_x ** np.arange(2, order + 1)
    tip = float(np.arctan(np.arange(2, order + 1) @ z[:-1] / l_x))  # P'(L_x) = sum i b_i / L_x
    return _solution(float(z[-1]), _arc_length(coefficients, l_x), tip, l_x, l_y, alpha, beam,
                     converged=converged, iterations=iterations,
                     method=f"polynomial N={order}", message=message,
                     coefficients=coefficients)


def _arc_length(coefficients: np.ndarray, l_x: float, points: int = 401) -> float:
    """Length of the polynomial curve from x = 0 to L_x (the beam length L)."""
    x = np.linspace(0.0, l_x, points)
    i = np.arange(2, len(coefficients) + 2)
    slope = (i * x[:, None] ** (i - 1)) @ coefficients
    return float(np.trapezoid(np.sqrt(1.0 + slope**2), x))


# --- the paper's accuracy study (Table 2) -------------------------------------------------


@dataclass(frozen=True)
class DeviationStats:
    """|F_polynomial - F_elastica| over the sweep of Table 2, N."""

    order: int
    mean: float
    std: float
    worst: float
    all_converged: bool


def table2_end_positions(reach: float = 0.4, degrees: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Table 2 sweep: L_x = 0.4 cos x, L_y = 0.4 sin x for x = 0..50 deg (1 deg steps)."""
    x = np.deg2rad(np.arange(0, 51) if degrees is None else degrees)
    return reach * np.cos(x), reach * np.sin(x)


def force_deviation(orders: range, beam: BeamParameters, alpha: float = np.pi / 2,
                    degrees: np.ndarray | None = None) -> list[DeviationStats]:
    """Table 2: deviation of the polynomial force from the elastica force per order N."""
    l_x, l_y = table2_end_positions(degrees=degrees)
    exact = [solve_elastica(a, b, alpha, beam) for a, b in zip(l_x, l_y)]
    f_exact = np.array([s.force for s in exact])
    stats = []
    for order in orders:
        approx = [solve_polynomial(a, b, alpha, beam, order) for a, b in zip(l_x, l_y)]
        dev = np.abs(np.array([s.force for s in approx]) - f_exact)
        ok = all(s.converged for s in approx) and all(s.converged for s in exact)
        stats.append(DeviationStats(order, float(dev.mean()), float(dev.std()),
                                    float(dev.max()), ok))
    return stats
