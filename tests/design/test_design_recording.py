"""The optimal motion written as a recording (CONTRACT.md): its loads close Newton-Euler with
the OCP's model, its channels are the contract's, and the MCAP reads back whole."""

import numpy as np
import pytest

from exo_core.design.ocp import DesignProblem
from exo_core.design.planar import GRAVITY, build_chain
from exo_core.design.recording import CALIBRATION_S, QUIET_S, RATES_HZ, optimal_recording
from exo_core.design.reference import lab_reference
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def solved():
    ref = lab_reference("S2", 31)
    result = DesignProblem(BUILTIN_SUBJECTS["S2"], "O", ref).solve()
    assert result.stats.success
    return result, ref, optimal_recording(result, ref)


def test_channels_and_rates_are_the_contracts(solved):
    result, ref, rec = solved
    assert rec.info["format"] == "exo-recording/1" and rec.info["scenario"] == "spinal_lift"
    assert rec.info["box"]["mass"] == ref.box_mass and set(rec.info["force_plates"]) == {"feet", "box"}
    duration = CALIBRATION_S + QUIET_S + result.t[-1] + QUIET_S  # calibration, quiet, motion, still
    for topic, rate in (("/force_plate/feet", "plates"), ("/mocap/markers", "markers"), ("/exo/joint_states", "encoders")):
        assert rec.streams[topic].stamps.size == pytest.approx(duration * RATES_HZ[rate], abs=1)
    labels = rec.streams["/mocap/markers"].labels
    for seg in ("pelvis", "trunk_mid", "r_thigh", "l_forearm", "exo_pelvis", "exo_torso_plate", "exo_r_thigh_cuff"):
        assert all(f"{seg}_{k}" in labels for k in (1, 2, 3)), seg


def test_plates_carry_body_exo_and_box_at_rest(solved):
    """Standing still: the feet plate carries the subject + exo (calibration) and, at the end,
    the box too; the box plate carries the box until the hands take it."""
    result, ref, rec = solved
    subject = BUILTIN_SUBJECTS["S2"]
    human = build_human(subject)
    mass = sum(s.mass for s in human.segments.values()) + build_chain(subject, True).mass - build_chain(subject, False).mass
    feet = rec.streams["/force_plate/feet"].force
    box = rec.streams["/force_plate/box"].force
    hands = rec.streams["/box/handle_force"].force
    assert np.allclose(feet[:1000, 2], mass * GRAVITY, rtol=1e-9)
    assert np.allclose(feet[:1000, [0, 1]], 0.0, atol=1e-9)
    assert np.allclose(box[:1000, 2], ref.box_mass * GRAVITY, rtol=1e-9)
    # at the end the subject stands (velocities 0 by the OCP's end condition) holding the box
    assert feet[-1, 2] == pytest.approx((mass + ref.box_mass) * GRAVITY, rel=0.02)
    assert hands[-1, 2] == pytest.approx(ref.box_mass * GRAVITY, rel=0.02)
    # in the build-up the plates and hands share the box weight exactly
    resting = slice(int((CALIBRATION_S + QUIET_S + ref.phases["build_up"][0]) * 1000) + 10,
                    int((CALIBRATION_S + QUIET_S + ref.phases["lift"][0]) * 1000) - 10)
    assert np.allclose(box[resting, 2] + hands[resting, 2], ref.box_mass * GRAVITY, rtol=1e-9)


def test_mcap_reads_back_every_message(solved, tmp_path):
    from exo_msgs_py.mcap_io import BagReader
    from exo_nodes.cli.sim_cmds import write_recording

    _, _, rec = solved
    path = tmp_path / "optimal.mcap"
    count = write_recording(rec, path)
    reader = BagReader(path)
    assert reader.info["subject"]["id"] == "S2"
    assert count == 1 + sum(s.stamps.size for s in rec.streams.values())
    assert reader.summary().message_count == count


def test_the_suites_fitter_recovers_the_optimal_motion_from_the_markers(solved):
    """The first stage of the lift graph (exo_core.kinematics.fit_session, offline) on the
    recording's human clusters gives back the OCP's joint angles within 0.5 deg."""
    from exo_core.design.planar import JOINTS
    from exo_core.design.recording import motion_at
    from exo_core.kinematics.fit_session import SessionSettings, fit_offline

    result, _, rec = solved
    m = rec.streams["/mocap/markers"]
    keep = [k for k, label in enumerate(m.labels) if not label.startswith("exo_")]
    labels = tuple(m.labels[k] for k in keep)
    frames = [(int(s), labels, m.positions[i][keep]) for i, s in enumerate(m.stamps)]
    human = build_human(BUILTIN_SUBJECTS["S2"])
    off = fit_offline(human.model, human.q_neutral(), (0.0, CALIBRATION_S), frames, None, SessionSettings.load())
    q = motion_at(result, (m.stamps - m.stamps[0]) / 1e9)[0]
    for k, joint in enumerate(JOINTS):
        assert np.degrees(np.max(np.abs(off.q[:, human.idx_q[joint]] - q[:, k]))) < 0.5, joint
