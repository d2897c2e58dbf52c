"""The reference lift of the design study: the lab's stoop lift of a subject on the planar chain.

Seed 001 tracks recorded lifts (eq. 24, q^REF). Our reference is the lift motion of the
suite's lab for the subject (exo_core.lab.lift_motion: the three phases bend, build-up, lift,
human alone), sampled on the collocation grid from the start of the bend to the end of the
lift, the joint angles mapped one to one to the planar chain (the chain's coordinates are the
human model's right-side sagittal joint angles). It also gives the box schedule: the share of
the box weight in the hands (0 in the bend, the lab's minimum-jerk ramp in the build-up, 1
after lift-off) and the box mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_core.design.planar import JOINTS
from exo_core.lab.lift import LiftSimulation, LiftTrialSpec, subject_by_id
from exo_core.lab.timeline import min_jerk


@dataclass(frozen=True)
class Reference:
    subject_id: str
    t: np.ndarray  # (N,) s, from 0
    q: np.ndarray  # (N, 8) planar chain coordinates, rad
    box_share: np.ndarray  # (N,) fraction of the box weight in the hands
    box_mass: float  # kg
    phases: dict[str, tuple[float, float]]  # bend, build_up, lift (s from t[0])
    start_s: float = 0.0  # where t = 0 lies in its source (the lab trial or the recording), s

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def lab_reference(subject: str, nodes: int, condition: str = "stoop") -> Reference:
    """The lab's lift of `subject` (S1..S5) on `nodes` equally spaced instants."""
    sim = LiftSimulation(LiftTrialSpec(condition, subject_by_id(subject), exo=False))
    bend, build, lift = (sim.timeline.phase(n) for n in ("bend", "build_up", "lift"))
    t = np.linspace(bend.start, lift.end, nodes)
    q3 = sim.motion.q(t)
    q = np.column_stack([q3[:, sim.human.idx_q[j]] for j in JOINTS])
    share = np.where(t > lift.start, 1.0, min_jerk(t, build.start, build.end))
    t0 = bend.start
    phases = {p.name: (p.start - t0, p.end - t0) for p in (bend, build, lift)}
    return Reference(subject, t - t0, q, share, sim.settings.box.mass, phases, start_s=t0)


class ReferenceError(ValueError):
    """A recording whose lift cannot be cut into the three phases; says what was not found."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what, self.problem = what, problem


@dataclass(frozen=True)
class RecordedLift:
    """What a recording gives the reference: fitted joint angles and the box's two forces.

    `t_fit` (T,) s and `q_fit` (T, 8) planar-chain angles (the mean of the sides where the
    contract has two); `t_force` (F,) s, `handle_z` the hands' vertical force on the box,
    `box_plate_z` the box plate's (N)."""

    subject_id: str
    t_fit: np.ndarray
    q_fit: np.ndarray
    t_force: np.ndarray
    handle_z: np.ndarray
    box_plate_z: np.ndarray
    box_mass: float


def recorded_reference(lift: RecordedLift, nodes: int, upright_share: float = 0.02) -> Reference:
    """The reference of a recorded lift: lift-off where the box plate lets go (< 2 % of the
    box weight while the hands hold more than half of it), build-up from the last instant
    before it with the hands' force under 2 % of the weight, the bend from the last upright
    instant before the build-up and the lift to the first upright instant after lift-off;
    upright = hip + lumbar flexion below `upright_share` of its peak (our thresholds)."""
    weight = lift.box_mass * 9.81
    held = lift.handle_z > 0.5 * weight
    free = lift.box_plate_z < 0.02 * weight
    off = np.flatnonzero(held & free)
    if off.size == 0:
        raise ReferenceError("lift-off", "the box plate never lets go while the hands hold the box")
    t_lift = float(lift.t_force[off[0]])
    before = np.flatnonzero((lift.handle_z < 0.02 * weight) & (lift.t_force < t_lift))
    if before.size == 0:
        raise ReferenceError("build-up", "the hands hold the box from the start")
    t_build = float(lift.t_force[before[-1]])
    flexion = lift.q_fit[:, JOINTS.index("hip_flexion_r")] + lift.q_fit[:, JOINTS.index("lumbar_flexion")]
    upright = flexion < upright_share * np.max(flexion)
    start = np.flatnonzero(upright & (lift.t_fit < t_build))
    end = np.flatnonzero(upright & (lift.t_fit > t_lift))
    if start.size == 0 or end.size == 0:
        raise ReferenceError("upright", "no upright posture before the bend or after the lift")
    t0, t1 = float(lift.t_fit[start[-1]]), float(lift.t_fit[end[0]])
    t = np.linspace(t0, t1, nodes)
    q = np.column_stack([np.interp(t, lift.t_fit, lift.q_fit[:, k]) for k in range(lift.q_fit.shape[1])])
    share = np.where(t > t_lift, 1.0, np.clip(np.interp(t, lift.t_force, lift.handle_z) / weight, 0.0, 1.0))
    phases = {"bend": (0.0, t_build - t0), "build_up": (t_build - t0, t_lift - t0), "lift": (t_lift - t0, t1 - t0)}
    return Reference(lift.subject_id, t - t0, q, share, lift.box_mass, phases, start_s=t0)
