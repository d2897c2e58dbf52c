"""Synthetic marker data for the fitting tests: the real human model, clusters on braces,
1 mm noise and a soft-tissue artefact (STA), with the true joint trajectory.

The clusters are placed here independently of the suite's calibration (which never sees these
positions), on the lateral/posterior skin of each segment at mid-length, markers 6-9 cm apart.
The STA moves each cluster rigidly relative to its bone: a few mm and about a degree,
following the joint angles of the segment's proximal joint, as skin sliding over muscle does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exo_core.models.human import HumanModel, build_human
from exo_core.subject import BUILTIN_SUBJECTS

# (segment, brace centre in the segment frame) - lateral for limbs, posterior for the trunk.
_BRACES = {
    "pelvis": (-0.12, 0.0, 0.08),
    "trunk_mid": (-0.13, 0.0, 0.10),
    "trunk_upper": (-0.12, 0.0, 0.15),
    "head": (0.0, 0.0, 0.16),
    "r_thigh": (0.0, -0.09, -0.22),
    "r_shank": (0.0, -0.06, -0.2),
    "r_foot": (0.08, -0.03, 0.02),
    "l_thigh": (0.0, 0.09, -0.22),
    "l_shank": (0.0, 0.06, -0.2),
    "l_foot": (0.08, 0.03, 0.02),
    "r_upper_arm": (0.0, -0.06, -0.15),
    "r_forearm": (0.0, -0.05, -0.12),
    "l_upper_arm": (0.0, 0.06, -0.15),
    "l_forearm": (0.0, 0.05, -0.12),
}
_SHAPE = np.array([[0.0, 0.0, 0.0], [0.07, 0.0, 0.0], [0.02, 0.0, 0.06]])  # brace triangle


def limb_of(segment: str) -> bool:
    return segment[:2] in ("r_", "l_")


def brace_markers() -> dict[str, np.ndarray]:
    """label -> true marker position in the segment frame; braces tilted to differ."""
    out = {}
    for k, (segment, centre) in enumerate(_BRACES.items()):
        tilt = pin.exp3(np.array([0.0, 0.3 + 0.05 * k, 0.0]))  # in the brace plane
        # Limb braces lie in the sagittal plane (lateral skin), trunk and head ones in the
        # frontal plane (posterior skin).
        facing = np.eye(3) if limb_of(segment) else pin.exp3(np.array([0.0, 0.0, np.pi / 2]))
        pts = (facing @ tilt @ (_SHAPE - _SHAPE.mean(axis=0)).T).T + np.array(centre)
        for i, p in enumerate(pts, start=1):
            out[f"{segment}_{i}"] = p
    return out


@dataclass(frozen=True)
class SynthTrial:
    human: HumanModel
    time: np.ndarray  # (T,)
    q: np.ndarray  # (T, nq) truth
    labels: tuple[str, ...]
    markers: np.ndarray  # (T, N, 3) measured, NaN where occluded
    calibration_end: float


def _motion(human: HumanModel, t: np.ndarray) -> np.ndarray:
    """Static 1 s, then a sit-down-like motion (hip/knee to ~85/~90 deg) with trunk and arm sway."""
    q0 = human.q_neutral()
    q = np.tile(q0, (len(t), 1))
    s = np.clip((t - 1.0) / 2.0, 0.0, 1.0)
    ramp = 0.5 - 0.5 * np.cos(np.pi * s)
    osc = np.sin(2 * np.pi * 0.7 * np.maximum(t - 1.0, 0.0))
    iq = human.idx_q
    for side, sgn in (("r", 1.0), ("l", -1.0)):
        q[:, iq[f"hip_flexion_{side}"]] = 1.45 * ramp + 0.05 * osc
        q[:, iq[f"knee_flexion_{side}"]] = 1.55 * ramp
        q[:, iq[f"ankle_dorsiflexion_{side}"]] = 0.25 * ramp
        q[:, iq[f"hip_adduction_{side}"]] = -0.08 * ramp + 0.03 * osc * sgn
        q[:, iq[f"hip_rotation_{side}"]] = 0.06 * ramp * sgn
        q[:, iq[f"shoulder_flexion_{side}"]] = 0.5 * ramp + 0.2 * osc
        q[:, iq[f"elbow_flexion_{side}"]] = 0.2 + 0.6 * ramp
    q[:, iq["lumbar_flexion"]] = 0.25 * ramp + 0.05 * osc
    q[:, iq["lumbar_bending"]] = 0.04 * osc
    q[:, iq["lumbar_rotation"]] = 0.05 * osc
    q[:, iq["thoracic_flexion"]] = 0.1 * ramp
    q[:, iq["neck_flexion"]] = 0.15 * osc
    # The static trial has every angle at zero.
    q[t < 1.0, iq["elbow_flexion_r"]] = 0.0
    q[t < 1.0, iq["elbow_flexion_l"]] = 0.0
    # Pelvis lowers and moves back as in sitting into the chair, with a slight pitch.
    q[:, 0] += -0.25 * ramp
    q[:, 2] += -0.35 * ramp
    for k in range(len(t)):
        q[k, 3:7] = pin.Quaternion(pin.exp3(np.array([0.0, 0.3 * ramp[k], 0.05 * osc[k]]))).coeffs()
    return q


def make_trial(
    duration: float = 4.0, rate: float = 100.0, noise_m: float = 0.001, sta_m: float = 0.003,
    sta_rad: float = 0.015, occlusion: float = 0.03, seed: int = 0, subject: str = "S1",
) -> SynthTrial:
    rng = np.random.default_rng(seed)
    human = build_human(BUILTIN_SUBJECTS[subject])
    model, data = human.model, human.model.createData()
    t = np.arange(0.0, duration, 1.0 / rate)
    q = _motion(human, t)
    true_local = brace_markers()
    labels = tuple(true_local)
    segments = sorted({label.rsplit("_", 1)[0] for label in labels})
    seg_phase = {s: rng.uniform(0, 2 * np.pi, 6) for s in segments}
    markers = np.empty((len(t), len(labels), 3))
    for k in range(len(t)):
        pin.framesForwardKinematics(model, data, q[k])
        moving = 0.0 if t[k] < 1.0 else min((t[k] - 1.0) / 2.0, 1.0)
        for i, label in enumerate(labels):
            seg = label.rsplit("_", 1)[0]
            ph = seg_phase[seg]
            shift = sta_m * moving * np.sin(ph[:3] + 2.0 * t[k])
            turn = pin.exp3(sta_rad * moving * np.sin(ph[3:] + 1.5 * t[k]))
            centre = np.array(_BRACES[seg])
            local = turn @ (true_local[label] - centre) + centre + shift
            markers[k, i] = data.oMf[model.getFrameId(seg)].act(local)
    markers += rng.normal(0.0, noise_m, markers.shape)
    occluded = rng.random(markers.shape[:2]) < occlusion
    occluded[t < 1.0] &= rng.random(occluded[t < 1.0].shape) < 0.3  # fewer in the static trial
    markers[occluded] = np.nan
    return SynthTrial(human, t, q, labels, markers, calibration_end=1.0)


def joint_errors_deg(human: HumanModel, q_fit: np.ndarray, q_true: np.ndarray) -> dict[str, float]:
    """RMS error per named joint (deg) over the frames given."""
    return {
        name: float(np.degrees(np.sqrt(np.mean((q_fit[:, i] - q_true[:, i]) ** 2))))
        for name, i in human.idx_q.items()
    }
