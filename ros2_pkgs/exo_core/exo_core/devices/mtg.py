"""Muscle torque generators (MTG): one per joint and direction, seed 001 eqs. (2)-(3).

    tau^MTG = tau_0 [a f^A(theta) f^V(omega)
                     + s^P f^P(theta - theta_0^P) (1 - beta^P omega / omega_max)]       (3)
    tau_i^HUMAN = tau_i^FL + tau_i^EX + beta_i qdot_i,
        beta_i = eta_i (tau_0^FL + tau_0^EX) / (omega_max^FL + omega_max^EX)           (2)

Conventions. Angles are joint angles in the contract's convention (flexion positive at hip,
knee and lumbar joints), which is also the convention of the parameter table we use (its
passive curves of extensors start in flexion, those of flexors in extension). Each MTG acts in
one direction, sign = +1 for flexion and -1 for extension; its joint torque is sign * tau^MTG
with tau^MTG >= 0 while the passive part is non-negative. omega = sign * qdot is the MTG's
concentric (shortening) velocity, so f^V < 1 when the joint moves the MTG's way. The joint
damping of eq. (2) (the beta_i qdot_i term) is a joint-level force; in the contract's
convention it resists motion, so it enters as -beta_i qdot_i.

Curve shapes (after Millard et al. 2019, seed 001 ref. [32], and the RBDL muscle addon
`Millard2016TorqueMuscle` that implements them; our closed forms are simpler than its quintic
Beziers but match its defining points):

- f^A: Gaussian exp(-(theta - theta_opt)^2 / (2 sigma^2)), 1 at theta_opt; sigma is the
  addon's "angular standard deviation" (value e^-1/2 at theta_opt +- sigma).
- f^V: Hill hyperbola (1 - u) / (1 + u / c) for concentric u = omega/omega_max in [0, 1]
  (0 beyond), c chosen so that f^V(1/2) equals the table's "torque-velocity multiplier at
  half omega_max"; eccentric (u < 0) f_e - (f_e - 1)(1 + u) / (1 - u / k), saturating at the
  table's eccentric multiplier f_e at u <= -1, k chosen so the slope is continuous at 0.
- f^P: zero up to the onset angle, then (e^{k s} - 1 - k s) / (e^k - 1 - k) of the normalised
  stretch s = (theta - theta_zero)/(theta_one - theta_zero): zero value and slope at onset,
  1 at the table's "angle at one normalised passive torque", stiffening beyond. k = 3 is our
  choice (the addon's Bezier is similar in shape; no exact closed form exists).

Parameter values (tau_0, omega_max, theta_opt, sigma, f_e, f^V(1/2), passive angles) are in
config/spinal_exo.yaml with their source. s^P, theta_0^P of eq. (3) default to 1 and 0: the
per-subject fitting of seed 001 section 3.1.3 would change them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

Direction = Literal["flexion", "extension"]
PASSIVE_STIFFENING = 3.0  # k of f^P, our choice (see module docstring)


class MTGParameterError(ValueError):
    """MTG parameters that cannot define the curves (e.g. f^V(1/2) outside (0, 1/2))."""

    def __init__(self, name: str, problem: str) -> None:
        super().__init__(f"{name}: {problem}")
        self.name = name
        self.problem = problem


def mtg_name(joint: str, direction: Direction, side: str | None = None) -> str:
    """CONTRACT.md: `<joint>_<flexion|extension>_mtg`. A sided joint carries its side where the
    contract's joint names do (`hip_r_extension_mtg`, `lumbar_extension_mtg`); `joint` may name
    one motion of a multi-axis joint (`hip_adduction_r_flexion_mtg`, flexion = + direction)."""
    stem = joint if side is None else f"{joint}_{side}"
    return f"{stem}_{direction}_mtg"


def coordinate_mtg_names(coordinate: str) -> tuple[str, str]:
    """(flexion, extension) torque-generator names of a model coordinate (`hip_adduction_r`)."""
    joint, _, side = coordinate.rpartition("_")
    if side not in ("r", "l"):
        joint, side = coordinate, None
    return mtg_name(joint, "flexion", side), mtg_name(joint, "extension", side)


@dataclass(frozen=True)
class MTGParameters:
    """One torque generator (joint, direction) with its eq. (3) parameters."""

    joint: str  # hip | knee | lumbar
    direction: Direction
    max_isometric_torque: float  # tau_0, N m
    max_velocity: float  # omega_max, rad/s
    optimal_angle: float  # theta_opt of f^A, rad (joint angle)
    active_width: float  # sigma of f^A, rad
    eccentric_multiplier: float  # f^V at omega <= -omega_max (> 1)
    half_velocity_multiplier: float  # f^V at omega_max / 2 (in (0, 1/2))
    passive_zero_angle: float  # onset of f^P, rad (joint angle)
    passive_one_angle: float  # f^P = 1 here, rad (joint angle)
    passive_damping: float  # beta^P of eq. (3)
    passive_scale: float = 1.0  # s^P of eq. (3)
    passive_shift: float = 0.0  # theta_0^P of eq. (3), rad

    def __post_init__(self) -> None:
        name = mtg_name(self.joint, self.direction)
        if self.direction not in ("flexion", "extension"):
            raise MTGParameterError(name, f"direction {self.direction!r}")
        if self.max_isometric_torque <= 0 or self.max_velocity <= 0 or self.active_width <= 0:
            raise MTGParameterError(name, "tau_0, omega_max and sigma must be positive")
        if not 0.0 < self.half_velocity_multiplier < 0.5:
            raise MTGParameterError(name, "f^V(omega_max/2) must lie in (0, 1/2) for a Hill curve")
        if self.eccentric_multiplier <= 1.0:
            raise MTGParameterError(name, "eccentric multiplier must exceed 1")
        if self.passive_one_angle == self.passive_zero_angle:
            raise MTGParameterError(name, "passive curve has zero width")

    @property
    def sign(self) -> float:
        """+1 if the MTG flexes the joint, -1 if it extends it."""
        return 1.0 if self.direction == "flexion" else -1.0

    @property
    def hill_curvature(self) -> float:
        """c with (1 - 1/2)/(1 + 1/(2c)) = f^V(1/2)."""
        v = self.half_velocity_multiplier
        return 0.5 * v / (0.5 - v)

    @property
    def eccentric_curvature(self) -> float:
        """k that makes the eccentric branch's slope at 0 equal the concentric one, -(1 + 1/c)."""
        return 1.0 / ((1.0 + 1.0 / self.hill_curvature) / (self.eccentric_multiplier - 1.0) - 1.0)

    @classmethod
    def from_mapping(cls, joint: str, direction: Direction, d: dict[str, Any]) -> "MTGParameters":
        """From one `mtg.<joint>.<direction>` block of config/spinal_exo.yaml."""
        keys = ("max_isometric_torque", "max_velocity", "optimal_angle", "active_width",
                "eccentric_multiplier", "half_velocity_multiplier", "passive_zero_angle",
                "passive_one_angle", "passive_damping")
        extra = {k: float(d[k]) for k in ("passive_scale", "passive_shift") if k in d}
        return cls(joint, direction, **{k: float(d[k]) for k in keys}, **extra)


