"""Physiological muscles of the recruitment: moment arms vs joint angle, max isometric forces.

A muscle's column of the equilibrium matrix holds its moment arm on every coordinate it
crosses (biarticular muscles have two entries) and zero on the floating base: muscle forces
are internal, they cancel in the pelvis' equations. Numbers and sources: config/muscles.yaml.
"""

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from exo_core import config
from exo_core.devices.mtg import coordinate_mtg_names
from exo_core.estimation.recruitment import ColumnBlock, dense_columns



class MuscleConfigError(ValueError):
    """config/muscles.yaml entry that cannot be used."""

    def __init__(self, muscle: str, problem: str) -> None:
        super().__init__(f"muscle {muscle!r}: {problem}")
        self.muscle = muscle
        self.problem = problem


class UnknownCoordinateError(KeyError):
    """A muscle crosses a coordinate the caller's model does not have."""

    def __init__(self, muscle: str, coordinate: str) -> None:
        super().__init__(f"muscle {muscle!r} crosses {coordinate!r}, which the model does not list")
        self.muscle = muscle
        self.coordinate = coordinate


@dataclass(frozen=True)
class MomentArm:
    coordinate: str  # contract joint name, e.g. knee_flexion_r
    coefficients: tuple[float, ...]  # r(q) = sum_k c_k q^k, m

    def at(self, angle: float) -> float:
        """Horner's rule on Python floats: numpy's polyval costs ~10x more for one scalar,
        and a frame evaluates every arm of every muscle."""
        value = 0.0
        for c in reversed(self.coefficients):
            value = value * angle + c
        return float(value)


@dataclass(frozen=True)
class Muscle:
    name: str
    max_isometric_force: float  # N
    moment_arms: tuple[MomentArm, ...]


def muscles_from_mapping(data: Mapping) -> tuple[Muscle, ...]:
    """Expand config/muscles.yaml's content: bilateral muscles get one copy per side."""
    sides = tuple(data.get("sides", ("r", "l")))
    out: list[Muscle] = []
    for base, spec in data["muscles"].items():
        force = float(spec["max_isometric_force"])
        if not force > 0:
            raise MuscleConfigError(base, f"max_isometric_force must be > 0, got {force}")
        suffixes = [f"_{s}" for s in sides] if spec.get("bilateral", False) else [""]
        for suffix in suffixes:
            arms = tuple(
                MomentArm(f"{coord}{suffix}", tuple(float(c) for c in coeffs))
                for coord, coeffs in spec["moment_arms"].items()
            )
            out.append(Muscle(f"{base}{suffix}", force, arms))
    return tuple(out)


def load_muscles() -> tuple[Muscle, ...]:
    """From config/muscles.yaml (exo_core.config finds and parses it)."""
    return muscles_from_mapping(config.load("muscles", required=("muscles",)))


def moment_arm_matrix(
    muscles: tuple[Muscle, ...],
    joint_angles: Mapping[str, float],
    coordinate_index: Mapping[str, int],
    nv: int,
) -> np.ndarray:
    """(nv, k) generalized-force directions: column j = moment arms of muscle j at this posture."""
    R = np.zeros((nv, len(muscles)))
    for j, muscle in enumerate(muscles):
        for arm in muscle.moment_arms:
            if arm.coordinate not in coordinate_index:
                raise UnknownCoordinateError(muscle.name, arm.coordinate)
            R[coordinate_index[arm.coordinate], j] = arm.at(joint_angles[arm.coordinate])
    return R


def muscle_block(
    muscles: tuple[Muscle, ...],
    joint_angles: Mapping[str, float],
    coordinate_index: Mapping[str, int],
    nv: int,
) -> ColumnBlock:
    """Columns of the physiological muscles, 0 <= f <= F_max."""
    strength = np.array([m.max_isometric_force for m in muscles])
    R = moment_arm_matrix(muscles, joint_angles, coordinate_index, nv)
    return dense_columns("muscle", R, strength, [m.name for m in muscles])


def torque_generator_block(
    coordinates: tuple[str, ...], strength: float, coordinate_index: Mapping[str, int], nv: int
) -> ColumnBlock:
    """A positive and a negative pure-torque actuator per coordinate, 0 <= tau <= strength.

    For coordinates no modelled muscle crosses (hip ad/abduction, arms, ...), so that their
    equilibrium rows are not left without an actuator.
    """
    k = 2 * len(coordinates)
    R = np.zeros((nv, k))
    labels = []
    for j, coord in enumerate(coordinates):
        if coord not in coordinate_index:
            raise UnknownCoordinateError(f"{coord}_tg", coord)
        R[coordinate_index[coord], 2 * j : 2 * j + 2] = (1.0, -1.0)
        labels += list(coordinate_mtg_names(coord))
    return dense_columns("torque_generator", R, np.full(k, float(strength)), labels)
