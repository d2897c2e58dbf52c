"""The fitted-state message: one spelling for the fitter, the estimator and whoever reads it.

Its own module so that a reader of the message (the interface estimator) does not import the
fitting machinery (fit_session pulls in scipy.signal, ~2 s of CPU at a node's start).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Mapping

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:  # the model module does not depend on this one
    from exo_core.models.human import HumanModel

# EXO_POSE_TOPIC is a sensor_msgs/JointState carrying everything downstream nodes need of one
# fitted frame, so they join nothing by stamp:
# - first the human's joint coordinates by name: position = angle (rad), velocity = rate;
# - then, per fitted frame F, the world-from-F pose as F_x, F_y, F_z, F_qx, F_qy, F_qz, F_qw
#   (the human base `pelvis` first, then each exoskeleton plate segment seen in that frame);
# - then the base velocity pelvis_vx .. pelvis_wz: pinocchio's free-flyer velocity (linear,
#   angular; LOCAL pelvis axes).
# Pose and base-velocity entries hold their value in `position` and 0 in `velocity`.
EXO_POSE_TOPIC = "/exo/pose_fitted"
POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")
BASE_VELOCITY_FIELDS = ("vx", "vy", "vz", "wx", "wy", "wz")
BASE_FRAME = "pelvis"


@dataclass(frozen=True)
class PoseState:
    poses: dict[str, np.ndarray]  # frame -> 4x4 world-from-frame
    base_velocity: np.ndarray | None  # (6,)
    joint_positions: dict[str, float]
    joint_velocities: dict[str, float]


def pack_pose_state(poses: Mapping[str, np.ndarray], base_velocity: np.ndarray,
                    joints: Mapping[str, tuple[float, float]] | None = None
                    ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, positions, velocities) for EXO_POSE_TOPIC from frame -> 4x4 (the base first),
    the base velocity (6) and joint name -> (angle, rate)."""
    joints = dict(joints or {})
    names = list(joints)
    positions = [np.array([a for a, _ in joints.values()], dtype=float)]
    velocities = [np.array([r for _, r in joints.values()], dtype=float)]
    for frame, pose in poses.items():
        names += [f"{frame}_{f}" for f in POSE_FIELDS]
        positions.append(pin.SE3ToXYZQUAT(pin.SE3(pose[:3, :3], pose[:3, 3])))
    names += [f"{BASE_FRAME}_{f}" for f in BASE_VELOCITY_FIELDS]
    positions.append(np.asarray(base_velocity, dtype=float)[:6])
    position = np.concatenate(positions)
    velocity = np.concatenate(velocities + [np.zeros(len(position) - len(joints))])
    return names, position, velocity


def unpack_pose_state(names: list[str], positions: np.ndarray, velocities: np.ndarray | None = None) -> PoseState:
    """Inverse of pack_pose_state."""
    layout = _layout(tuple(names))
    positions = np.asarray(positions)
    poses = {frame: pin.XYZQUATToSE3(positions[index]).homogeneous for frame, index in layout.poses}
    base_velocity = positions[layout.base_velocity] if layout.base_velocity is not None else None
    if velocities is None or len(velocities) == 0:
        rates = np.zeros(len(names))  # a message without rates: at rest
    elif len(velocities) == len(names):
        rates = velocities
    else:
        raise ValueError(f"unpack_pose_state: {len(velocities)} rates for {len(names)} names")
    return PoseState(poses, base_velocity, dict(zip(layout.joints, positions[layout.joint_index].tolist())),
                     dict(zip(layout.joints, np.asarray(rates, dtype=float)[layout.joint_index].tolist())))


@dataclass(frozen=True)
class _Layout:
    """Where a message's names put each pose, the base velocity and the joints."""

    poses: tuple[tuple[str, np.ndarray], ...]  # frame -> indices of its x .. qw
    base_velocity: np.ndarray | None  # indices of pelvis_vx .. pelvis_wz
    joints: tuple[str, ...]
    joint_index: np.ndarray


@lru_cache(maxsize=16)
def _layout(names: tuple[str, ...]) -> _Layout:
    """A fitter publishes one name list throughout: its parsing is made once per list."""
    at = {name: i for i, name in enumerate(names)}
    frames = [n[: -len("_x")] for n in names if n.endswith("_x") and f"{n[:-2]}_qw" in at]
    pose_keys = {f"{frame}_{f}" for frame in frames for f in POSE_FIELDS}
    poses = tuple((frame, np.array([at[f"{frame}_{f}"] for f in POSE_FIELDS])) for frame in frames)
    keys = [f"{BASE_FRAME}_{f}" for f in BASE_VELOCITY_FIELDS]
    base = np.array([at[k] for k in keys]) if all(k in at for k in keys) else None
    joints = tuple(n for n in names if n not in pose_keys and n not in keys)
    return _Layout(poses, base, joints, np.array([at[n] for n in joints], dtype=int))


def state_vector(human: "HumanModel", state: PoseState) -> tuple[np.ndarray, np.ndarray] | None:
    """The model's (q, v) from a fitted-state message (None without the base pose)."""
    if BASE_FRAME not in state.poses:
        return None
    q, v = human.q_neutral(), np.zeros(human.model.nv)
    base = state.poses[BASE_FRAME]
    q[:7] = pin.SE3ToXYZQUAT(pin.SE3(base[:3, :3], base[:3, 3]))
    if state.base_velocity is not None:
        v[:6] = state.base_velocity
    names = tuple(state.joint_positions)
    if names:
        at, iq, iv = _model_indices(human, names)
        q[iq] = np.fromiter(state.joint_positions.values(), float, len(names))[at]
        v[iv] = [state.joint_velocities[names[i]] for i in at.tolist()]
    return q, v


_INDICES: dict[tuple[int, tuple[str, ...]], tuple] = {}


def _model_indices(human: "HumanModel", names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions in `names` of the model's joints, their q indices, their v indices), made once
    per model and name list (a fitter sends one list throughout)."""
    hit = _INDICES.get((id(human), names))
    if hit is None or hit[0] is not human:
        at = [i for i, n in enumerate(names) if n in human.idx_q]
        hit = (human, np.array(at, dtype=int), np.array([human.idx_q[names[i]] for i in at], dtype=int),
               np.array([human.idx_v[names[i]] for i in at], dtype=int))
        if len(_INDICES) > 16:
            _INDICES.clear()
        _INDICES[(id(human), names)] = hit
    return hit[1], hit[2], hit[3]


__all__ = ["EXO_POSE_TOPIC", "POSE_FIELDS", "BASE_VELOCITY_FIELDS", "BASE_FRAME", "PoseState", "pack_pose_state",
           "state_vector", "unpack_pose_state"]
