"""Chairless chair: pad placement, loop closure, knee angle, marker plates, VFP grid in the world."""

import numpy as np
import pinocchio as pin
import pytest

from exo_core.devices.seat_pad import pad_grid
from exo_core.models.chair import (
    PAD_JOINT,
    PREFIX,
    SIDES,
    ChairGeometryError,
    body_inertias,
    LegLengths,
    apply,
    floor_point_for_mount,
    floor_point_in_leg_plane,
    pad_offset_on_thigh,
    pad_pose_from_thigh,
    solve_chair,
    solve_leg,
)
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

LENGTHS = LegLengths(lower=0.45, upper=0.42)


@pytest.fixture(scope="module")
def seated():
    """C1 seated: hips and knees flexed 1.5 rad, chair feet 5 cm behind the heels."""
    h = build_human(BUILTIN_SUBJECTS["C1"])
    q = h.q_neutral()
    q[2] -= 0.35
    for s in "rl":
        q[h.idx_q[f"hip_flexion_{s}"]] = 1.5
        q[h.idx_q[f"knee_flexion_{s}"]] = 1.5
    d = h.model.createData()
    pin.framesForwardKinematics(h.model, d, q)
    pads, feet = {}, {}
    for side in SIDES:
        thigh = d.oMf[h.frame_id(f"{PREFIX[side]}_thigh")].homogeneous
        pads[side] = pad_pose_from_thigh(thigh, pad_offset_on_thigh(h.geometry.thigh_posterior_depth), pitch=0.05)
        heel = d.oMf[h.frame_id(f"{PREFIX[side]}_sole_1_lat")].translation
        feet[side] = floor_point_in_leg_plane(pads[side], heel[0] - 0.05, 0.0)
    return solve_chair(pads, feet, LENGTHS)


def test_pad_on_a_vertical_thigh_faces_forward():
    pose = pad_pose_from_thigh(np.eye(4), np.array([-0.07, 0.0, -0.02]))
    assert np.allclose(pose[:3, 0], [0, 0, -1])  # x toward the knee
    assert np.allclose(pose[:3, 2], [1, 0, 0])  # normal into the thigh from behind
    assert np.allclose(pose[:3, 1], [0, 1, 0])  # subject's left
    tilted = pad_pose_from_thigh(np.eye(4), np.zeros(3), pitch=0.2)
    assert tilted[0, 0] < 0  # positive pitch: front edge moves away from the thigh (-x)


def test_loop_closes_on_the_floor(seated):
    for side, leg in seated.legs.items():
        foot_end = apply(leg.lower_pose, [LENGTHS.lower, 0.0, 0.0])
        assert np.allclose(foot_end, leg.floor_point, atol=1e-9)
        assert abs(foot_end[2]) < 1e-9
        pad_end = apply(leg.upper_pose, [LENGTHS.upper, 0.0, 0.0])
        assert np.allclose(pad_end, apply(leg.pad_pose, PAD_JOINT), atol=1e-9)


def test_knee_angle_matches_law_of_cosines_and_sits_forward(seated):
    for leg in seated.legs.values():
        d = np.linalg.norm(leg.floor_point - apply(leg.pad_pose, PAD_JOINT))
        interior = np.arccos((LENGTHS.upper**2 + LENGTHS.lower**2 - d**2) / (2 * LENGTHS.upper * LENGTHS.lower))
        assert leg.knee_angle == pytest.approx(np.pi - interior, abs=1e-12)
        assert 0.0 < leg.knee_angle < np.pi
        # knee ahead of the pad joint-floor line, along the pad's x
        mid = 0.5 * (leg.floor_point + apply(leg.pad_pose, PAD_JOINT))
        assert (leg.upper_pose[:3, 3] - mid) @ leg.pad_pose[:3, 0] > 0
    assert set(seated.joint_positions()) == {"exo_knee_r", "exo_knee_l"}


def test_straight_leg_has_zero_knee_angle():
    pad = np.eye(4)
    pad[:3, 3] = [0.0, 0.0, 1.0]
    p = apply(pad, PAD_JOINT)
    foot = p + np.array([0.0, 0.0, -(LENGTHS.upper + LENGTHS.lower)])
    leg = solve_leg("right", pad, foot, LENGTHS)
    assert leg.knee_angle == pytest.approx(0.0, abs=1e-6)


def test_leg_frames_are_right_handed_with_y_left(seated):
    for leg in seated.legs.values():
        for pose in leg.frames().values():
            R = pose[:3, :3]
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0)
            assert pose[1, 1] > 0.99  # y is the subject's left
        # the upper and lower halves share the knee origin
        assert np.allclose(leg.upper_pose[:3, 3], leg.lower_pose[:3, 3])


