"""Spinal-lift kinematics: conditions, balance over the feet, the box's path, arm IK."""

from __future__ import annotations

import numpy as np
import pytest

from exo_core.lab.lift import LiftSimulation, LiftTrialSpec, subject_by_id
from exo_core.lab.lift_motion import LiftGeometryError, arm_ik, arm_reach, configuration, LiftPosture


@pytest.fixture(scope="module")
def sims():
    return {(s, c): LiftSimulation(LiftTrialSpec(c, subject_by_id(s), exo=False))
            for s in ("S1", "S4") for c in ("stoop", "free", "squat")}


def _grasp_q(sim):
    return sim.motion.q(np.array([sim.timeline.phase("build_up").start]))[0]


def test_conditions_bend_the_knees_in_order(sims):
    for subject in ("S1", "S4"):
        knees = [_grasp_q(sims[subject, c])[sims[subject, c].human.idx_q["knee_flexion_r"]] for c in ("stoop", "free", "squat")]
        assert knees[0] < knees[1] < knees[2]
    s4 = sims["S4", "stoop"]
    assert _grasp_q(s4)[s4.human.idx_q["knee_flexion_r"]] == 0.0  # seed 001: S4 stoops without knee flexion


@pytest.mark.parametrize("condition", ["stoop", "free", "squat"])
@pytest.mark.parametrize("subject", ["S1", "S4"])
def test_pressure_stays_under_the_feet_and_the_box_rises(sims, subject, condition):
    sim = sims[subject, condition]
    t = np.arange(0.0, sim.timeline.duration, 0.02)
    frames = sim.evaluate(t)
    force, moment = frames.plates["feet"]
    cop_x = sim.plate_origins["feet"][0] - moment[:, 1] / force[:, 2]
    geo = sim.human.geometry
    assert np.all(cop_x > geo.heel_x) and np.all(cop_x < geo.toe_x)
    assert np.all(force[:, 2] > 0.0)
    lifted = frames.box.lifted
    rest_z = sim.motion.handle[2]
    assert np.all(frames.box.position[lifted, 2] >= rest_z - 1e-9)  # never pressed into the pedestal
    assert frames.box.position[-1, 2] > rest_z + 0.3  # carried at the end


def test_arm_ik_puts_the_grip_on_the_target_and_refuses_out_of_reach(sims):
    sim = sims["S1", "stoop"]
    human = sim.human
    posture = LiftPosture(hip_x=-0.2, knee=0.2, pelvis_pitch=0.6, lumbar=0.5, thoracic=0.2)
    shoulder = human.frame_positions(configuration(human, posture)[0], ["r_upper_arm"])[0]
    target = shoulder + np.array([0.25, 0.0, -0.4])
    s, e = arm_ik(human, shoulder, target, float(posture.trunk))
    q = configuration(human, LiftPosture(**{**posture.__dict__, "shoulder": s, "elbow": e}))[0]
    grip = human.frame_positions(q, ["r_grip"])[0]
    assert np.allclose(grip[[0, 2]], target[[0, 2]], atol=1e-12) and e > 0.0
    with pytest.raises(LiftGeometryError):
        arm_ik(human, shoulder, shoulder + np.array([0.0, 0.0, -1.01 * sum(arm_reach(human))]), 0.0)
