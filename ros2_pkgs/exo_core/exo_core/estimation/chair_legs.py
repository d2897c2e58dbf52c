"""The chairless chair as a mechanism in the recruitment problem (seed 000 section 2.2; issue 10).

Seed 000 modelled the exoskeleton as a multibody with its own ground reaction (VFPs under the
exoskeleton base). Here each leg (pad, upper half, lower half; knee locked while seated, so one
rigid body; 1.0 kg per leg, CONTRACT.md, split as config/devices.yaml states) is a free body of
the equilibrium with six rows, world axes, moments about its floor point:

    - sum_cells X_leg W_seat f_seat + X_foot W_foot f_foot = - gravity wrench of the leg

i.e. the pad's contact forces act on the human (their thigh rows) and, reacted, on the leg; the
leg stands on the floor through a small foot whose contact muscles (normal + friction pyramid,
as the soles, estimation/contact.py) keep the reaction inside the foot's support and friction
cone. A pad can then only carry what a strut on a small foot can carry: its load line must pass
near the foot, so support emerges from the human + chair system instead of from a wall.

The legs' inertia is neglected (1 kg moving by millimetres in quiet sitting: well under 0.1 N);
the knee lock carries any moment, so the knee angle only sets the geometry (fitted plate poses).

The rows are added below the human's generalized coordinates: every column block is lifted to
the longer row count by `extend_rows`, which keeps the factored C = L R structure of the fast
solver (a seat block's left factor gains the 6 x 6 map of its pad wrench to the leg's rows).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from exo_core import config
from exo_core.estimation.contact import FeetConfig, floor_contacts, ContactPoints
from exo_core.estimation.spatial import cross3
from exo_core.estimation.recruitment import RESIDUAL_LABELS, ColumnBlock, ResidualSettings, dense_columns
from exo_core.models.chair import ChairGeometryError, ChairLeg, LegLengths, PAD_JOINT, apply, relative_pose, solve_leg
from exo_core.qp.factored import FactoredMatrix, MatrixBlock

GRAVITY = 9.81


class ChairLegError(ValueError):
    """A chair leg the estimator cannot place; says which leg and why."""

    def __init__(self, side: str, problem: str) -> None:
        super().__init__(f"chair leg {side}: {problem}")
        self.side = side
        self.problem = problem


@dataclass(frozen=True)
class ChairFootConfig:
    """The leg's foot on the floor (config/devices.yaml chairless_chair.foot; our choices)."""

    grid: FeetConfig = FeetConfig(rows=2, cols=2, length=0.05, width=0.04)
    friction_coefficient: float = 0.6
    node_strength_body_weight: float = 1.0


def load_foot_config() -> ChairFootConfig:
    data = (config.load("devices").get("chairless_chair") or {}).get("foot") or {}
    if not data:
        return ChairFootConfig()
    return ChairFootConfig(
        grid=FeetConfig(rows=int(data["rows"]), cols=int(data["cols"]), length=float(data["length"]),
                        width=float(data["width"])),
        friction_coefficient=float(data["friction_coefficient"]),
        node_strength_body_weight=float(data["node_strength_body_weight"]),
    )


def fitted_leg(side: str, pad_pose: np.ndarray, lower_pose: np.ndarray, lengths: LegLengths) -> ChairLeg:
    """A leg from the fitted pad and lower-half poses: the floor point is the lower half's far
    end, projected into the leg's plane; the loop is then closed as models/chair.py does."""
    foot = apply(lower_pose, np.array([lengths.lower, 0.0, 0.0]))
    n = pad_pose[:3, 1]
    foot = foot - n * (n @ (foot - apply(pad_pose, PAD_JOINT)))
    try:
        return solve_leg(side, pad_pose, foot, lengths)  # type: ignore[arg-type]
    except ChairGeometryError as exc:
        raise ChairLegError(side, f"fitted poses do not close the leg ({exc.problem})") from exc


