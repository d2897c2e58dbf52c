"""The chairless chair (seed 000 section 2; CONTRACT.md, Devices): pads, leg halves, markers, VFPs.

Frames (all poses are 4x4 homogeneous world-from-frame matrices, SI units):
- `exo_<s>_seat` (pad): origin at the centre of the pad's rear edge on its surface, x toward the
  front edge, z the outward surface normal (toward the thigh), y the subject's left on both pads.
- `exo_<s>_upper`, `exo_<s>_lower`: origin at the knee joint, x along the half toward its far end
  (the pad joint for the upper half, the floor for the lower half), y the subject's left (the
  pad's y), z = x cross y.
- The upper half joins the pad underside at PAD_JOINT = (0.06, 0, -0.03) in the pad frame; the
  lower half ends on the floor (on the `exo` plate).
- `exo_knee_<s>`: 0 with the leg straight, positive bent (pi minus the angle between the halves).

Placement: the pad is strapped under the thigh. `pad_pose_from_thigh` places it from a thigh
pose, an offset (pad origin in the thigh frame) and a pitch about the pad's y. The leg then
follows from closing the loop: given the pad pose and the point where the lower half stands on
the floor, `solve_leg` solves the planar two-link inverse geometry (upper half from the pad
joint to the knee, lower half from the knee to the floor point) in the leg's plane (through the
pad joint, normal to the pad's y), with the knee on the pad-forward side as on the device. The
angle of the upper half in the pad frame (`mount_angle`) is an output: a lab that models a
rigid pad-upper-half joint picks the floor point that gives its mount angle.

Markers: `exo_<s>_seat_1..3` in the pad frame, `exo_<s>_upper_1..3` / `exo_<s>_lower_1..3` in
their half's frame, lateral coordinate measured outward (toward -y on the right, +y on the left).
The 40 x 20 virtual force plates (VFPs) are exo_core.devices.seat_pad.pad_grid's cells.
Masses (1.0 kg per leg, split as config/devices.yaml states) give the legs' COM for the weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, Mapping

import numpy as np
import pinocchio as pin

from exo_core.devices.seat_pad import PAD_LENGTH_M, PAD_WIDTH_M, pad_grid
from exo_core.estimation.spatial import cross3
from exo_core.models.device_params import chair_params

Side = Literal["right", "left"]
SIDES: tuple[Side, ...] = ("right", "left")
PREFIX: dict[str, str] = {"right": "r", "left": "l"}
_OUTWARD: dict[str, float] = {"right": -1.0, "left": 1.0}

PAD_JOINT: np.ndarray = np.array([0.06, 0.0, -0.03])  # CONTRACT.md, pad frame
# CONTRACT.md marker plates (x, lateral outward, z)
SEAT_PLATE: tuple[tuple[float, float, float], ...] = ((0.03, 0.065, -0.03), (0.17, 0.065, -0.03), (0.10, 0.065, -0.07))
HALF_PLATE: tuple[tuple[float, float, float], ...] = ((0.12, 0.04, 0.02), (0.30, 0.04, 0.02), (0.21, 0.04, -0.03))


class ChairGeometryError(ValueError):
    """The chair cannot take the requested pose; says which leg and why."""

    def __init__(self, side: str, problem: str) -> None:
        super().__init__(f"chairless chair, {side} leg: {problem}")
        self.side = side
        self.problem = problem


@dataclass(frozen=True)
class LegLengths:
    """Leg-half lengths as set for the subject (CONTRACT.md: 0.45 / 0.42 m at the shortest)."""

    lower: float = 0.45
    upper: float = 0.42

    @classmethod
    def from_info(cls, info: Mapping) -> "LegLengths":
        """From the `/recording/info` mapping (its `exo: {lower, upper}` entry)."""
        try:
            exo = info["exo"]
            return cls(lower=float(exo["lower"]), upper=float(exo["upper"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ChairGeometryError("both", f"recording info has no usable exo: {{lower, upper}} ({exc})") from exc


def make_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def relative_pose(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """frame^-1 @ pose for rigid 4x4 poses (world-from-F, world-from-X -> F-from-X): the rigid
    inverse (R^T, -R^T p), not a general solve (half its CPU; equal to round-off)."""
    return pin.SE3(frame).actInv(pin.SE3(pose)).homogeneous


def apply(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (..., 3) in a frame -> world."""
    return np.asarray(points, float) @ pose[:3, :3].T + pose[:3, 3]


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pad_pose_from_thigh(thigh_pose: np.ndarray, offset: np.ndarray, pitch: float = 0.0) -> np.ndarray:
    """World pose of a pad strapped under a thigh (human model thigh frame, see models/human.py).

    At pitch 0 the pad's x runs along the thigh toward the knee (thigh -z), its z (outward
    normal) points into the thigh from behind (thigh +x), its y is the thigh's y. A positive
    pitch turns the pad about its y so that its front edge moves away from the thigh.
    `offset` is the pad origin (rear-edge centre) in the thigh frame.
    """
    # R_y(pi/2) maps pad x -> thigh -z and pad z -> thigh +x; the pitch is about the pad's y.
    return thigh_pose @ make_pose(_rot_y(0.5 * np.pi) @ _rot_y(pitch), np.asarray(offset, float))


