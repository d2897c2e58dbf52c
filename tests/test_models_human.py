"""Human model: frames, sign conventions, URDF round trip, and MuJoCo as an independent peer."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS, SEGMENT_NAMES, Subject
from test_models_subject import _male_com_height_fraction

CONTRACT_JOINTS = {
    f"{j}_{s}" for s in "rl" for j in ("hip_flexion", "hip_adduction", "hip_rotation", "knee_flexion",
                                       "ankle_dorsiflexion", "shoulder_flexion", "elbow_flexion")
} | {"lumbar_flexion", "lumbar_bending", "lumbar_rotation", "thoracic_flexion", "neck_flexion"}


@pytest.fixture(scope="module")
def c1():
    return build_human(BUILTIN_SUBJECTS["C1"])


def _random_q(h, rng):
    q = h.q_neutral()
    q[:3] += rng.uniform(-0.5, 0.5, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    for name in h.joint_names:
        q[h.idx_q[name]] = rng.uniform(-1.0, 1.0)
    return q


def _moved(h, name, angle, frame):
    q = h.q_neutral()
    p0 = h.frame_positions(q, [frame])[0]
    q[h.idx_q[name]] = angle
    return h.frame_positions(q, [frame])[0] - p0


def test_names_frames_and_dofs(c1):
    assert set(c1.joint_names) == CONTRACT_JOINTS
    assert c1.model.nv == 6 + len(CONTRACT_JOINTS)
    for seg in SEGMENT_NAMES:
        assert c1.model.frames[c1.frame_id(seg)].type == pin.FrameType.BODY


def test_neutral_posture_stands_on_the_floor(c1):
    q = c1.q_neutral()
    soles = [n for n in c1.contact_points if "_sole_" in n]
    z = c1.frame_positions(q, soles)[:, 2]
    assert np.allclose(z, 0.0, atol=1e-12)
    vertex_z = c1.frame_positions(q, ["head"])[0, 2] + c1.segments["head"].length
    assert vertex_z == pytest.approx(1.63, abs=1e-12)
    # soles of the right foot at -y, left at +y; toes ahead of the heels
    r_heel, r_toe, l_heel = c1.frame_positions(q, ["r_sole_1_lat", "r_sole_5_lat", "l_sole_1_lat"])
    assert r_heel[1] < 0 < l_heel[1] and r_toe[0] > r_heel[0]
    # `lat` points are outward of the `med` ones on each foot (-y on the right, +y on the left).
    r_med, l_med = c1.frame_positions(q, ["r_sole_1_med", "l_sole_1_med"])
    assert r_heel[1] < r_med[1] and l_heel[1] > l_med[1]
    # The posterior thigh line (seat contact) lies behind the femur axis, below the hip.
    hip, post = c1.frame_positions(q, ["r_thigh", "r_thigh_post_5"])
    assert post[0] == pytest.approx(hip[0] - c1.geometry.thigh_posterior_depth, abs=1e-12) and post[2] < hip[2]


def test_total_mass_and_com_against_de_leva(c1):
    data = c1.model.createData()
    assert pin.computeTotalMass(c1.model) == pytest.approx(73.8, abs=1e-9)
    ref = build_human(Subject("ref", 73.0, 1.741, "male"))
    com = pin.centerOfMass(ref.model, ref.model.createData(), ref.q_neutral())
    assert com[2] / 1.741 == pytest.approx(_male_com_height_fraction(), abs=1e-6)
    assert abs(com[1]) < 1e-12  # left-right symmetric
    com_c1 = pin.centerOfMass(c1.model, data, c1.q_neutral())
    assert 0.55 < com_c1[2] / 1.63 < 0.58


@pytest.mark.parametrize("side", "rl")
def test_joint_sign_conventions(c1, side):
    assert _moved(c1, f"hip_flexion_{side}", 0.3, f"{side}_shank")[0] > 0.05  # knee forward
    assert _moved(c1, f"knee_flexion_{side}", 0.3, f"{side}_foot")[0] < -0.05  # ankle backward
    assert _moved(c1, f"ankle_dorsiflexion_{side}", 0.3, f"{side}_sole_5_lat")[2] > 0.03  # toe up
    assert _moved(c1, f"shoulder_flexion_{side}", 0.3, f"{side}_forearm")[0] > 0.03
    medial = 1.0 if side == "r" else -1.0
    assert medial * _moved(c1, f"hip_adduction_{side}", 0.2, f"{side}_shank")[1] > 0.03
    assert medial * _moved(c1, f"hip_rotation_{side}", 0.3, f"{side}_sole_5_lat")[1] > 0.02  # toes in


def test_trunk_sign_conventions(c1):
    for joint in ("lumbar_flexion", "thoracic_flexion"):
        assert _moved(c1, joint, 0.3, "head")[0] > 0.02  # head forward
    assert _moved(c1, "lumbar_bending", 0.2, "head")[1] < -0.02  # toward the right
    assert _moved(c1, "lumbar_rotation", 0.3, "r_upper_arm")[0] > 0.02  # turns left: right shoulder forward


def test_mass_matrix_matches_rnea_columns(c1):
    """crba against M e_k = rnea(q, 0, e_k) - rnea(q, 0, 0): catches a non-depth-first tree."""
    m, d = c1.model, c1.model.createData()
    q = _random_q(c1, np.random.default_rng(5))
    z = np.zeros(m.nv)
    bias = pin.rnea(m, d, q, z, z).copy()
    M_rnea = np.array([pin.rnea(m, d, q, z, e) - bias for e in np.eye(m.nv)]).T
    assert np.allclose(pin.crba(m, d, q), M_rnea, atol=1e-10)
    assert list(c1.idx_v.values()) == list(range(6, m.nv))  # joint_names in velocity order


def _permutation(h, other: pin.Model) -> np.ndarray:
    """v-index in `other` of each v-index of h.model (root first, then joints by name)."""
    perm = list(range(6))
    by_name = {n: other.idx_vs[other.getJointId(n)] for n in h.joint_names}
    order = sorted(h.joint_names, key=lambda n: h.idx_v[n])
    return np.array(perm + [by_name[n] for n in order])


def test_urdf_round_trip_same_dynamics(c1, tmp_path):
    urdf = c1.write_urdf(tmp_path / "c1.urdf")
    other = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    assert other.nv == c1.model.nv
    perm = _permutation(c1, other)
    rng = np.random.default_rng(3)
    d1, d2 = c1.model.createData(), other.createData()
    for _ in range(3):
        q = _random_q(c1, rng)
        q2 = np.empty(other.nq)
        q2[:7] = q[:7]
        for n in c1.joint_names:
            q2[other.idx_qs[other.getJointId(n)]] = q[c1.idx_q[n]]
        M1 = pin.crba(c1.model, d1, q)
        M2 = pin.crba(other, d2, q2)
        M1 = np.triu(M1) + np.triu(M1, 1).T
        M2 = np.triu(M2) + np.triu(M2, 1).T
        assert np.allclose(M1, M2[np.ix_(perm, perm)], atol=1e-10)
        g1 = pin.computeGeneralizedGravity(c1.model, d1, q)
        g2 = pin.computeGeneralizedGravity(other, d2, q2)
        assert np.allclose(g1, g2[perm], atol=1e-9)


# ----------------------------------------------------------------------------- MuJoCo peer

def _mjcf_from_urdf(path, free: bool = True) -> str:
    """MJCF of a URDF tree; chains of massless links at one joint centre become multi-joint bodies.

    MuJoCo rejects massless moving bodies, but applies several joints of one body in order,
    which is the same kinematics as the URDF's chain through zero-length massless links.
    """
    root = ET.parse(path).getroot()
    links = {l.get("name"): l for l in root.findall("link")}
    children: dict[str, list] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)
    child_names = {j.find("child").get("link") for j in root.findall("joint")}
    base = next(n for n in links if n not in child_names)

    def massless(name):
        return links[name].find("inertial") is None

    def subtree_mass(name):
        return (not massless(name)) or any(subtree_mass(j.find("child").get("link")) for j in children.get(name, []))

    def inertial(name):
        el = links[name].find("inertial")
        if el is None:
            return ""
        I = el.find("inertia")
        full = " ".join(I.get(k) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
        return (f'<inertial pos="{el.find("origin").get("xyz")}" mass="{el.find("mass").get("value")}" '
                f'fullinertia="{full}"/>')

    def hinge(j):
        kind = {"revolute": "hinge", "prismatic": "slide"}[j.get("type")]
        return f'<joint name="{j.get("name")}" type="{kind}" axis="{j.find("axis").get("xyz")}" limited="false"/>'

    def body(joint) -> str:
        origin = joint.find("origin")
        joints, child = [], joint.find("child").get("link")
        if joint.get("type") != "fixed":
            joints.append(hinge(joint))
        while massless(child) and len(children.get(child, [])) == 1:
            nxt = children[child][0]
            o = nxt.find("origin")
            if nxt.get("type") == "fixed" or any(float(v) for v in o.get("xyz").split() + o.get("rpy").split()):
                break
            joints.append(hinge(nxt))
            child = nxt.find("child").get("link")
        inner = "".join(body(j) for j in children.get(child, []) if subtree_mass(j.find("child").get("link")))
        return (f'<body name="{child}" pos="{origin.get("xyz")}" euler="{origin.get("rpy")}">'
                f'{"".join(joints)}{inertial(child)}{inner}</body>')

    inner = "".join(body(j) for j in children.get(base, []) if subtree_mass(j.find("child").get("link")))
    root_joint = '<freejoint name="root"/>' if free else ""
    return (f'<mujoco><compiler angle="radian" eulerseq="XYZ"/><option gravity="0 0 -9.81"/><worldbody>'
            f'<body name="{base}">{root_joint}{inertial(base)}{inner}</body></worldbody></mujoco>')


def test_mujoco_peer_mass_com_gravity_and_mass_matrix(c1, tmp_path):
    mj = mujoco.MjModel.from_xml_string(_mjcf_from_urdf(c1.write_urdf(tmp_path / "c1.urdf")))
    md = mujoco.MjData(mj)
    assert mj.body_mass.sum() == pytest.approx(73.8, abs=1e-9)
    rng = np.random.default_rng(11)
    pd = c1.model.createData()
    names = [mj.joint(i).name for i in range(1, mj.njnt)]
    pin_v = np.array([c1.idx_v[n] for n in names])
    mj_v = np.array([mj.jnt_dofadr[mj.joint(n).id] for n in names])
    for _ in range(3):
        q = _random_q(c1, rng)
        md.qpos[:3] = q[:3]
        md.qpos[3:7] = (q[6], q[3], q[4], q[5])  # MuJoCo quaternion is (w, x, y, z)
        for n in names:
            md.qpos[mj.jnt_qposadr[mj.joint(n).id]] = q[c1.idx_q[n]]
        md.qvel[:] = 0.0
        mujoco.mj_forward(mj, md)
        com_mj = md.subtree_com[mj.body("pelvis").id]
        assert np.allclose(pin.centerOfMass(c1.model, pd, q), com_mj, atol=1e-9)
        g = pin.computeGeneralizedGravity(c1.model, pd, q)
        assert np.allclose(g[pin_v], md.qfrc_bias[mj_v], atol=1e-9)
        # free joint: MuJoCo's linear dofs are in world axes, Pinocchio's in the base frame
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        assert np.allclose(g[:3], R.T @ md.qfrc_bias[:3], atol=1e-9)
        assert np.allclose(g[3:6], md.qfrc_bias[3:6], atol=1e-9)
        M_mj = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, md, M_mj)
        M = pin.crba(c1.model, pd, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(M[np.ix_(pin_v, pin_v)], M_mj[np.ix_(mj_v, mj_v)], atol=1e-9)