def active_torque_angle(theta: np.ndarray | float, p: MTGParameters) -> np.ndarray:
    """f^A(theta): Gaussian, 1 at the optimal angle."""
    d = (np.asarray(theta, float) - p.optimal_angle) / p.active_width
    return np.exp(-0.5 * d**2)


def torque_velocity(omega: np.ndarray | float, p: MTGParameters) -> np.ndarray:
    """f^V(omega), omega the concentric velocity (rad/s): 1 at 0, 0 at and beyond omega_max."""
    u = np.asarray(omega, float) / p.max_velocity
    conc = np.clip(u, 0.0, 1.0)
    ecc = np.clip(u, -1.0, 0.0)
    f_conc = (1.0 - conc) / (1.0 + conc / p.hill_curvature)
    fe = p.eccentric_multiplier
    f_ecc = fe - (fe - 1.0) * (1.0 + ecc) / (1.0 - ecc / p.eccentric_curvature)
    return np.where(u >= 0.0, f_conc, f_ecc)


def passive_torque_angle(theta: np.ndarray | float, p: MTGParameters) -> np.ndarray:
    """f^P(theta - theta_0^P): 0 before the onset, 1 at passive_one_angle, stiffening after."""
    shifted = np.asarray(theta, float) - p.passive_shift
    s = np.maximum((shifted - p.passive_zero_angle) / (p.passive_one_angle - p.passive_zero_angle),
                   0.0)
    k = PASSIVE_STIFFENING
    return (np.expm1(k * s) - k * s) / (np.expm1(k) - k)