def pad_offset_on_thigh(posterior_depth: float, rear_from_hip: float | None = None) -> np.ndarray:
    """Default pad origin in the thigh frame: on the posterior surface, rear edge `rear_from_hip`
    below the hip joint centre along the thigh (devices.yaml `pad_rear_from_hip`)."""
    rear = chair_params().pad_rear_from_hip if rear_from_hip is None else rear_from_hip
    return np.array([-posterior_depth, 0.0, -rear])


def floor_point_in_leg_plane(pad_pose: np.ndarray, x: float, floor_z: float = 0.0) -> np.ndarray:
    """The point of the floor line of the leg's plane (through the pad joint, normal to the pad y)
    whose world x is `x`."""
    n = pad_pose[:3, 1]
    p = apply(pad_pose, PAD_JOINT)
    if abs(n[1]) < 1e-6:
        raise ChairGeometryError("?", "pad y axis is horizontal-perpendicular to world y; leg plane has no floor line in y")
    y = p[1] - (n[0] * (x - p[0]) + n[2] * (floor_z - p[2])) / n[1]
    return np.array([x, y, floor_z])


@dataclass(frozen=True)
class ChairLeg:
    """One leg in the world: frames, knee angle, floor point, and what hangs off them."""

    side: Side
    lengths: LegLengths
    pad_pose: np.ndarray
    upper_pose: np.ndarray
    lower_pose: np.ndarray
    knee_angle: float  # exo_knee_<s>, rad
    mount_angle: float  # upper half direction in the pad's x-z plane, atan2(x.z_pad, x.x_pad)
    floor_point: np.ndarray

    @property
    def prefix(self) -> str:
        return f"exo_{PREFIX[self.side]}"

    def frames(self) -> dict[str, np.ndarray]:
        p = self.prefix
        return {f"{p}_seat": self.pad_pose, f"{p}_upper": self.upper_pose, f"{p}_lower": self.lower_pose}

    def markers(self) -> dict[str, np.ndarray]:
        """World positions of this leg's nine plate markers, by contract label."""
        out = {}
        for label, (frame, local) in marker_positions_local(self.side).items():
            out[label] = apply(self.frames()[frame], local)
        return out

    def vfp(self) -> tuple[np.ndarray, np.ndarray]:
        """(40, 20, 3) VFP cell centres and outward normals in the world (mat image order)."""
        grid = pad_grid(self.side)
        return apply(self.pad_pose, grid.centres), grid.normals @ self.pad_pose[:3, :3].T

    def mass_and_com(self) -> tuple[float, np.ndarray]:
        """Leg mass (kg) and its COM in the world."""
        masses, local = _masses_and_coms(self.lengths)
        coms = np.array([apply(pose, com) for pose, com in zip((self.pad_pose, self.upper_pose, self.lower_pose), local)])
        return float(masses.sum()), masses @ coms / masses.sum()


