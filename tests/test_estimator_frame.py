"""One frame through exo_core.estimation.estimator: equilibrium, outputs consistent with each other.

The frame is a quiet seated posture of subject C1 built with the lab's posture map, the pads
placed under the thighs by the chair model, and a measured mat image loaded on a known area.
"""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from exo_core.devices.seat_pad import CELL_AREA_M2, CELL_PITCH_M
from exo_core.estimation.estimator import EstimationError, EstimatorSettings, FrameInput, InterfaceEstimator
from exo_core.models.chair import pad_offset_on_thigh, pad_pose_from_thigh
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

G = 9.81


@pytest.fixture(scope="module")
def human():
    return build_human(BUILTIN_SUBJECTS["C1"])


def seated_q(human, thigh: float, shank: float, pelvis_pitch: float = 0.0, lumbar: float = 0.0) -> np.ndarray:
    """A symmetric seated posture, feet flat on the floor: thigh and shank angles from the
    downward vertical (positive forward; a negative shank puts the knee ahead of the ankle)."""
    q = human.q_neutral()
    half = 0.5 * pelvis_pitch
    q[3:7] = [0.0, np.sin(half), 0.0, np.cos(half)]
    for s in ("r", "l"):
        q[human.idx_q[f"hip_flexion_{s}"]] = thigh + pelvis_pitch
        q[human.idx_q[f"knee_flexion_{s}"]] = thigh - shank
        q[human.idx_q[f"ankle_dorsiflexion_{s}"]] = -shank
    q[human.idx_q["lumbar_flexion"]] = lumbar
    soles = [n for n in human.contact_points if "_sole_" in n]
    low = human.frame_positions(q, soles)
    q[0] -= 0.5 * (low[:, 0].min() + low[:, 0].max()) - 0.07  # feet over the plate
    q[2] -= low[:, 2].min()
    return q


def seated_frame(human, pressure: np.ndarray, thigh=1.45, shank=-0.14, pelvis_pitch=-0.1, lumbar=0.15,
                 pad_pitch=0.0, joint_motion: bool = False) -> FrameInput:
    q = seated_q(human, thigh, shank, pelvis_pitch, lumbar)
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, q)
    offset = pad_offset_on_thigh(human.geometry.thigh_posterior_depth)
    poses = {s: pad_pose_from_thigh(data.oMf[human.frame_id(f"{s[0]}_thigh")].homogeneous, offset, pad_pitch)
             for s in ("right", "left")}
    v = np.zeros(human.model.nv)
    a = np.zeros(human.model.nv)
    if joint_motion:  # the joints move (the root stays still)
        rng = np.random.default_rng(7)
        v[6:] = rng.normal(scale=0.3, size=human.model.nv - 6)
        a[6:] = rng.normal(scale=1.0, size=human.model.nv - 6)
    return FrameInput(123, q, v, a, poses, {"right": pressure, "left": pressure},
                      plate_origins={"feet": np.array([0.07, 0.0, 0.0]), "exo": np.array([-0.14, 0.0, 0.0])})


def _seated_frame(human, pressure: np.ndarray) -> FrameInput:
    return seated_frame(human, pressure)


@pytest.fixture(scope="module")
def pressure():
    image = np.zeros((40, 20))
    image[:36, 2:18] = 3000.0
    return image


@pytest.fixture(scope="module")
def estimate(human, pressure):
    settings = EstimatorSettings.from_config(s0=20.0, c1=1.0, c2=1.0, criterion="quadratic")
    return InterfaceEstimator(human, settings).estimate(_seated_frame(human, pressure))


def test_solver_succeeds_and_residuals_stay_small(estimate):
    d = estimate.diagnostics
    assert d.status == "optimal"
    assert d.equality_residual < 1e-6
    assert np.all(np.abs(d.residual_wrench[:3]) < 0.01 * 73.8 * G)  # < 1 % BW through the pelvis


def test_seat_and_floor_carry_the_weight(human, estimate):
    total = estimate.support.force + estimate.feet.force + estimate.diagnostics.residual_wrench[:3]
    assert total == pytest.approx([0.0, 0.0, 73.8 * G], abs=1e-6)
    assert estimate.support_pct == pytest.approx(100.0 * (estimate.support.force[2] + estimate.diagnostics.residual_wrench[2]) / (73.8 * G), abs=1e-6)