@dataclass(frozen=True)
class MTGCapacity:
    """What a recruitment QP needs of one MTG at a posture.

    Its joint torque is sign * (a * max_active + passive) for activation a in [0, 1].
    """

    name: str
    sign: float  # +1 flexion, -1 extension
    max_active: np.ndarray  # tau_0 f^A f^V, N m, >= 0: the torque at full activation
    passive: np.ndarray  # tau_0 s^P f^P (1 - beta^P omega/omega_max), N m


def capacity(p: MTGParameters, q: np.ndarray | float, qdot: np.ndarray | float,
             side: str | None = None) -> MTGCapacity:
    """Maximum active and passive torque of an MTG at joint angle q and velocity qdot."""
    omega = p.sign * np.asarray(qdot, float)
    active = p.max_isometric_torque * active_torque_angle(q, p) * torque_velocity(omega, p)
    damping = 1.0 - p.passive_damping * omega / p.max_velocity
    passive = p.max_isometric_torque * p.passive_scale * passive_torque_angle(q, p) * damping
    return MTGCapacity(mtg_name(p.joint, p.direction, side), p.sign, active, passive)


def mtg_torque(p: MTGParameters, activation: np.ndarray | float, q: np.ndarray | float,
               qdot: np.ndarray | float) -> np.ndarray:
    """Eq. (3): tau^MTG (N m, in the MTG's own direction) at activation a in [0, 1]."""
    c = capacity(p, q, qdot)
    return np.asarray(activation, float) * c.max_active + c.passive


def joint_damping(flexor: MTGParameters, extensor: MTGParameters, eta: float) -> float:
    """beta_i of eq. (2): eta (tau_0^FL + tau_0^EX) / (omega_max^FL + omega_max^EX), N m s/rad."""
    return eta * (flexor.max_isometric_torque + extensor.max_isometric_torque) / (
        flexor.max_velocity + extensor.max_velocity)


def joint_torque(flexor: MTGParameters, extensor: MTGParameters, a_flexor: float,
                 a_extensor: float, q: np.ndarray | float, qdot: np.ndarray | float,
                 eta: float) -> np.ndarray:
    """Eq. (2): net human joint torque (flexion positive) from an MTG pair plus damping."""
    qdot = np.asarray(qdot, float)
    return (flexor.sign * mtg_torque(flexor, a_flexor, q, qdot)
            + extensor.sign * mtg_torque(extensor, a_extensor, q, qdot)
            - joint_damping(flexor, extensor, eta) * qdot)


def load_mtgs(block: dict[str, Any] | None = None) -> dict[str, MTGParameters]:
    """All MTGs of the `mtg` block of config/spinal_exo.yaml, keyed by their contract name."""
    if block is None:
        from exo_core.config import load

        block = load("spinal_exo", ("mtg",))["mtg"]
    out = {}
    for joint, dirs in block.items():
        for direction in ("flexion", "extension"):
            p = MTGParameters.from_mapping(joint, direction, dirs[direction])
            out[mtg_name(joint, direction)] = p
    return out
