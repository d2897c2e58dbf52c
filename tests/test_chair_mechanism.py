"""The chairless chair as a mechanism in the estimator (exo_core.estimation.chair_legs, issue 10).

Each leg is a rigid body (knee locked) standing on a small foot. Checked here:
- the leg's statics against an independent peer: a MuJoCo model of the same leg (pad, upper
  and lower half with the masses of config/devices.yaml) loaded with the estimated pad forces
  (reacted) and the estimated floor reaction needs no generalized force to stay at rest
  (mj_inverse), so the estimator's leg rows are the leg's equilibrium;
- the floor reaction stays inside the foot's support and friction cone;
- a pad whose load line misses the foot cannot carry the load (the chair is a strut, not a wall).
The frames are the lab's quiet sitting of subject S3 (kinematics, pads, legs, mats as inputs;
nothing here is tuned to them).
"""

import functools

import mujoco
import numpy as np
import pytest

from exo_core.estimation.chair_legs import load_foot_config
from exo_core.estimation.estimator import EstimatorSettings, FrameInput, InterfaceEstimator
from exo_core.models.chair import PAD_JOINT, apply, body_inertias, floor_point_in_leg_plane, solve_leg
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

SIDES = ("right", "left")


@functools.lru_cache(maxsize=None)
def lab_frame(condition: str, subject_id: str = "S3"):
    from exo_core.lab.chair import ChairSimulation, ChairTrialSpec
    from exo_core.lab.effects import Effects
    from exo_core.lab.settings import lab_settings

    subject = BUILTIN_SUBJECTS[subject_id]
    sim = ChairSimulation(ChairTrialSpec(condition, subject, Effects(), 3, 15.0), lab_settings(),
                          np.random.default_rng(1))
    frames = sim.evaluate(np.array([11.0]), keep_pressure=True)
    zero = np.zeros(frames.traj.v.shape[1])
    legs = sim.chair_state(frames.pads, 0).legs
    frame = FrameInput(0, frames.traj.q[0], zero, zero, {s: frames.pads.pose(s, 0) for s in SIDES},
                       {s: frames.fields[s].pressure[0] for s in SIDES}, dict(sim.plate_origins), legs=legs)
    return subject, frame


@pytest.fixture(scope="module")
def solved():
    subject, frame = lab_frame("comfort")
    estimator = InterfaceEstimator(build_human(subject), EstimatorSettings.from_config(mode="predictive"))
    return frame, estimator.estimate(frame)


def _leg_mjcf(leg) -> str:
    """One leg as a free MuJoCo body: the pad as a box, the halves as capsules (masses and COMs
    of models/chair.body_inertias, placed from the leg's world frames)."""
    parts = body_inertias(leg.lengths)
    seat_mass, seat_com, _ = parts["seat"]
    seat = apply(leg.pad_pose, seat_com)
    joint = apply(leg.pad_pose, PAD_JOINT)
    knee = leg.upper_pose[:3, 3]
    foot = leg.floor_point
    f = lambda v: " ".join(f"{x:.9f}" for x in v)  # noqa: E731
    return f"""<mujoco><option gravity="0 0 -9.81"/><worldbody><body name="leg"><freejoint/>
      <geom type="box" size="0.1 0.05 0.015" pos="{f(seat)}" mass="{seat_mass}"/>
      <geom type="capsule" size="0.015" fromto="{f(joint)} {f(knee)}" mass="{parts['upper'][0]}"/>
      <geom type="capsule" size="0.015" fromto="{f(knee)} {f(foot)}" mass="{parts['lower'][0]}"/>
    </body></worldbody></mujoco>"""


def test_leg_statics_agree_with_a_mujoco_model_of_the_same_leg(solved):
    frame, estimate = solved
    assert estimate.diagnostics.chair_legs == 2 and estimate.diagnostics.status == "optimal"
    for side in SIDES:
        leg = frame.legs[side]
        model = mujoco.MjModel.from_xml_string(_leg_mjcf(leg))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        pad = estimate.pads[side].wrench  # of the pad on the human
        ground = estimate.chair_ground[side]  # of the floor on the leg, about the world origin
        slack = estimate.diagnostics.chair_residuals[side]  # the leg's weak residual, about its floor point
        force = -pad.force + ground.force + slack[:3]
        moment = -pad.shifted(np.zeros(3)).moment + ground.moment + slack[3:] + np.cross(leg.floor_point, slack[:3])
        applied = np.zeros(model.nv)
        mujoco.mj_applyFT(model, data, force, moment, np.zeros(3), 1, applied)
        data.qacc[:] = 0.0
        mujoco.mj_inverse(model, data)  # the external generalized force rest under gravity needs
        load = np.linalg.norm(pad.force)
        assert load > 100.0  # the leg really carries the seat
        assert np.max(np.abs(data.qfrc_inverse - applied)) < 1e-6 * load, (data.qfrc_inverse, applied)
        assert np.max(np.abs(slack)) < 1e-3 * load  # and the leg stands on its foot, not on its residual
        # and the leg's weight is what MuJoCo has
        assert np.isclose(mujoco.mj_getTotalmass(model), leg.mass_and_com()[0])


def test_floor_reaction_stays_in_the_foot_support_and_friction_cone(solved):
    frame, estimate = solved
    foot = load_foot_config()
    for side in SIDES:
        leg = frame.legs[side]
        ground = estimate.chair_ground[side].shifted(leg.floor_point)
        fz = ground.force[2]
        assert fz > 0
        assert np.hypot(*ground.force[:2]) <= np.sqrt(2) * foot.friction_coefficient * fz + 1e-9
        cop = np.array([-ground.moment[1], ground.moment[0]]) / fz  # about the floor point
        half = 0.5 * np.array([foot.grid.length, foot.grid.width])
        assert np.all(np.abs(cop) <= np.hypot(*half) + 1e-9), cop


def test_the_seat_load_follows_the_chair_foot():
    """The chair is a strut on a small foot, not a wall: moving both floor points along the leg
    plane moves the seat's CoP with them and changes the support (a foot nearer the body's COM,
    ahead, carries more). A pad fixed to the world would ignore where the foot stands."""
    subject, frame = lab_frame("comfort")
    estimator = InterfaceEstimator(build_human(subject), EstimatorSettings.from_config(mode="predictive"))
    support, cop = [], []
    for dx in (-0.05, 0.0, 0.05):
        moved = {}
        for s in SIDES:
            leg = frame.legs[s]
            foot = floor_point_in_leg_plane(frame.pad_poses[s], leg.floor_point[0] + dx, leg.floor_point[2])
            moved[s] = solve_leg(s, frame.pad_poses[s], foot, leg.lengths)
        e = estimator.estimate(FrameInput(**{**frame.__dict__, "legs": moved}))
        assert e.diagnostics.status == "optimal"
        support.append(e.support_pct)
        cop.append(np.mean([p.cop[0] for p in e.pads.values()]))
    assert np.all(np.diff(support) > 3.0), support
    assert np.all(np.diff(cop) > 0.01), cop  # mat x grows toward the front edge