def test_pressure_map_cop_and_pad_wrench_agree(estimate, pressure):
    for side, pad in estimate.pads.items():
        assert np.all(pad.pressure[pressure == 0] == 0)  # inactive VFPs carry nothing
        assert pad.pressure.min() >= 0
        normal = pad.pressure * CELL_AREA_M2
        rows = (np.arange(40) + 0.5) * CELL_PITCH_M
        cols = (np.arange(20) + 0.5) * CELL_PITCH_M
        assert pad.cop[0] == pytest.approx(normal.sum(axis=1) @ rows / normal.sum())
        assert pad.cop[1] == pytest.approx(normal.sum(axis=0) @ cols / normal.sum())
        assert pad.cop[2] == 0.0
        # The pad pushes the thigh up and with friction at most mu times the normal load.
        assert pad.wrench.force[2] > 0
        assert np.linalg.norm(pad.wrench.force) <= np.sqrt(1 + 2 * 0.5**2) * normal.sum() + 1e-9
    assert estimate.pads["right"].active_cells == 36 * 16


def test_left_and_right_are_mirror_images_for_a_symmetric_posture(estimate):
    r, l = estimate.pads["right"], estimate.pads["left"]
    assert np.allclose(r.pressure, l.pressure, rtol=1e-5, atol=1e-3)
    assert r.wrench.force * [1, -1, 1] == pytest.approx(l.wrench.force, abs=1e-4)
    assert estimate.joint_moment("knee_flexion_r") == pytest.approx(estimate.joint_moment("knee_flexion_l"), abs=1e-4)


def test_net_joint_moments_are_what_the_muscles_supply(human, estimate):
    """tau_id - J^T f_contact on the knee = sum of moment arm x force of the muscles there."""
    from exo_core.estimation.muscles import load_muscles

    arms = {m.name: {a.coordinate: a for a in m.moment_arms} for m in load_muscles()}
    knee_angle = float(_seated_frame(human, np.ones((40, 20))).q[human.idx_q["knee_flexion_r"]])
    supplied = sum(
        arms[name]["knee_flexion_r"].at(knee_angle) * force
        for name, force in zip(estimate.muscle_names, estimate.muscle_forces)
        if name in arms and "knee_flexion_r" in arms[name]
    )
    assert estimate.joint_moment("knee_flexion_r") == pytest.approx(supplied, abs=1e-6)
    assert estimate.joint_moment("knee_flexion_r") < 0  # seated: the knee needs extension


def test_predicted_plates_follow_the_estimated_forces(estimate):
    feet = estimate.predicted["/force_plate/feet"]
    assert feet.force == pytest.approx(estimate.feet.force)
    lever = estimate.feet.about - feet.about
    assert feet.moment == pytest.approx(estimate.feet.moment + np.cross(lever, estimate.feet.force))
    exo = estimate.predicted["/force_plate/exo"]
    assert exo.force[2] == pytest.approx(estimate.support.force[2] + 2.0 * G)
    assert np.array_equal(estimate.predicted["/pressure_mat/right"], estimate.pads["right"].pressure)


def test_cubic_criterion_is_selectable_and_spreads_load_more_evenly(human, pressure):
    frame = _seated_frame(human, pressure)
    settings = EstimatorSettings.from_config(s0=20.0, c1=1.0, c2=1.0)
    quad = InterfaceEstimator(human, dataclasses.replace(settings, criterion="quadratic")).estimate(frame)
    cubic = InterfaceEstimator(human, dataclasses.replace(settings, criterion="cubic")).estimate(frame)
    assert cubic.diagnostics.criterion == "cubic" and quad.diagnostics.criterion == "quadratic"
    assert np.max(cubic.activations) <= np.max(quad.activations) + 1e-9  # min-max tendency of p = 3


def test_a_wrong_image_is_a_typed_error(human):
    frame = _seated_frame(human, np.ones((40, 20)))
    bad = dataclasses.replace(frame, pressure={"right": np.ones((20, 40)), "left": np.ones((40, 20))})
    with pytest.raises(EstimationError, match="right pressure image"):
        InterfaceEstimator(human, EstimatorSettings.from_config()).estimate(bad)


def test_a_pad_away_from_its_thigh_is_a_typed_error(human, pressure):
    frame = _seated_frame(human, pressure)
    moved = {s: p.copy() for s, p in frame.pad_poses.items()}
    moved["left"][:3, 3] += [0.0, 0.0, 0.5]
    with pytest.raises(EstimationError, match="left pad is 0.[0-9]+ m from its thigh"):
        InterfaceEstimator(human, EstimatorSettings.from_config()).estimate(dataclasses.replace(frame, pad_poses=moved))
