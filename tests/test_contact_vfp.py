"""Contact muscles: seed 000 eq. (1) strengths, inactive cells, friction pyramid, Jacobians."""

import numpy as np
import pinocchio as pin
import pytest

from exo_core.estimation.contact import (
    ContactConfig, ContactInputError, FeetConfig, SeatConfig, contact_block, contact_config_from_mapping,
    point_forces, pyramid_directions,
    resultant_wrench, rigid_contact_block, seat_contacts, seat_pressure_image, seat_strength,
    sole_contacts, actuator_wrenches,
)
from exo_core.devices.seat_pad import CELL_AREA_M2, pad_grid
from exo_core.qp.synthetic_chair import build_body, chair_frame, seat_pressure, seated_configuration
from exo_core.estimation.recruitment import solve

CONFIG = ContactConfig(friction_coefficient=0.5, seat=SeatConfig(s0=10.0, c1=0.8, c2=1.2))


def test_eq1_strength_per_row():
    pressure = np.ones((40, 20))
    S = seat_strength(pressure, CONFIG.seat)
    for paper_row in range(1, 41):  # seed 000 numbers rows from 1 at the rear edge
        expected = 10.0 * (0.8 + (paper_row - 1) * (1.2 - 0.8) / 39)
        assert np.all(S[paper_row - 1] == pytest.approx(expected, rel=1e-12))
    assert S[0, 0] == pytest.approx(8.0) and S[39, 0] == pytest.approx(12.0)


def test_zero_pressure_cells_have_no_actuators():
    pressure = np.full((40, 20), 5e3)
    pressure[10, :] = 0.0
    pressure[:, 3] = 0.0
    contacts = seat_contacts("right", pressure, np.eye(3), np.zeros(3), CONFIG)
    rows, cols = np.divmod(contacts.index, 20)
    assert len(contacts) == 39 * 19
    assert not np.any(rows == 10) and not np.any(cols == 3)


def test_bad_pressure_is_rejected():
    with pytest.raises(ContactInputError):
        seat_strength(np.full((40, 20), -1.0), CONFIG.seat)
    with pytest.raises(ContactInputError):
        seat_strength(np.zeros((20, 40)), CONFIG.seat)
    for bad in (np.nan, np.inf):
        image = np.ones((40, 20))
        image[7, 3] = bad
        with pytest.raises(ContactInputError):
            seat_strength(image, CONFIG.seat)


def test_seat_contacts_are_posed_by_the_pad_frame():
    # Pad frame turned 90 deg about world z (pad x -> world y, pad y -> world -x), origin o:
    # a pad point (a, b, c) sits at o + (-b, a, c) and its normal turns the same way.
    pressure = np.zeros((40, 20))
    pressure[[2, 30], [1, 17]] = 1e4
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([0.3, -0.1, 0.5])
    contacts = seat_contacts("right", pressure, R, origin, CONFIG)
    grid = pad_grid("right")
    for k, cell in enumerate(contacts.index):
        a, b, c = grid.centres.reshape(-1, 3)[cell]
        np.testing.assert_allclose(contacts.points[k], origin + [-b, a, c], atol=1e-15)
        na, nb, nc = grid.normals.reshape(-1, 3)[cell]
        np.testing.assert_allclose(contacts.directions[k, 0], [-nb, na, nc], atol=1e-15)


def test_resultant_moment_is_r_cross_f():
    # One active cell pushing along its normal with 10 N: the moment about a point A is
    # (p - A) x F, written out by components.
    pressure = np.zeros((40, 20))
    pressure[12, 4] = 1e4
    contacts = seat_contacts("left", pressure, np.eye(3), np.zeros(3), CONFIG)
    force, moment = resultant_wrench(contacts, np.array([10.0, 0.0, 0.0, 0.0, 0.0]), np.array([0.05, 0.0, 0.0]))
    (px, py, pz), (fx, fy, fz) = contacts.points[0] - [0.05, 0.0, 0.0], force
    np.testing.assert_allclose(force, 10.0 * contacts.directions[0, 0])
    np.testing.assert_allclose(moment, [py * fz - pz * fy, pz * fx - px * fz, px * fy - py * fx], atol=1e-15)