def marker_positions_local(side: Side) -> dict[str, tuple[str, np.ndarray]]:
    """Contract marker labels -> (frame name, position in that frame)."""
    p = f"exo_{PREFIX[side]}"
    flip = np.array([1.0, _OUTWARD[side], 1.0])
    out = {}
    for k, xyz in enumerate(SEAT_PLATE, start=1):
        out[f"{p}_seat_{k}"] = (f"{p}_seat", flip * xyz)
    for half in ("upper", "lower"):
        for k, xyz in enumerate(HALF_PLATE, start=1):
            out[f"{p}_{half}_{k}"] = (f"{p}_{half}", flip * xyz)
    return out


def body_inertias(lengths: LegLengths) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """(mass, COM, inertia about the COM) of seat, upper and lower half, each in its own frame."""
    c = chair_params()
    t = c.seat_thickness
    seat_I = c.seat_mass / 12.0 * np.diag([PAD_WIDTH_M**2 + t**2, PAD_LENGTH_M**2 + t**2, PAD_LENGTH_M**2 + PAD_WIDTH_M**2])
    out = {"seat": (c.seat_mass, np.array(c.seat_com), seat_I)}
    for half, m, L in (("upper", c.upper_mass, lengths.upper), ("lower", c.lower_mass, lengths.lower)):
        # thin rod along x: m L^2 / 12 across, m r^2 / 2 about its axis
        I = np.diag([0.5 * m * c.rod_radius**2, m * L**2 / 12.0, m * L**2 / 12.0])
        out[half] = (m, np.array([c.rod_com_fraction * L, 0.0, 0.0]), I)
    return out