def leg_in_pad(leg: ChairLeg) -> np.ndarray:
    """The lower half's pose in the pad frame: constant while the knee is locked, so a frame
    whose leg markers were not seen can carry the leg on its pad."""
    return relative_pose(leg.pad_pose, leg.lower_pose)


def leg_heading(leg: ChairLeg) -> float:
    """Forward direction of the leg's plane on the floor (rad about world z)."""
    forward = cross3(leg.pad_pose[:3, 1], (0.0, 0.0, 1.0))
    return float(np.arctan2(forward[1], forward[0]))


def foot_contacts(leg: ChairLeg, body_mass: float, foot: ChairFootConfig) -> ContactPoints:
    """The foot's contact muscles, centred on the leg's floor point."""
    heading = leg_heading(leg)
    along = np.array([np.cos(heading), np.sin(heading), 0.0])
    heel = leg.floor_point - 0.5 * foot.grid.length * along
    strength = foot.node_strength_body_weight * body_mass * GRAVITY
    return floor_contacts(f"chair_{leg.side[0]}", heel, heading, strength, foot.grid,
                          foot.friction_coefficient, float(leg.floor_point[2]))


def gravity_rows(leg: ChairLeg) -> np.ndarray:
    """(6,) right-hand side of the leg's rows: minus its weight's wrench about the floor point."""
    mass, com = leg.mass_and_com()
    weight = np.array([0.0, 0.0, -mass * GRAVITY])
    return -np.concatenate([weight, cross3(com - leg.floor_point, weight)])


def leg_residual_block(n_legs: int, n_rows: int, first_row: int, settings: ResidualSettings) -> ColumnBlock:
    """Weak signed residual force (3) and moment (3) on each leg, as the pelvis has (same
    strengths): a leg pose or a seat load the small foot cannot balance (a fitting glitch, a
    strap pulling on the leg) costs residual use instead of making the frame infeasible."""
    k = 6 * n_legs
    C = np.zeros((n_rows, k))
    C[first_row:first_row + k] = np.eye(k)
    strength = np.tile([settings.force_strength] * 3 + [settings.moment_strength] * 3, n_legs)
    bound = settings.bound_factor * strength
    labels = tuple(f"leg_{i}_{name}" for i in range(n_legs) for name in RESIDUAL_LABELS)
    return dense_columns("leg_residual", C, strength, labels, -bound, bound)


def extend_rows(block: ColumnBlock, n_rows: int, extra: Mapping[int, np.ndarray],
                right: np.ndarray | None = None, inner_rows: Mapping[int, np.ndarray] | None = None) -> ColumnBlock:
    """The block with `n_rows` rows: its own rows first, zeros below, and `extra` rows (first
    row -> rows of the left factor (r_rows, r), or of the dense block (r_rows, k)). A factored
    block may also get a taller right factor `right` (its first r rows the block's own, the
    rest more functions of its columns) and `inner_rows` (first row -> (r_rows, extra inner)
    weights on those): the mats' rows of measurements.py."""
    (part,) = block.C.blocks  # contact, muscle and residual blocks are single MatrixBlocks
    own = block.C.n_rows
    if part.left is None:
        dense = np.zeros((n_rows, part.right.shape[1]))
        dense[:own] = part.right
        for start, rows in extra.items():
            dense[start:start + rows.shape[0]] += rows
        matrix = MatrixBlock(None, dense)
    else:
        inner = part.left.shape[1]
        right = part.right if right is None else right
        left = np.zeros((n_rows, right.shape[0]))
        left[:own, :inner] = part.left
        for start, rows in extra.items():
            left[start:start + rows.shape[0], :inner] += rows
        for start, rows in (inner_rows or {}).items():
            left[start:start + rows.shape[0], inner:] += rows
        matrix = MatrixBlock(left, right)
    return replace(block, C=FactoredMatrix(n_rows, (matrix,)))


__all__ = ["ChairLegError", "ChairFootConfig", "load_foot_config", "fitted_leg", "leg_in_pad", "leg_heading",
           "foot_contacts", "gravity_rows", "leg_residual_block", "extend_rows"]
