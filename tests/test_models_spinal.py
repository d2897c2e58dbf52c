"""Spinal exoskeleton (seed 001 section 3.2): DoFs, mass, geometry on the subject, signs, peers."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from exo_core.models.device_params import spinal_params
from exo_core.models.human import build_human
from exo_core.models.spinal import COORDINATES, INTERFACES, MARKER_SEGMENTS, build_spinal
from exo_core.subject import BUILTIN_SUBJECTS
from test_models_human import _mjcf_from_urdf


@pytest.fixture(scope="module")
def s1():
    return build_spinal(BUILTIN_SUBJECTS["S1"])


def _move(exo, name, value, frame):
    q = exo.q_neutral()
    p0 = exo.frame_poses(q, [frame])[frame].translation
    q[exo.idx_q[name]] = value
    return exo.frame_poses(q, [frame])[frame].translation - p0


def test_nine_dofs_six_internal_and_total_mass(s1):
    assert s1.model.nq == s1.model.nv == 9
    assert s1.joint_names == COORDINATES
    assert pin.computeTotalMass(s1.model) == pytest.approx(6.7, abs=1e-12)  # seed 001 section 3.2
    assert sum(spinal_params().masses.values()) == pytest.approx(6.7, abs=1e-12)


def test_interfaces_sit_where_seed_001_puts_them(s1):
    human = build_human(BUILTIN_SUBJECTS["S1"])
    qh = human.q_neutral()
    hip, shank, upper_arm = human.frame_positions(qh, ["r_thigh", "r_shank", "r_upper_arm"])
    poses = s1.frame_poses(s1.q_neutral(), ["exo_pelvis", "exo_interface_torso", "exo_interface_r_thigh",
                                             "exo_interface_pelvis"])
    assert poses["exo_pelvis"].translation[2] == pytest.approx(hip[2], abs=1e-12)  # hip axes aligned
    # torso interface slightly below the shoulder, thigh interface slightly above the knee
    assert 0.0 < upper_arm[2] - poses["exo_interface_torso"].translation[2] < 0.1
    assert 0.0 < poses["exo_interface_r_thigh"].translation[2] - shank[2] < 0.12
    assert poses["exo_interface_r_thigh"].translation[1] == pytest.approx(hip[1], abs=1e-12)
    # pelvis contact behind the pelvis, above the hip joint centres
    assert poses["exo_interface_pelvis"].translation[0] < -0.05
    assert poses["exo_interface_pelvis"].translation[2] > hip[2]


def test_interface_frames_normal_into_the_human(s1):
    poses = s1.frame_poses(s1.q_neutral(), [f"exo_interface_{i}" for i in INTERFACES])
    for name, pose in poses.items():
        R = pose.rotation
        assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(R[:, 1], [0, 0, 1])  # shear y along the segment, upward at neutral
    assert np.allclose(poses["exo_interface_pelvis"].rotation[:, 0], [1, 0, 0])
    assert np.allclose(poses["exo_interface_torso"].rotation[:, 0], [1, 0, 0])
    assert np.allclose(poses["exo_interface_r_thigh"].rotation[:, 0], [-1, 0, 0])


def test_marker_frames_and_labels(s1):
    labels = s1.marker_labels()
    assert len(labels) == 12 and all(any(lab.startswith(seg) for seg in MARKER_SEGMENTS) for lab in labels)
    pos = {k: v.translation for k, v in s1.frame_poses(s1.q_neutral(), list(labels) + list(MARKER_SEGMENTS)).items()}
    assert pos["exo_r_thigh_cuff"][1] < 0 < pos["exo_l_thigh_cuff"][1]
    assert pos["exo_r_thigh_cuff_3"][1] < pos["exo_r_thigh_cuff"][1]  # outward on the right
    assert pos["exo_l_thigh_cuff_3"][1] > pos["exo_l_thigh_cuff"][1]


def test_coordinate_signs(s1):
    assert _move(s1, "exo_hip", 0.4, "exo_interface_r_thigh")[0] > 0.1  # flexion: thigh bar forward
    assert _move(s1, "exo_thigh_slider", 0.02, "exo_interface_r_thigh")[2] == pytest.approx(-0.02)
    assert _move(s1, "exo_base_pitch", 0.3, "exo_interface_torso")[0] > 0.1  # tilts forward
    assert _move(s1, "exo_beam_transverse", 0.05, "exo_interface_torso")[0] == pytest.approx(0.05)
    assert _move(s1, "exo_beam_axial", -0.01, "exo_interface_torso")[2] == pytest.approx(-0.01)
    q = s1.q_neutral()
    q[s1.idx_q["exo_beam_transverse"]] = 0.1
    assert s1.beam_deflection(q) == pytest.approx(np.arctan(0.1 / s1.geometry.beam_length))


def test_long_upper_body_gives_the_longest_beam():
    beams = {sid: build_spinal(BUILTIN_SUBJECTS[sid]).geometry.beam_length for sid in ("S1", "S2", "S3", "S4", "S5")}
    assert max(beams, key=beams.get) == "S4"  # seed 001 section 5
    assert all(0.3 < b < 0.5 for b in beams.values())  # Table 2's 0.4 m beam scale


def test_urdf_round_trip_and_mujoco_peer(s1, tmp_path):
    urdf = s1.write_urdf(tmp_path / "spinal.urdf")
    other = pin.buildModelFromUrdf(str(urdf))
    mj = mujoco.MjModel.from_xml_string(_mjcf_from_urdf(urdf, free=False))
    md = mujoco.MjData(mj)
    assert mj.nv == 9 and mj.body_mass.sum() == pytest.approx(6.7)
    rng = np.random.default_rng(2)
    d1, d2 = s1.model.createData(), other.createData()
    o_idx = np.array([other.idx_vs[other.getJointId(n)] for n in COORDINATES])
    m_idx = np.array([mj.jnt_dofadr[mj.joint(n).id] for n in COORDINATES])
    for _ in range(3):
        q = s1.q_neutral() + rng.uniform(-0.3, 0.3, 9)
        q2 = np.zeros(other.nq)
        q2[o_idx] = q
        md.qpos[m_idx] = q
        md.qvel[:] = 0.0
        mujoco.mj_forward(mj, md)
        g = pin.computeGeneralizedGravity(s1.model, d1, q)
        M = pin.crba(s1.model, d1, q)
        assert np.allclose(pin.computeGeneralizedGravity(other, d2, q2)[o_idx], g, atol=1e-10)
        assert np.allclose(pin.crba(other, d2, q2)[np.ix_(o_idx, o_idx)], M, atol=1e-10)
        assert np.allclose(md.qfrc_bias[m_idx], g, atol=1e-9)
        M_mj = np.zeros((9, 9))
        mujoco.mj_fullM(mj, md, M_mj)
        assert np.allclose(M_mj[np.ix_(m_idx, m_idx)], M, atol=1e-9)
        assert np.allclose(md.subtree_com[0], pin.centerOfMass(s1.model, d1, q), atol=1e-9)