@lru_cache(maxsize=8)
def _masses_and_coms(lengths: LegLengths) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Seat, upper and lower half masses (3,) and their COMs in their own frames (read-only: the
    estimator asks once a frame a leg)."""
    parts = body_inertias(lengths)
    masses = np.array([parts[k][0] for k in ("seat", "upper", "lower")])
    coms = tuple(parts[k][1] for k in ("seat", "upper", "lower"))
    for a in (masses, *coms):
        a.setflags(write=False)
    return masses, coms


def _knee_point(side: str, pad_pose: np.ndarray, foot: np.ndarray, lengths: LegLengths) -> np.ndarray:
    """Planar two-link inverse geometry: the knee, on the pad-forward side of the joint-foot line."""
    n = pad_pose[:3, 1]
    p = apply(pad_pose, PAD_JOINT)
    d_vec = foot - p
    if abs(n @ d_vec) > chair_params().leg_plane_tolerance:
        raise ChairGeometryError(side, f"floor point is {n @ d_vec:.2e} m off the leg plane")
    d = math.sqrt(float(d_vec @ d_vec))  # np.linalg.norm's sum, without its overhead
    lu, ll = lengths.upper, lengths.lower
    if not abs(lu - ll) <= d <= lu + ll:
        raise ChairGeometryError(side, f"pad joint to floor point {d:.4f} m outside the reach [{abs(lu - ll):.3f}, {lu + ll:.3f}] m")
    e1 = d_vec / d
    e2 = cross3(n, e1)
    a = (lu**2 - ll**2 + d**2) / (2.0 * d)
    h = np.sqrt(max(lu**2 - a**2, 0.0))
    forward = np.sign(e2 @ pad_pose[:3, 0]) or 1.0
    return p + a * e1 + forward * h * e2


def _half_pose(knee: np.ndarray, far_end: np.ndarray, y: np.ndarray) -> np.ndarray:
    x = far_end - knee
    x = x / math.sqrt(float(x @ x))
    return make_pose(np.column_stack([x, y, cross3(x, y)]), knee)


def solve_leg(side: Side, pad_pose: np.ndarray, floor_point: np.ndarray, lengths: LegLengths = LegLengths()) -> ChairLeg:
    """Close the leg's loop: pad pose + floor point -> knee angle and both halves' poses."""
    foot = np.asarray(floor_point, float)
    knee = _knee_point(side, pad_pose, foot, lengths)
    y = pad_pose[:3, 1]
    upper = _half_pose(knee, apply(pad_pose, PAD_JOINT), y)
    lower = _half_pose(knee, foot, y)
    cos_between = np.clip(upper[:3, 0] @ lower[:3, 0], -1.0, 1.0)
    xu_pad = pad_pose[:3, :3].T @ (-upper[:3, 0])  # pad joint -> knee, in the pad frame
    return ChairLeg(side, lengths, pad_pose, upper, lower, float(np.pi - np.arccos(cos_between)),
                    float(np.arctan2(xu_pad[2], xu_pad[0])), foot)


def floor_point_for_mount(side: Side, pad_pose: np.ndarray, mount_angle: float, floor_z: float = 0.0,
                          lengths: LegLengths = LegLengths(), behind: bool = True) -> np.ndarray:
    """The floor point that a pad-rigid upper half at `mount_angle` (pad x-z plane) implies.

    For a lab that models the upper half as fixed to the pad: the knee is then fixed by the pad
    pose, and the lower half reaches the floor behind (default) or ahead of the knee.
    """
    n = pad_pose[:3, 1]
    direction = pad_pose[:3, :3] @ np.array([np.cos(mount_angle), 0.0, np.sin(mount_angle)])
    knee = apply(pad_pose, PAD_JOINT) + lengths.upper * direction
    u = np.cross(n, [0.0, 0.0, 1.0])  # horizontal, forward, in the leg plane
    if np.linalg.norm(u) < 1e-9:
        raise ChairGeometryError(side, "pad y axis is vertical; the leg plane is horizontal")
    u /= np.linalg.norm(u)
    w = np.cross(u, n)  # in the leg plane, upward
    beta = (floor_z - knee[2]) / w[2]
    if abs(beta) > lengths.lower:
        raise ChairGeometryError(side, f"knee {knee[2] - floor_z:.3f} m above the floor, beyond the lower half {lengths.lower} m")
    alpha = np.sqrt(lengths.lower**2 - beta**2) * (-1.0 if behind else 1.0)
    return knee + alpha * u + beta * w


@dataclass(frozen=True)
class ChairState:
    """Both legs; everything a simulator or an estimator reads off the chair at one instant."""

    legs: dict[str, ChairLeg]

    def joint_positions(self) -> dict[str, float]:
        """`/exo/joint_states` names -> knee angles."""
        return {f"exo_knee_{PREFIX[s]}": leg.knee_angle for s, leg in self.legs.items()}

    def frames(self) -> dict[str, np.ndarray]:
        return {name: pose for leg in self.legs.values() for name, pose in leg.frames().items()}

    def markers(self) -> dict[str, np.ndarray]:
        return {label: xyz for leg in self.legs.values() for label, xyz in leg.markers().items()}

    def mass_and_com(self) -> tuple[float, np.ndarray]:
        parts = [leg.mass_and_com() for leg in self.legs.values()]
        m = sum(mass for mass, _ in parts)
        return m, sum(mass * com for mass, com in parts) / m


def solve_chair(pad_poses: Mapping[str, np.ndarray], floor_points: Mapping[str, np.ndarray],
                lengths: LegLengths = LegLengths()) -> ChairState:
    """Both legs from their pad poses and floor points (keys "right", "left")."""
    return ChairState({s: solve_leg(s, pad_poses[s], floor_points[s], lengths) for s in SIDES if s in pad_poses})
