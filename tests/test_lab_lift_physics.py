"""Spinal-lift scenario: Newton-Euler closure, box loads, exo load path, calibration, encoders.

Recordings run with the plates at 250 Hz (the contract's lowest rate) to keep the tests fast;
the physics is evaluated at each instant, so the rate changes nothing checked here.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from exo_core.lab.equilibrium import GRAVITY
from exo_core.lab.lift import LiftTrialSpec, subject_by_id
from exo_core.lab.lift_session import record_lift
from exo_core.lab.settings import lab_settings

REL = 1e-6  # relative Newton-Euler tolerance (of the system's weight, and weight x 1 m)


def fast_lab():
    lab = lab_settings()
    clocks = dict(lab.sensors.clocks)
    clocks["plates"] = replace(clocks["plates"], rate_hz=250.0)
    return replace(lab, sensors=replace(lab.sensors, clocks=clocks))


@pytest.fixture(scope="module")
def worn():
    return record_lift(LiftTrialSpec("stoop", subject_by_id("S1"), seed=3, exo=True), lab=fast_lab())


@pytest.fixture(scope="module")
def bare():
    return record_lift(LiftTrialSpec("stoop", subject_by_id("S1"), seed=3, exo=False), lab=fast_lab())


def augmented_model(sim) -> pin.Model:
    """The human with every exo part appended to the joint it rides with: an independent
    route to the momentum of human + exo (Pinocchio's own composite dynamics)."""
    model = pin.Model(sim.human.model)
    if sim.worn is not None:
        for attachment, inertia in sim.worn.inertias.values():
            model.appendBodyToJoint(attachment.joint, inertia, attachment.placement)
    return model


def box_grip(sim, times: np.ndarray) -> np.ndarray:
    """Midpoint of the grip points by forward kinematics (the box COM once lifted)."""
    return np.array([sim.human.frame_positions(qk, ["r_grip", "l_grip"]).mean(axis=0) for qk in sim.motion.q(times)])


def box_acceleration_fd(sim, t: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Box COM acceleration by central differences of the grip midpoint (after lift-off)."""
    return (box_grip(sim, t + h) - 2.0 * box_grip(sim, t) + box_grip(sim, t - h)) / h**2


@pytest.mark.parametrize("case", ["worn", "bare"])
def test_plates_close_newton_euler_for_human_exo_and_box(case, request):
    recording, sim = request.getfixturevalue(case)
    a = recording.truth.arrays
    t = a["plate_time"]
    traj = sim.motion.trajectory(t)
    model = augmented_model(sim)
    data = model.createData()
    mass = sum(i.mass for i in model.inertias)
    box_mass = float(a["box_mass"])
    lifted = t > sim.timeline.phase("lift").start
    box_acc = np.where(lifted[:, None], box_acceleration_fd(sim, t), 0.0)
    weight = (mass + box_mass) * -GRAVITY[2]
    box_position = np.where(lifted[:, None], box_grip(sim, t), sim.motion.handle[None, :])
    worst_f = worst_m = 0.0
    for k in range(t.size):
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, traj.q[k], traj.v[k], traj.a[k])
        com = data.com[0].copy()
        rate_f = dh.linear + box_mass * box_acc[k]
        box_pos = box_position[k]
        rate_m = dh.angular + np.cross(com, dh.linear) + np.cross(box_pos, box_mass * box_acc[k])
        grav_f = (mass + box_mass) * GRAVITY
        grav_m = np.cross(com, mass * GRAVITY) + np.cross(box_pos, box_mass * GRAVITY)
        ext_f = a["feet_force"][k] + a["box_force"][k]
        ext_m = (a["feet_moment"][k] + np.cross(sim.plate_origins["feet"], a["feet_force"][k])
                 + a["box_moment"][k] + np.cross(sim.plate_origins["box"], a["box_force"][k]))
        worst_f = max(worst_f, np.max(np.abs(ext_f + grav_f - rate_f)))
        worst_m = max(worst_m, np.max(np.abs(ext_m + grav_m - rate_m)))
    assert worst_f <= REL * weight
    assert worst_m <= REL * weight * 1.0


@pytest.mark.parametrize("case", ["worn", "bare"])
def test_human_alone_closes_with_feet_hands_and_interfaces(case, request):
    recording, sim = request.getfixturevalue(case)
    residual = recording.truth.arrays["root_residual"]
    assert np.max(np.abs(residual)) <= REL * sim.spec.subject.mass * 9.81


def test_exo_interfaces_carry_the_exo(worn):
    """Sum of the interface wrenches the human exerts on the exo = exo momentum rate - weight,
    with the exo's momentum from the augmented model minus the human's."""
    recording, sim = worn
    t = recording.truth.arrays["time"][::7]
    frames = sim.evaluate(t)
    full, bare_model = augmented_model(sim), sim.human.model
    exo_mass = sim.worn.mass
    assert exo_mass == pytest.approx(6.7, abs=1e-12)  # seed 001 section 3.2
    for k in range(t.size):
        q, v, acc = frames.traj.q[k], frames.traj.v[k], frames.traj.a[k]
        d_full, d_bare = full.createData(), bare_model.createData()
        h_full = pin.computeCentroidalMomentumTimeVariation(full, d_full, q, v, acc)
        h_bare = pin.computeCentroidalMomentumTimeVariation(bare_model, d_bare, q, v, acc)
        lin = h_full.linear - h_bare.linear
        ang = (h_full.angular + np.cross(d_full.com[0], h_full.linear)) - (h_bare.angular + np.cross(d_bare.com[0], h_bare.linear))
        exo_com = (d_full.mass[0] * d_full.com[0] - d_bare.mass[0] * d_bare.com[0]) / exo_mass
        need_f = lin - exo_mass * GRAVITY
        need_m = ang - np.cross(exo_com, exo_mass * GRAVITY)
        from_human_f = -sum(f[k] for f, _ in frames.exo_loads.on_human.values())
        from_human_m = -sum(m[k] for _, m in frames.exo_loads.on_human.values())
        assert np.max(np.abs(from_human_f - need_f)) <= REL * exo_mass * 9.81
        assert np.max(np.abs(from_human_m - need_m)) <= REL * exo_mass * 9.81


def test_box_plate_and_handles_share_the_box_weight_until_lift_off(worn):
    recording, sim = worn
    a = recording.truth.arrays
    t, box_weight = a["plate_time"], float(a["box_mass"]) * 9.81
    resting = t <= sim.timeline.phase("lift").start
    total = a["box_force"] + a["handle_force"]
    assert np.allclose(total[resting], [0.0, 0.0, box_weight], atol=1e-9)
    assert np.all(a["box_force"][~resting] == 0.0) and np.all(a["box_moment"][~resting] == 0.0)
    build = sim.timeline.phase("build_up")
    before = t < build.start
    assert np.all(a["handle_force"][before] == 0.0)  # phase 1: no hand force
    ramp = a["handle_force"][(t >= build.start) & resting, 2]
    assert np.all(np.diff(ramp) >= 0.0) and ramp[-1] == pytest.approx(box_weight, rel=1e-6)
    # After lift-off the hands carry the box: F = m (a - g), a from differences of the grips.
    lifted_t = t[~resting][::10]
    expected = float(a["box_mass"]) * (box_acceleration_fd(sim, lifted_t) - GRAVITY)
    assert np.allclose(a["handle_force"][~resting][::10], expected, atol=1e-4)


def test_hands_reach_the_handles_and_feet_stay_flat(worn):
    _, sim = worn
    grasp = sim.timeline.phase("build_up")
    t = np.linspace(grasp.start, grasp.end, 5)
    q = sim.motion.q(t)
    for qk in q:
        grips = sim.human.frame_positions(qk, ["r_grip", "l_grip"])
        assert np.allclose(grips.mean(axis=0), sim.motion.handle, atol=1e-9)
    model, data = sim.human.model, sim.human.model.createData()
    fid = sim.human.frame_id("r_foot")
    poses = []
    for qk in sim.motion.q(np.linspace(0.0, sim.timeline.duration, 40)):
        pin.framesForwardKinematics(model, data, qk)
        poses.append(data.oMf[fid].homogeneous.copy())
    assert np.allclose(poses, poses[0], atol=1e-9)


def test_calibration_window_is_static_with_every_joint_at_zero(worn, bare):
    for recording, sim in (worn, bare):
        a = recording.truth.arrays
        info = recording.streams.info
        in_cal = (a["time"] >= info["calibration"]["start"]) & (a["time"] <= info["calibration"]["end"])
        assert in_cal.sum() > 100 and np.all(a["q"][in_cal] == 0.0)
        plate_cal = a["plate_time"] <= info["calibration"]["end"]
        carried = (sim.spec.subject.mass + float(a["exo_mass"])) * 9.81
        assert np.allclose(a["feet_force"][plate_cal], [0.0, 0.0, carried], atol=1e-6)


def test_exo_off_leaves_no_exo_channels_and_plates_carry_human_and_box(worn, bare):
    rec_worn, _ = worn
    rec_bare, _ = bare
    assert "/exo/joint_states" not in rec_bare.streams.streams
    assert not any(label.startswith("exo_") for label in rec_bare.streams.streams["/mocap/markers"].labels)
    worn_labels = rec_worn.streams.streams["/mocap/markers"].labels
    for seg in ("exo_pelvis", "exo_r_thigh_cuff", "exo_l_thigh_cuff", "exo_torso_plate"):
        assert all(f"{seg}_{k}" in worn_labels for k in (1, 2, 3))
    # The exo's 6.7 kg load the feet (it does not touch the floor), nothing else differs in statics.
    a_w, a_b = rec_worn.truth.arrays, rec_bare.truth.arrays
    assert np.allclose(a_w["feet_force"][0, 2] - a_b["feet_force"][0, 2], 6.7 * 9.81, atol=1e-9)
    assert np.array_equal(a_w["box_force"], a_b["box_force"]) and np.array_equal(a_w["handle_force"], a_b["handle_force"])
