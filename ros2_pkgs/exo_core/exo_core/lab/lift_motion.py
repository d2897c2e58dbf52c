"""Kinematics of the spinal lift: the three phases of seed 001 section 4, for the human and the box.

Phase 1 (`bend`): from upright standing the subject bends down until the hands are on the box
handles; phase 2 (`build_up`): the posture holds while the hand force on the handles rises
from 0 to the box weight; phase 3 (`lift`): from lift-off the subject returns upright holding
the box. Before them a static calibration trial (every joint angle 0) and quiet standing, after
them standing with the box (`hold`).

The motion is sagittal and left-right symmetric, feet flat and fixed. A posture is given by
eight channels: hip centre x (MIDH, world), knee flexion, pelvis pitch, lumbar, thoracic and
neck flexion, shoulder and elbow flexion. The legs follow from the knee angle and hip x by
two-link geometry from the fixed ankles. (lab/posture.py gives the legs from the hip *height*
instead; that cannot express straight legs, which the calibration trial needs and the stoop
lift nearly reaches, so the lift uses the knee angle. posture.differentiate is reused.)
Each channel moves between three key postures (standing, grasp, carry) along minimum-jerk
profiles (lab/timeline.py), so velocities and accelerations are continuous and the hands
arrive at the handles at rest: no grasp impulse (seed 001 eq. (26) is not needed).

The grasp posture is solved: the trunk flexion and the hips' shift back are chosen so that
the hands reach the handles with the arms at a set fraction of their length (planar two-link
inverse kinematics of each arm) and the centre of pressure with the box held is at a set
point over the feet. The box stays level; after lift-off its centre of mass (at the handle
height, see config/lab_lift.yaml) moves with the midpoint of the two grip points.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import pinocchio as pin
from scipy.optimize import fsolve

from exo_core.lab.equilibrium import GRAVITY
from exo_core.lab.posture import KinematicTrajectory, differentiate
from exo_core.lab.timeline import Timeline, min_jerk
from exo_core.models.human import SIDES, HumanModel

MOVES: tuple[str, str] = ("bend", "lift")  # the phases in which the posture changes


class LiftGeometryError(ValueError):
    """A lift posture that the body cannot take (hip beyond the legs' reach, box out of reach)."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what, self.problem = what, problem


@dataclass(frozen=True)
class LiftPosture:
    """The eight posture channels (rad, hip_x in m); floats for a key posture, (T,) arrays
    for a motion."""

    hip_x: np.ndarray | float = 0.0
    knee: np.ndarray | float = 0.0
    pelvis_pitch: np.ndarray | float = 0.0
    lumbar: np.ndarray | float = 0.0
    thoracic: np.ndarray | float = 0.0
    neck: np.ndarray | float = 0.0
    shoulder: np.ndarray | float = 0.0
    elbow: np.ndarray | float = 0.0

    @property
    def trunk(self):
        """Upper-trunk pitch from the vertical (positive forward)."""
        return self.pelvis_pitch + self.lumbar + self.thoracic

    def as_arrays(self) -> "LiftPosture":
        return LiftPosture(**{f.name: np.atleast_1d(np.asarray(getattr(self, f.name), float)) for f in fields(self)})


@dataclass(frozen=True)
class GraspStyle:
    """How a subject takes the grasp posture (config/lab_lift.yaml `conditions`, styles)."""

    knee: float  # rad
    lumbar_share: float  # of the trunk flexion
    thoracic_share: float
    neck_share: float
    reach: float  # shoulder-grip distance / arm length
    balance_x: float  # m, centre of pressure ahead of the ankles with the box held


def leg_angles(human: HumanModel, hip_x: np.ndarray, knee: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shank forward tilt (= ankle dorsiflexion, feet flat) and hip height for a hip centre at
    hip_x ahead of the ankles and a knee flexion: hip_x = D sin(sigma - delta) with D the
    hip-ankle distance and delta its angle to the shank."""
    lt, ls = human.segments["r_thigh"].length, human.segments["r_shank"].length
    across, along = lt * np.sin(knee), ls + lt * np.cos(knee)
    dist = np.hypot(across, along)
    if np.any(np.abs(hip_x) >= dist):
        k = int(np.argmax(np.abs(hip_x) / dist))
        raise LiftGeometryError(f"frame {k}", f"hip {hip_x[k]:.3f} m from the ankle beyond the leg's reach {dist[k]:.3f} m")
    shank = np.arctan2(across, along) + np.arcsin(hip_x / dist)
    hip_z = human.geometry.ankle_height + ls * np.cos(shank) + lt * np.cos(shank - knee)
    return shank, hip_z


def configuration(human: HumanModel, posture: LiftPosture) -> np.ndarray:
    """q (T, nq) of a symmetric posture with both feet flat at their standing place."""
    p = posture.as_arrays()
    shank, hip_z = leg_angles(human, p.hip_x, p.knee)
    n = shank.size
    q = np.tile(human.q_neutral(), (n, 1))
    q[:, 0], q[:, 2] = p.hip_x, hip_z
    half = 0.5 * p.pelvis_pitch  # quaternion (x, y, z, w) of a rotation about +y
    q[:, 3:7] = np.column_stack([np.zeros(n), np.sin(half), np.zeros(n), np.cos(half)])
    values = {"lumbar_flexion": p.lumbar, "thoracic_flexion": p.thoracic, "neck_flexion": p.neck}
    for s in SIDES:
        values |= {f"hip_flexion_{s}": p.knee - shank + p.pelvis_pitch, f"knee_flexion_{s}": p.knee,
                   f"ankle_dorsiflexion_{s}": shank, f"shoulder_flexion_{s}": p.shoulder,
                   f"elbow_flexion_{s}": p.elbow}
    for name, value in values.items():
        q[:, human.idx_q[name]] = value
    return q


def arm_reach(human: HumanModel) -> tuple[float, float]:
    """Upper-arm length and elbow-to-grip length (m): the two links of the arm."""
    return human.segments["r_upper_arm"].length, human.geometry.grip


def arm_ik(human: HumanModel, shoulder: np.ndarray, grip: np.ndarray, trunk: float) -> tuple[float, float]:
    """Shoulder and elbow flexion putting the grip point at `grip` (world x, z used) from a
    shoulder at `shoulder`, the upper trunk pitched by `trunk`; the elbow bends forward."""
    upper, lower = arm_reach(human)
    dx, dz = grip[0] - shoulder[0], grip[2] - shoulder[2]
    dist = np.hypot(dx, dz)
    if not abs(upper - lower) < dist < upper + lower:
        raise LiftGeometryError("arm", f"grip {dist:.3f} m from the shoulder, arm reaches {abs(upper - lower):.3f}-{upper + lower:.3f} m")
    elbow = np.pi - np.arccos((upper**2 + lower**2 - dist**2) / (2 * upper * lower))
    at_shoulder = np.arccos((upper**2 + dist**2 - lower**2) / (2 * upper * dist))
    line = np.arctan2(dx, -dz)  # from the downward vertical, positive forward
    return float(line - at_shoulder + trunk), float(elbow)


def _shoulder(human: HumanModel, q: np.ndarray) -> np.ndarray:
    return human.frame_positions(q, ["r_upper_arm"])[0]


def _bent(style: GraspStyle, hip_x: float, flexion: float) -> LiftPosture:
    """Legs and trunk of a grasp candidate: `flexion` = upper-trunk pitch, split by the style."""
    return LiftPosture(hip_x=hip_x, knee=style.knee, lumbar=style.lumbar_share * flexion,
                       thoracic=style.thoracic_share * flexion,
                       pelvis_pitch=(1.0 - style.lumbar_share - style.thoracic_share) * flexion,
                       neck=-style.neck_share * flexion)


def _arms_toward(human: HumanModel, body: LiftPosture, target: np.ndarray) -> LiftPosture:
    """Arms reaching for `target`; beyond reach (while a solver iterates) straight toward it,
    which joins the inverse kinematics continuously at full reach."""
    shoulder = _shoulder(human, configuration(human, body)[0])
    dx, dz = target[0] - shoulder[0], target[2] - shoulder[2]
    if np.hypot(dx, dz) < sum(arm_reach(human)):
        s, e = arm_ik(human, shoulder, target, float(body.trunk))
    else:
        s, e = float(np.arctan2(dx, -dz) + body.trunk), 0.0
    return replace(body, shoulder=s, elbow=e)


def grasp_posture(human: HumanModel, style: GraspStyle, handle: np.ndarray, box_mass: float) -> LiftPosture:
    """Solve hip x and trunk flexion for reach and balance (module docstring)."""
    reach = style.reach * sum(arm_reach(human))
    data = human.model.createData()

    def residual(x: np.ndarray) -> np.ndarray:
        body = _arms_toward(human, _bent(style, *x), handle)
        q = configuration(human, body)[0]
        shoulder = _shoulder(human, q)
        com, mass = pin.centerOfMass(human.model, data, q), data.mass[0]
        cop = (mass * com[0] + box_mass * handle[0]) / (mass + box_mass)  # the box held, at rest
        return np.array([np.hypot(*(handle - shoulder)[[0, 2]]) - reach, cop - style.balance_x])

    solution, _, ok, message = fsolve(residual, np.array([-0.1, 1.2]), full_output=True)
    if ok != 1 or np.max(np.abs(residual(solution))) > 1e-9:
        raise LiftGeometryError(f"grasp of {human.subject.id}", f"no posture reaches the handle at {handle}: {message}")
    return _arms_toward(human, _bent(style, *solution), handle)


@dataclass(frozen=True)
class LiftMotion:
    """The human's motion over the trial and where the box is."""

    human: HumanModel
    timeline: Timeline
    stand: LiftPosture
    grasp: LiftPosture
    carry: LiftPosture
    handle: np.ndarray  # box COM = grip midpoint at rest on the pedestal (world)

    def posture(self, t: np.ndarray) -> LiftPosture:
        bend, lift = (self.timeline.phase(name) for name in MOVES)
        s1, s3 = min_jerk(t, bend.start, bend.end), min_jerk(t, lift.start, lift.end)
        return LiftPosture(**{f.name: getattr(self.stand, f.name)
                              + (getattr(self.grasp, f.name) - getattr(self.stand, f.name)) * s1
                              + (getattr(self.carry, f.name) - getattr(self.grasp, f.name)) * s3
                              for f in fields(LiftPosture)})

    def q(self, t: np.ndarray) -> np.ndarray:
        return configuration(self.human, self.posture(np.asarray(t, float)))

    def trajectory(self, t: np.ndarray) -> KinematicTrajectory:
        return differentiate(self.q, np.asarray(t, float))


@dataclass(frozen=True)
class BoxLoads:
    """Per frame (T, 3), world: box COM and its acceleration, the force of the hands on the
    box (applied at the grip midpoint = box COM) and the pedestal's (box plate's) force on
    the box; `lifted` (T,) where the box has left the pedestal."""

    position: np.ndarray
    acceleration: np.ndarray
    handle_force: np.ndarray
    support_force: np.ndarray
    lifted: np.ndarray


def grip_kinematics(human: HumanModel, traj: KinematicTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint of the two grip points and its (classical) acceleration, world, (T, 3) each."""
    model, data = human.model, human.model.createData()
    ids = [human.frame_id(f"{s}_grip") for s in SIDES]
    pos, acc = np.zeros((traj.q.shape[0], 3)), np.zeros((traj.q.shape[0], 3))
    for k in range(traj.q.shape[0]):
        pin.forwardKinematics(model, data, traj.q[k], traj.v[k], traj.a[k])
        for fid in ids:
            pos[k] += 0.5 * pin.updateFramePlacement(model, data, fid).translation
            acc[k] += 0.5 * pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
    return pos, acc


def box_loads(motion: LiftMotion, t: np.ndarray, traj: KinematicTrajectory, box_mass: float) -> BoxLoads:
    """Phase 2: the hands take the box weight along a minimum-jerk ramp while the box rests;
    phase 3: the hands carry the box, F = m (a - g), and the pedestal carries nothing. Both
    give F = m g at lift-off with zero box acceleration, so the forces are continuous."""
    build, lift = motion.timeline.phase("build_up"), motion.timeline.phase("lift")
    lifted = np.asarray(t, float) > lift.start
    grip, grip_acc = grip_kinematics(motion.human, traj)
    position = np.where(lifted[:, None], grip, motion.handle[None, :])
    acceleration = np.where(lifted[:, None], grip_acc, 0.0)
    weight = -box_mass * GRAVITY
    resting_share = min_jerk(t, build.start, build.end)[:, None] * weight[None, :]
    handle = np.where(lifted[:, None], box_mass * (acceleration - GRAVITY[None, :]), resting_share)
    support = np.where(lifted[:, None], 0.0, weight[None, :] - handle)
    return BoxLoads(position, acceleration, handle, support, lifted)
