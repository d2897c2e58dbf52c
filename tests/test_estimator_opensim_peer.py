"""Peer: the estimator's net joint moments equal OpenSim 4.6 inverse dynamics
(InverseDynamicsSolver) on the same model, kinematics and external forces, within 1e-3 N m."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from exo_core.estimation.estimator import EstimatorSettings, FrameInput, InterfaceEstimator
from test_estimator_frame import seated_frame
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

opensim_id_peer = pytest.importorskip("exo_core.peers.opensim_id_peer")
pytest.importorskip("opensim")


@pytest.fixture(scope="module")
def human():
    return build_human(BUILTIN_SUBJECTS["C1"])


@pytest.fixture(scope="module")
def peer(human):
    return opensim_id_peer.OpenSimHuman(human)


def _frame(human, joint_motion: bool) -> FrameInput:
    pressure = np.zeros((40, 20))
    pressure[3:38, 1:19] = np.linspace(1.0, 2.0, 35)[:, None] * 1e3
    frame = seated_frame(human, pressure, thigh=1.35, shank=-0.2, pelvis_pitch=0.15, lumbar=0.1, pad_pitch=0.05,
                         joint_motion=joint_motion)
    return dataclasses.replace(frame, pressure={"right": pressure, "left": pressure[:, ::-1]})


def _loads(human, frame, estimate):
    """Each contact resultant as a force at the loaded body's origin plus the moment about it."""
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, frame.q)
    wrenches = {f"{s[0]}_thigh": pad.wrench for s, pad in estimate.pads.items()}
    wrenches |= {f"{s[0]}_foot": w for s, w in estimate.ground.items()}
    out = {}
    for body, wrench in wrenches.items():
        origin = data.oMf[human.frame_id(body)].translation
        shifted = wrench.shifted(origin)
        out[body] = opensim_id_peer.BodyLoad(shifted.force, shifted.moment)
    return out


@pytest.mark.parametrize("joint_motion", [False, True], ids=["quiet", "moving joints"])
def test_net_joint_moments_match_opensim_inverse_dynamics(human, peer, joint_motion):
    frame = _frame(human, joint_motion)
    estimate = InterfaceEstimator(human, EstimatorSettings.from_config(s0=20.0)).estimate(frame)
    loads = _loads(human, frame, estimate)
    assert len(loads) == 4 and all(np.linalg.norm(l.force) > 10 for l in loads.values())
    reference = peer.inverse_dynamics(frame.q, frame.v, frame.a, loads)
    for name in human.joint_names:
        assert estimate.joint_moment(name) == pytest.approx(reference[name], abs=1e-3), name
    # The comparison is not vacuous: the knees carry tens of N m.
    assert abs(reference["knee_flexion_r"]) > 5.0