def test_pyramid_edges_have_unit_normal_part_and_mu_shear():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(4, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = np.cross(n, rng.normal(size=(4, 3)))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    c = np.cross(n, a)
    u = pyramid_directions(n, a, c, 0.5)
    np.testing.assert_allclose(np.einsum("kda,ka->kd", u, n), 1.0)
    np.testing.assert_allclose(np.einsum("kda,ka->kd", u, a), [[0, 0.5, -0.5, 0, 0]] * 4, atol=1e-15)
    np.testing.assert_allclose(np.einsum("kda,ka->kd", u, c), [[0, 0, 0, 0.5, -0.5]] * 4, atol=1e-15)


@pytest.fixture(scope="module")
def solved_chair():
    body = build_body()
    q = seated_configuration(body, 0.0)
    rng = np.random.default_rng(4)
    pressures = {s: seat_pressure(rng, 0.9) for s in "rl"}
    problem = chair_frame(body, q, pressures, CONFIG)
    data = body.model.createData()
    pin.framesForwardKinematics(body.model, data, q)
    pose = data.oMf[body.model.getFrameId("exo_r_seat")]
    contacts = seat_contacts("right", pressures["r"], pose.rotation, pose.translation, CONFIG)
    return problem, solve(problem, "cubic"), contacts, pressures["r"]


def test_inactive_cells_carry_no_force_and_friction_stays_in_the_pyramid(solved_chair):
    problem, result, contacts, pressure = solved_chair
    assert result.status == "optimal"
    f = result.forces[problem.spans["seat_r"]]
    image = seat_pressure_image(contacts, f)
    assert np.all(image[pressure == 0] == 0.0) and np.any(pressure == 0)
    assert image.sum() > 0
    F = point_forces(contacts, f)
    normal = contacts.directions[:, 0, :]
    along = (contacts.directions[:, 1, :] - normal) / 0.5
    across = (contacts.directions[:, 3, :] - normal) / 0.5
    Fn = np.einsum("ka,ka->k", F, normal)
    assert np.all(Fn >= -1e-12)
    assert np.all(np.abs(np.einsum("ka,ka->k", F, along)) <= 0.5 * Fn + 1e-9)
    assert np.all(np.abs(np.einsum("ka,ka->k", F, across)) <= 0.5 * Fn + 1e-9)
    # The pressure image integrates to the pad's normal load.
    assert image.sum() * CELL_AREA_M2 == pytest.approx(Fn.sum(), rel=1e-12)


def test_pads_and_feet_carry_the_weight(solved_chair):
    problem, result, contacts, _ = solved_chair
    vertical = sum(result.forces[problem.spans[k]].sum() for k in ("sole_r", "sole_l"))
    force, _ = resultant_wrench(contacts, result.forces[problem.spans["seat_r"]], np.zeros(3))
    # Both pads hold most of the 724 N weight (seat's world z up), the feet the rest.
    assert 0.3 * problem.d[2] < force[2] < 0.5 * problem.d[2]
    assert vertical > 0


def _fd_point_jacobian(body, q, frame, local_point, eps=1e-7):
    """(3, nv) Jacobian of a point fixed in `frame`, by central differences of its position."""
    model, data = body.model, body.model.createData()
    fid = model.getFrameId(frame)

    def position(qq):
        pin.framesForwardKinematics(model, data, qq)
        return data.oMf[fid].act(local_point)

    J = np.zeros((3, model.nv))
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = eps
        J[:, k] = (position(pin.integrate(model, q, dv)) - position(pin.integrate(model, q, -dv))) / (2 * eps)
    return J


def test_rigid_block_equals_point_jacobian_columns():
    body = build_body()
    q = seated_configuration(body, 0.02)
    model, data = body.model, body.model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    fid = model.getFrameId("exo_l_seat")
    pose = data.oMf[fid]
    pressure = np.zeros((40, 20))
    pressure[[0, 17, 39], [0, 9, 19]] = 1e4
    contacts = seat_contacts("left", pressure, pose.rotation, pose.translation, CONFIG)
    J6 = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    rigid = rigid_contact_block(contacts, J6, pose.translation).C.dense()
    local = (contacts.points - pose.translation) @ pose.rotation  # points in the pad frame
    J_points = np.stack([_fd_point_jacobian(body, q, "exo_l_seat", p) for p in local])
    dense = contact_block(contacts, J_points).C.dense()
    np.testing.assert_allclose(rigid, dense, atol=1e-6)
    assert np.abs(rigid).max() > 0.1


def test_sole_strength_is_newtons_or_a_body_weight_fraction_never_both():
    newtons = contact_config_from_mapping({"anybody": {"node_strength_n": 200.0}}, feet="anybody").feet
    assert newtons.node_strength(50.0) == newtons.node_strength(120.0) == 200.0
    fraction = contact_config_from_mapping({"feet": {"node_strength_body_weight": 0.1}}).feet
    assert fraction.node_strength(73.8) == pytest.approx(0.1 * 73.8 * 9.81)
    with pytest.raises(ContactInputError):
        FeetConfig(node_strength_n=200.0, node_strength_body_weight=0.1)


def test_sole_contacts_point_up_and_sit_on_the_floor():
    heel, heading = np.array([0.1, -0.1, 0.02]), np.pi / 6
    soles = sole_contacts("right", heel, heading, 73.8, CONFIG)
    nodes = soles.points
    assert np.all(nodes[:, 2] == 0.0)
    np.testing.assert_allclose(soles.directions[:, 0], [[0, 0, 1]] * len(soles))
    assert soles.strength[0] == pytest.approx(CONFIG.feet.node_strength(73.8))
    forward = np.array([np.cos(heading), np.sin(heading)])
    extent = (nodes[:, :2] - heel[:2]) @ forward
    assert extent.max() - extent.min() == pytest.approx(CONFIG.feet.length * (1 - 1 / CONFIG.feet.rows))
    across = (nodes[:, :2] - heel[:2]) @ np.array([-forward[1], forward[0]])
    assert abs(across.mean()) < 1e-12  # centred across the sole
    edges = soles.directions[:, 1] - soles.directions[:, 0]  # the +along edge follows the foot
    np.testing.assert_allclose(edges[:, :2] / CONFIG.friction_coefficient, [forward] * len(soles), atol=1e-12)
    # The wrench columns about any point equal [u; (p - o) x u] of the world points.
    o = np.array([0.3, 0.1, 0.5])
    u, r = soles.directions, soles.points - o
    expected = np.concatenate([u, np.cross(r[:, None, :], u)], axis=2).reshape(-1, 6).T
    np.testing.assert_allclose(actuator_wrenches(soles, o), expected, atol=1e-12)


def test_surface_contacts_copy_the_pose_and_share_read_only_constants():
    rotation, origin = pin.exp3(np.array([0.2, -0.1, 0.3])), np.array([0.3, 0.1, 0.5])
    R, o = rotation.copy(), origin.copy()
    pressure = np.zeros((40, 20))
    pressure[5:9, 3:7] = 1e3
    seat = seat_contacts("right", pressure, R, o, CONFIG)
    R[:] = np.eye(3)  # the caller reuses its arrays (pinocchio Data does): the contacts keep theirs
    o[:] = 0.0
    np.testing.assert_allclose(seat.points, seat.local_points @ rotation.T + origin, atol=1e-15)
    sole = sole_contacts("left", np.array([0.1, 0.2, 0.0]), 0.3, 73.8, CONFIG)
    with pytest.raises(ValueError):
        sole.surface.wrenches[0, 0] = 99.0


def test_seat_block_about_the_thigh_origin_equals_the_point_form():
    # A rotated pad whose surface origin is not the frame origin: the skew(o_s - o) R term.
    rotation, origin = pin.exp3(np.array([0.4, 0.2, -0.3])), np.array([0.25, -0.12, 0.48])
    pressure = np.random.default_rng(3).uniform(0, 2e4, (40, 20)) * (np.random.default_rng(4).random((40, 20)) > 0.5)
    seat = seat_contacts("left", pressure, rotation, origin, CONFIG)
    thigh_origin = np.array([0.1, -0.1, 0.6])
    u, r = seat.directions, seat.points - thigh_origin
    expected = np.concatenate([u, np.cross(r[:, None, :], u)], axis=2).reshape(-1, 6).T
    np.testing.assert_allclose(actuator_wrenches(seat, thigh_origin), expected, atol=1e-12)
    f = np.random.default_rng(5).uniform(0, 3, 5 * len(seat))
    force, moment = resultant_wrench(seat, f, thigh_origin)
    F = point_forces(seat, f)
    np.testing.assert_allclose(force, F.sum(axis=0), atol=1e-10)
    np.testing.assert_allclose(moment, np.cross(r, F).sum(axis=0), atol=1e-10)


def test_contact_labels_read_lazily_like_a_tuple():
    from exo_core.estimation.contact import ContactLabels
    from exo_core.estimation.recruitment import ChainedLabels

    labels = ContactLabels("seat_r", np.array([3, 17]))
    eager = ("seat_r_3_n", "seat_r_3_+along", "seat_r_3_-along", "seat_r_3_+across", "seat_r_3_-across",
             "seat_r_17_n", "seat_r_17_+along", "seat_r_17_-along", "seat_r_17_+across", "seat_r_17_-across")
    assert len(labels) == 10 and tuple(labels) == eager and labels[-1] == eager[-1] and labels[2:4] == eager[2:4]
    with pytest.raises(IndexError):
        labels[10]
    chained = ChainedLabels([("m1", "m2"), (), labels, ("res_fx",)])
    assert len(chained) == 13 and tuple(chained) == ("m1", "m2", *eager, "res_fx")
    assert chained[2] == "seat_r_3_n" and chained[-1] == "res_fx" and "seat_r_17_n" in chained
    with pytest.raises(IndexError):
        chained[13]
