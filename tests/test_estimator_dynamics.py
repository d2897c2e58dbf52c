"""Inverse-dynamics helpers (exo_core.estimation.dynamics) on a two-body free-flyer model."""

import numpy as np
import pinocchio as pin
import pytest

from exo_core.estimation.dynamics import (
    DynamicsError,
    KinematicState,
    generalized_from_forces,
    inverse_dynamics,
    net_joint_moments,
    point_jacobians,
)

G = 9.81


def _model() -> pin.Model:
    """A 10 kg root (free flyer) with a 3 kg link hinged about y, 0.2 m below."""
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(root, pin.Inertia.FromBox(10.0, 0.3, 0.3, 0.3), pin.SE3.Identity())
    hinge = model.addJoint(root, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, -0.2])), "hinge")
    com = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.25]))
    model.appendBodyToJoint(hinge, pin.Inertia(3.0, com.translation, np.diag([0.02, 0.02, 0.002])), pin.SE3.Identity())
    return model


def test_static_root_needs_the_whole_weight_and_the_hinge_none():
    model = _model()
    data = model.createData()
    q = pin.neutral(model)
    tau = inverse_dynamics(model, data, KinematicState(q, np.zeros(model.nv), np.zeros(model.nv)))
    assert tau[2] == pytest.approx(13.0 * G)  # root vertical force (root frame = world here)
    assert np.allclose(tau[[0, 1, 3, 4, 5, 6]], 0.0, atol=1e-9)  # link hangs straight


def test_point_jacobian_matches_finite_difference_of_the_point():
    model = _model()
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.integrate(model, pin.neutral(model), rng.normal(size=model.nv))
    v = rng.normal(size=model.nv)
    inverse_dynamics(model, data, KinematicState(q, v, np.zeros(model.nv)))
    local = np.array([0.05, -0.02, -0.3])
    p = data.oMi[2].act(local)
    jac = point_jacobians(model, data, 2, p[None])[0]
    eps = 1e-7
    data2 = model.createData()
    pin.forwardKinematics(model, data2, pin.integrate(model, q, eps * v))
    assert np.allclose((data2.oMi[2].act(local) - p) / eps, jac @ v, atol=1e-5)


def test_a_vertical_point_force_balances_gravity_and_loads_the_hinge_by_its_lever_arm():
    model = _model()
    data = model.createData()
    q = pin.neutral(model)
    q[7] = 0.0
    tau = inverse_dynamics(model, data, KinematicState(q, np.zeros(model.nv), np.zeros(model.nv)))
    # 127.53 N up under the link at 0.1 m forward of the hinge axis, 0.3 m down.
    p = np.array([[0.1, 0.0, -0.5]])
    f = np.array([[0.0, 0.0, 13.0 * G]])
    ext = generalized_from_forces(point_jacobians(model, data, 2, p), f)
    net = net_joint_moments(tau, ext)
    assert np.allclose(net[:3], 0.0, atol=1e-9)  # forces balance
    # Hinge moment the body must supply: minus the moment of f about the hinge (y axis):
    # (r x f)_y = r_z f_x - r_x f_z = -0.1 * 127.53.
    assert net[6] == pytest.approx(0.1 * 13.0 * G)


def test_wrong_sizes_are_a_typed_error():
    model = _model()
    with pytest.raises(DynamicsError, match="q: expected size 8"):
        inverse_dynamics(model, model.createData(), KinematicState(np.zeros(7), np.zeros(7), np.zeros(7)))
