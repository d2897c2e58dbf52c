"""Peer: the lift estimator's net joint moments equal OpenSim 4.6 inverse dynamics
(InverseDynamicsSolver, exo_core.peers.opensim_id_peer) on the same model, a lift frame's
kinematics and the same external loads (hands on the box handles, feet, and with the
exoskeleton its four interface wrenches), within 1e-3 N m. The peer needs the root at rest, so
the frame keeps its posture and joint motion with the root's velocity and acceleration zeroed."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from exo_core.lab.lift import LiftSimulation, LiftTrialSpec, subject_by_id
from exo_core.lift.estimator import LiftEstimator, LiftFrameInput

opensim_id_peer = pytest.importorskip("exo_core.peers.opensim_id_peer")
pytest.importorskip("opensim")

BODY = {"pelvis": "pelvis", "torso": "trunk_upper", "r_thigh": "r_thigh", "l_thigh": "l_thigh"}


@pytest.fixture(scope="module")
def sim():
    return LiftSimulation(LiftTrialSpec("stoop", subject_by_id("S2")))


@pytest.fixture(scope="module")
def peer(sim):
    return opensim_id_peer.OpenSimHuman(sim.human)


def _frame(sim, t: float) -> LiftFrameInput:
    fr = sim.evaluate(np.array([t]))
    v, a = fr.traj.v[0].copy(), fr.traj.a[0].copy()
    v[:6] = a[:6] = 0.0
    return LiftFrameInput(0, fr.traj.q[0], v, a, fr.handle[0][0], fr.handle[1][0])


def _loads(human, frame, estimate):
    """Every load as a force at its body's frame origin plus the moment about that origin."""
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, frame.q)
    about_origin = {}

    def add(body, force, moment):
        f0, m0 = about_origin.get(body, (np.zeros(3), np.zeros(3)))
        about_origin[body] = (f0 + force, m0 + moment)

    for s in ("r", "l"):
        add(f"{s}_forearm", -0.5 * frame.handle_force, -0.5 * frame.handle_moment)
        add(f"{s}_foot", 0.5 * estimate.feet[0], 0.5 * estimate.feet[1])
    for name, (force, moment) in estimate.contacts_world.items():
        add(BODY[name], force, moment)
    out = {}
    for body, (force, moment) in about_origin.items():
        origin = data.oMf[human.frame_id(body)].translation
        out[body] = opensim_id_peer.BodyLoad(force, moment - np.cross(origin, force))
    return out


@pytest.mark.parametrize("worn", [False, True], ids=["human alone", "with exo"])
@pytest.mark.parametrize("t", [4.6, 5.5])  # taking the box's weight (phase 2), lifting it (phase 3)
def test_lift_moments_match_opensim_inverse_dynamics(sim, peer, worn, t):
    human = sim.human
    frame = _frame(sim, t)
    estimate = LiftEstimator(human, exo_worn=worn).estimate(frame)
    loads = _loads(human, frame, estimate)
    assert np.linalg.norm(frame.handle_force) > 20.0
    reference = peer.inverse_dynamics(frame.q, frame.v, frame.a, loads)
    for name, value in zip(estimate.joint_names, estimate.joint_moments):
        assert value == pytest.approx(reference[name], abs=1e-3), name
    assert abs(reference["lumbar_flexion"]) > 50.0  # not vacuous: the back holds the trunk and box
