"""Synthetic but realistic chairless-chair recruitment frames, for the solver benchmark and
tests until recorded demo frames exist.

A 29-DoF Pinocchio body (free-flyer pelvis; 3-DoF lumbar, hips and shoulders; knees, elbows;
2-DoF ankles) with de Leva (1996, male) mass fractions, seated on both pads of the chair:
hips ~85 deg, knees ~80 deg flexed, small sway from frame to frame. d is the static generalized
gravity force; the seat VFPs (full 40 x 20 grid, ~75 % of cells loaded, elliptical footprint),
5 x 3 sole nodes per foot, the physiological muscles of config/muscles.yaml, torque generators
on the coordinates no muscle crosses, and the pelvis residuals share it. The seat / feet split
is left to the recruitment, as in seed 000.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exo_core.estimation.contact import (
    ContactConfig, load_contact_config, rigid_contact_block, seat_contacts, sole_contacts,
)
from exo_core.devices.seat_pad import MAT_COLS, MAT_ROWS
from exo_core.estimation.muscles import load_muscles, muscle_block, torque_generator_block
from exo_core.estimation.recruitment import RecruitmentProblem, ResidualSettings, build_problem, residual_block

# de Leva 1996, male, fractions of body mass (trunk = MPT + UPT + head).
MASS_FRACTION = {"pelvis": 0.1117, "trunk": 0.1633 + 0.1596 + 0.0694, "upper_arm": 0.0271,
                 "forearm": 0.0162 + 0.0061, "thigh": 0.1416, "shank": 0.0433, "foot": 0.0137}
SIDES = {"r": -1.0, "l": 1.0}
# Pad frame in the thigh frame: x along the thigh toward the knee, z into the thigh (anterior);
# rear edge 2 cm below the hip joint centre along the thigh, as devices.yaml pad_rear_from_hip.
PAD_IN_THIGH = pin.SE3(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([-0.07, 0.0, -0.02]))
TORQUE_COORDINATES = tuple(
    ["lumbar_bending", "lumbar_rotation"]
    + [f"{c}_{s}" for s in SIDES for c in ("hip_adduction", "hip_rotation", "ankle_inversion",
                                           "shoulder_flexion", "shoulder_adduction", "shoulder_rotation",
                                           "elbow_flexion")]
)
TORQUE_STRENGTH_NM = 100.0  # project choice, weak enough that muscles and contacts do the work
SEATED = {"hip_flexion": 1.48, "knee_flexion": 1.40, "ankle_dorsiflexion": 0.10, "lumbar_flexion": 0.15,
          "shoulder_flexion": 0.35, "elbow_flexion": 1.0}


@dataclass(frozen=True)
class SyntheticBody:
    model: pin.Model
    coordinate_index: dict[str, int]  # coordinate -> index in v
    mass: float


def _segment(model, parent, name, placement, axes, mass, com, length):
    jid = parent
    for k, (coord, axis) in enumerate(axes):
        jid = model.addJoint(jid, pin.JointModelRevoluteUnaligned(np.array(axis, float)),
                             placement if k == 0 else pin.SE3.Identity(), coord)
    rod = mass * length**2 / 12.0
    model.appendBodyToJoint(jid, pin.Inertia(mass, np.array(com, float), np.diag([rod, rod, 1e-3 * mass])),
                            pin.SE3.Identity())
    model.addFrame(pin.Frame(name, jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return jid


def build_body(mass: float = 73.8) -> SyntheticBody:
    """The seed 000 subject's mass (73.8 kg) by default."""
    m = pin.Model()
    fm = {k: v * mass for k, v in MASS_FRACTION.items()}
    root = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    m.appendBodyToJoint(root, pin.Inertia(fm["pelvis"], np.array([0, 0, 0.05]), np.eye(3) * 0.1), pin.SE3.Identity())
    m.addFrame(pin.Frame("pelvis", root, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    trunk = _segment(m, root, "trunk", pin.SE3(np.eye(3), np.array([0, 0, 0.10])),
                     [("lumbar_flexion", (0, 1, 0)), ("lumbar_bending", (1, 0, 0)), ("lumbar_rotation", (0, 0, 1))],
                     fm["trunk"], (0, 0, 0.25), 0.5)
    for s, y in SIDES.items():
        arm = _segment(m, trunk, f"{s}_upper_arm", pin.SE3(np.eye(3), np.array([0, 0.18 * y, 0.45])),
                       [(f"shoulder_flexion_{s}", (0, -1, 0)), (f"shoulder_adduction_{s}", (-y, 0, 0)),
                        (f"shoulder_rotation_{s}", (0, 0, 1))], fm["upper_arm"], (0, 0, -0.14), 0.28)
        _segment(m, arm, f"{s}_forearm", pin.SE3(np.eye(3), np.array([0, 0, -0.28])),
                 [(f"elbow_flexion_{s}", (0, -1, 0))], fm["forearm"], (0, 0, -0.15), 0.3)
        thigh = _segment(m, root, f"{s}_thigh", pin.SE3(np.eye(3), np.array([0, 0.085 * y, -0.07])),
                         [(f"hip_flexion_{s}", (0, -1, 0)), (f"hip_adduction_{s}", (-y, 0, 0)),
                          (f"hip_rotation_{s}", (0, 0, 1))], fm["thigh"], (0, 0, -0.18), 0.40)
        m.addFrame(pin.Frame(f"exo_{s}_seat", thigh, PAD_IN_THIGH, pin.FrameType.OP_FRAME))
        shank = _segment(m, thigh, f"{s}_shank", pin.SE3(np.eye(3), np.array([0, 0, -0.40])),
                         [(f"knee_flexion_{s}", (0, 1, 0))], fm["shank"], (0, 0, -0.18), 0.40)
        _segment(m, shank, f"{s}_foot", pin.SE3(np.eye(3), np.array([0, 0, -0.40])),
                 [(f"ankle_dorsiflexion_{s}", (0, -1, 0)), (f"ankle_inversion_{s}", (-y, 0, 0))],
                 fm["foot"], (0.06, 0, -0.04), 0.2)
    index = {m.names[j]: m.joints[j].idx_v for j in range(2, m.njoints)}
    return SyntheticBody(m, index, mass)


def seated_configuration(body: SyntheticBody, sway: float) -> np.ndarray:
    """q of the seated posture with a sway (rad) on hips and knees; feet 8 cm above the floor."""
    q = pin.neutral(body.model)
    for coord, angle in SEATED.items():
        for name in (coord, f"{coord}_r", f"{coord}_l"):
            if name in body.coordinate_index:
                q[body.coordinate_index[name] + 1] = angle + sway  # free flyer: nq = nv + 1
    data = body.model.createData()
    pin.framesForwardKinematics(body.model, data, q)
    ankle_z = np.mean([data.oMf[body.model.getFrameId(f"{s}_foot")].translation[2] for s in SIDES])
    q[2] += 0.08 - ankle_z
    return q


def seat_pressure(rng: np.random.Generator, scale: float) -> np.ndarray:
    """An elliptical footprint over the mat (~75 % of cells), a few cells unloaded at random."""
    i, j = np.meshgrid(np.arange(MAT_ROWS), np.arange(MAT_COLS), indexing="ij")
    u, v = (i + 0.5) / MAT_ROWS - 0.5, (j + 0.5) / MAT_COLS - 0.5
    inside = (u / (0.5 * scale)) ** 2 + (v / (0.5 * scale)) ** 2 < 1.0
    return np.where(inside & (rng.random(inside.shape) > 0.03), 2.0e4 * (1.2 - u), 0.0)


def chair_frame(body: SyntheticBody, q: np.ndarray, pressures: dict[str, np.ndarray],
                contact: ContactConfig, residuals: ResidualSettings = ResidualSettings()) -> RecruitmentProblem:
    model, data = body.model, body.model.createData()
    nv = model.nv
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    d = pin.rnea(model, data, q, np.zeros(nv), np.zeros(nv))

    def frame(name):
        fid = model.getFrameId(name)
        J6 = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return data.oMf[fid], J6

    angles = {name: q[i + 1] for name, i in body.coordinate_index.items()}
    blocks = [muscle_block(load_muscles(), angles, body.coordinate_index, nv),
              torque_generator_block(TORQUE_COORDINATES, TORQUE_STRENGTH_NM, body.coordinate_index, nv)]
    for s, side in (("r", "right"), ("l", "left")):
        pose, J6 = frame(f"exo_{s}_seat")
        pads = seat_contacts(side, pressures[s], pose.rotation, pose.translation, contact)
        blocks.append(rigid_contact_block(pads, J6, pose.translation))
    for s, side in (("r", "right"), ("l", "left")):
        pose, J6 = frame(f"{s}_foot")
        heel = pose.translation + np.array([-0.06, 0.0, 0.0])
        soles = sole_contacts(side, heel, 0.0, body.mass, contact)
        blocks.append(rigid_contact_block(soles, J6, pose.translation))
    _, J_pelvis = frame("pelvis")
    blocks.append(residual_block(J_pelvis, residuals))
    return build_problem(d, blocks)


def synthetic_chair_frames(n_frames: int, seed: int = 0, rate_hz: float = 60.0) -> list[RecruitmentProblem]:
    """Consecutive 60 Hz frames: 0.3 Hz sway of +-1.5 deg, pressure footprint breathing by +-3 %."""
    rng = np.random.default_rng(seed)
    body, contact = build_body(), load_contact_config()
    frames = []
    for k in range(n_frames):
        phase = 2 * np.pi * 0.3 * k / rate_hz
        q = seated_configuration(body, np.deg2rad(1.5) * np.sin(phase))
        scale = 1.0 + 0.03 * np.sin(1.7 * phase)
        frames.append(chair_frame(body, q, {"r": seat_pressure(rng, scale), "l": seat_pressure(rng, scale)}, contact))
    return frames


def sparse_chair_frame(cells_per_pad: int, seed: int = 0, sway: float = 0.0) -> RecruitmentProblem:
    """One seated frame with only `cells_per_pad` loaded cells per pad (drawn inside the
    footprint): the realistic structure at a size every reference solver handles quickly."""
    rng = np.random.default_rng(seed)
    body = build_body()
    pressures = {}
    for s in SIDES:
        full = seat_pressure(rng, 1.0).reshape(-1)
        keep = rng.choice(np.flatnonzero(full > 0), size=cells_per_pad, replace=False)
        sparse = np.zeros_like(full)
        sparse[keep] = full[keep]
        pressures[s] = sparse.reshape(MAT_ROWS, MAT_COLS)
    return chair_frame(body, seated_configuration(body, sway), pressures, load_contact_config())
