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
    return Reference(subject, t - t0, q, share, sim.settings.box.mass, phases)