def test_markers_sit_on_the_contract_plates(seated):
    markers = seated.markers()
    assert len(markers) == 18
    for side, leg in seated.legs.items():
        p, out = PREFIX[side], (-1.0 if side == "right" else 1.0)
        local = np.linalg.inv(leg.pad_pose)
        assert np.allclose(apply(local, markers[f"exo_{p}_seat_2"]), [0.17, out * 0.065, -0.03], atol=1e-12)
        inv_lower = np.linalg.inv(leg.lower_pose)
        assert np.allclose(apply(inv_lower, markers[f"exo_{p}_lower_3"]), [0.21, out * 0.04, -0.03], atol=1e-12)
        # lateral plates: right ones on the -y side of their pad, left ones on +y
        assert out * (markers[f"exo_{p}_seat_1"][1] - leg.pad_pose[1, 3]) == pytest.approx(0.065, abs=1e-6)
        # plate distances are rigid-body invariants of the contract numbers
        d12 = np.linalg.norm(markers[f"exo_{p}_upper_1"] - markers[f"exo_{p}_upper_2"])
        assert d12 == pytest.approx(0.18, abs=1e-12)


def test_vfp_grid_in_the_world(seated):
    for side, leg in seated.legs.items():
        centres, normals = leg.vfp()
        grid = pad_grid(side)
        assert centres.shape == normals.shape == (40, 20, 3)
        assert np.allclose(np.linalg.norm(normals, axis=-1), 1.0)
        # the cell nearest the pad's centre line is (almost) on the pad's x axis, normal ~ pad z
        assert np.allclose(centres, apply(leg.pad_pose, grid.centres))
        assert normals[20, 10] @ leg.pad_pose[:3, 2] > 0.99
        # row 0 at the rear edge, row 39 at the front
        assert (centres[39, 10] - centres[0, 10]) @ leg.pad_pose[:3, 0] == pytest.approx(39 * 0.0051, abs=1e-9)


def test_mass_and_com(seated):
    mass, com = seated.mass_and_com()
    assert mass == pytest.approx(2.0)  # CONTRACT.md: 1.0 kg per leg
    assert abs(com[1]) < 1e-9  # symmetric posture
    assert 0.0 < com[2] < 0.45


def test_leg_parts_have_the_stated_mass_com_and_inertia():
    # devices.yaml: split 0.25 / 0.40 / 0.35 of 1.0 kg; halves thin rods (r = 15 mm) with the COM at
    # mid-length along x; the pad a 0.205 x 0.11 x 0.03 m box with its COM at (0.1025, 0, -0.02).
    parts = body_inertias(LENGTHS)
    m, com, inertia = parts["upper"]
    assert m == pytest.approx(0.40) and np.allclose(com, [0.21, 0.0, 0.0])
    np.testing.assert_allclose(inertia, np.diag([0.5 * 0.40 * 0.015**2, 0.40 * 0.42**2 / 12, 0.40 * 0.42**2 / 12]))
    m, com, inertia = parts["lower"]
    assert m == pytest.approx(0.35) and np.allclose(com, [0.225, 0.0, 0.0])
    m, com, inertia = parts["seat"]
    assert m == pytest.approx(0.25) and np.allclose(com, [0.1025, 0.0, -0.02])
    np.testing.assert_allclose(inertia, 0.25 / 12 * np.diag([0.11**2 + 0.03**2, 0.205**2 + 0.03**2, 0.205**2 + 0.11**2]))


def test_unreachable_floor_point_is_a_typed_error(seated):
    leg = seated.legs["right"]
    far = floor_point_in_leg_plane(leg.pad_pose, 2.0, 0.0)
    with pytest.raises(ChairGeometryError, match="reach"):
        solve_leg("right", leg.pad_pose, far, LENGTHS)
    with pytest.raises(ChairGeometryError, match="plane"):
        solve_leg("right", leg.pad_pose, leg.floor_point + [0.0, 0.1, 0.0], LENGTHS)


def test_lengths_from_recording_info():
    assert LegLengths.from_info({"exo": {"lower": 0.47, "upper": 0.44}}) == LegLengths(0.47, 0.44)
    with pytest.raises(ChairGeometryError):
        LegLengths.from_info({"scenario": "chairless_chair"})


def test_rigid_mount_variant_reproduces_its_mount_angle(seated):
    pad = seated.legs["left"].pad_pose
    foot = floor_point_for_mount("left", pad, -0.3, 0.0, LENGTHS)
    assert foot[2] == pytest.approx(0.0, abs=1e-12)
    leg = solve_leg("left", pad, foot, LENGTHS)
    assert leg.mount_angle == pytest.approx(-0.3, abs=1e-9)
    assert leg.floor_point[0] < leg.upper_pose[0, 3]  # lower half reaches back to the floor


def test_pad_lies_under_the_thigh_axis():
    h = build_human(BUILTIN_SUBJECTS["C1"])
    depth = h.geometry.thigh_posterior_depth
    offset = pad_offset_on_thigh(depth)
    pose = pad_pose_from_thigh(np.eye(4), offset)
    axis_point = np.array([0.0, 0.0, offset[2]])  # on the femur line, level with the pad origin
    assert np.allclose(apply(np.linalg.inv(pose), axis_point), [0.0, 0.0, depth])
