"""The chair legs' motion over a trial: loop closures on a coarse grid, C2 splines in between.

models/chair.py closes each leg's loop at one instant (pad pose + floor point -> knee angle,
half poses). The lab solves it on the dynamics grid and fits cubic splines to each rigid part's
COM and pitch and to the knee angle, so the legs' momentum rate and knee speed are available at
any instant (1 kHz plates included) as exact derivatives of one smooth motion. The parts only
pitch about world y (sagittal legs), so each part's angular momentum is I_yy * pitch rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from exo_core.lab.equilibrium import MomentumRate
from exo_core.models.chair import SIDES, ChairState, LegLengths, apply, body_inertias

_PARTS = ("seat", "upper", "lower")


def _pitch(pose: np.ndarray) -> float:
    """Rotation about world y of a frame whose y axis is world y."""
    return float(np.arctan2(pose[0, 2], pose[0, 0]))


@dataclass(frozen=True)
class LegMotion:
    """Splines over time of both legs: per side and part the COM (3) and pitch, the knee angle
    and the pad joint position (for the knee-friction load path)."""

    lengths: LegLengths
    masses: dict[str, float]
    inertia_yy: dict[str, float]
    com: dict[tuple[str, str], CubicSpline]
    pitch: dict[tuple[str, str], CubicSpline]
    knee: dict[str, CubicSpline]
    pad_joint: dict[str, CubicSpline]
    marker_labels: tuple[str, ...]
    markers: CubicSpline  # (T, N * 3) marker-plate positions, CONTRACT.md labels

    def marker_positions(self, t: np.ndarray) -> np.ndarray:
        """(T, N, 3) world positions of the chair's plate markers."""
        return self.markers(t).reshape(t.size, len(self.marker_labels), 3)

    @staticmethod
    def fit(times: np.ndarray, states: list[ChairState], lengths: LegLengths) -> "LegMotion":
        parts = body_inertias(lengths)
        com, pitch, knee, joint = {}, {}, {}, {}
        for side in SIDES:
            legs = [s.legs[side] for s in states]
            for part in _PARTS:
                frame = f"{legs[0].prefix}_{part}"
                poses = [leg.frames()[frame] for leg in legs]
                com[side, part] = CubicSpline(times, np.array([apply(p, parts[part][1]) for p in poses]))
                pitch[side, part] = CubicSpline(times, np.unwrap([_pitch(p) for p in poses]))
            knee[side] = CubicSpline(times, [leg.knee_angle for leg in legs])
            joint[side] = CubicSpline(times, np.array([leg.upper_pose[:3, 3] + leg.lengths.upper * leg.upper_pose[:3, 0]
                                                       for leg in legs]))
        marker_maps = [s.markers() for s in states]
        labels = tuple(marker_maps[0])
        markers = CubicSpline(times, np.array([[m[label] for label in labels] for m in marker_maps]).reshape(len(states), -1))
        return LegMotion(lengths, {p: parts[p][0] for p in _PARTS}, {p: float(parts[p][2][1, 1]) for p in _PARTS},
                         com, pitch, knee, joint, labels, markers)

    @property
    def mass(self) -> float:
        return len(SIDES) * sum(self.masses.values())

    def momentum_rate(self, t: np.ndarray) -> MomentumRate:
        weighted = np.zeros((t.size, 3))
        linear = np.zeros((t.size, 3))
        angular = np.zeros((t.size, 3))
        for (side, part), spline in self.com.items():
            m = self.masses[part]
            c, acc = spline(t), spline(t, 2)
            weighted += m * c
            linear += m * acc
            angular += m * np.cross(c, acc)
            angular[:, 1] += self.inertia_yy[part] * self.pitch[side, part](t, 2)
        return MomentumRate(self.mass, weighted / self.mass, linear, angular)

    def knee_friction_force(self, side: str, t: np.ndarray, coulomb: float, viscous: float,
                            smoothing: float, floor_point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Force (T, 3) the leg exerts on the thigh through the pad because its knee resists
        turning, and the friction torque (T,) (positive resists flexion).

        For the (nearly massless) two-link leg between the pad joint A and the floor point B, a
        knee torque can only be balanced by a force along A-B; power balance with
        D = |A - B|, dD/dknee = -L_u L_l sin(knee) / D gives its size. It pushes the thigh
        away from the floor while the knee bends (sitting down) and pulls it while it extends.
        """
        kappa, omega = self.knee[side](t), self.knee[side](t, 1)
        torque = coulomb * np.tanh(omega / smoothing) + viscous * omega
        a_to_b = self.pad_joint[side](t) - floor_point
        dist = np.linalg.norm(a_to_b, axis=1)
        lu, ll = self.lengths.upper, self.lengths.lower
        # Power the thigh puts into the leg = power the knee dissipates:
        # (force on the leg along e, e = (A - B)/D) * dD/dt = torque * omega, dD/dt = D' omega.
        dd_dknee = -lu * ll * np.sin(kappa) / dist
        on_leg = torque / np.where(np.abs(dd_dknee) > 1e-6, dd_dknee, -1e-6)
        return -(on_leg / dist)[:, None] * a_to_b, torque
