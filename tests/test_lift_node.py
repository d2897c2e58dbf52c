"""The lift graph end to end on the bundled stoop lift with the exoskeleton (player ->
kinematic_fitter -> lift_estimator -> recorder, in one process): every fitted frame in gets every
output out with its own stamp, nothing lost or dropped, the outputs carry physics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from exo_msgs_py import convert, topics
from exo_msgs_py.mcap_io import BagReader

pytestmark = [pytest.mark.ros, pytest.mark.slow]
BAGS = Path(__file__).resolve().parents[1] / "bags"


def lift_specs(recording: Path, out: Path, parameters: dict | None = None):
    """What pipelines.lift_pipeline will build (the graph engineer's); the fitted-state topic is
    recorded too, so the test can count the estimator's inputs."""
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC
    from exo_nodes import lift_estimator as le
    from exo_nodes.launcher import NodeSpec, default_graph

    fitted = topics.HUMAN_JOINTS_FITTED
    fitter = NodeSpec("exo_nodes.kinematic_fitter", "kinematic_fitter",
                      {"joint_states_topic": fitted, "model_dir": str(out.parent)},
                      subscribes=(topics.MARKERS,), publishes=(fitted, topics.MARKERS_FITTED, EXO_POSE_TOPIC))
    estimator = NodeSpec("exo_nodes.lift_estimator", "lift_estimator", dict(parameters or {}), subscribes=le.INPUTS,
                         publishes=le.OUTPUTS)
    recorded = [fitted, EXO_POSE_TOPIC, *le.OUTPUTS, topics.DIAGNOSTICS]
    return default_graph(recording, out, recorded, processing=[fitter, estimator])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from exo_nodes.launcher import Launcher

    recording = BAGS / "lift_stoop_exo.mcap"
    out = tmp_path_factory.mktemp("lift") / "out.mcap"
    result = Launcher(lift_specs(recording, out), out).run(in_process=True)
    return recording, out, result


def _messages(path, topic):
    return [m.decode() for m in BagReader(path, require_info=False).messages([topic])]


def test_the_graph_ends_cleanly(run):
    _, _, result = run
    summary = result.summary()
    assert result.ok and not summary["interrupted"]
    assert summary["lost"] == 0
    assert summary["dropped"] == {}


def test_every_fitted_frame_gets_every_output(run):
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC
    from exo_nodes.lift_estimator import OUTPUTS

    _, out, _ = run
    fitted = sorted(convert.header_stamp_ns(m) for m in _messages(out, EXO_POSE_TOPIC))
    assert len(fitted) > 500
    for topic in OUTPUTS:
        assert sorted(convert.header_stamp_ns(m) for m in _messages(out, topic)) == fitted, topic


def test_outputs_carry_the_lift(run):
    recording, out, _ = run
    joints = _messages(out, topics.HUMAN_JOINTS)
    names = list(joints[0].name)
    lumbar = np.array([m.effort[names.index("lumbar_flexion")] for m in joints])
    assert lumbar.min() < -100.0  # the extensors hold the bent trunk and the box
    muscles = _messages(out, topics.MUSCLES)
    mnames = list(muscles[0].name)
    assert {"lumbar_extension_mtg", "hip_r_extension_mtg", "hip_l_flexion_mtg"} <= set(mnames)
    act = np.array([m.position[mnames.index("lumbar_extension_mtg")] for m in muscles])
    assert 0.0 <= act.min() and act.max() <= 1.0 and act.max() > 0.05
    pelvis = _messages(out, topics.contact_topic("pelvis"))
    assert pelvis[0].header.frame_id == "exo_interface_pelvis"
    normal = np.array([m.wrench.force.x for m in pelvis])
    assert normal.max() > 20.0  # the exo pushes on the pelvis from behind in the stoop
    load = _messages(out, topics.LUMBAR_LOAD)
    clbl = np.array([m.effort[1] for m in load])
    plbl = np.array([m.effort[2] for m in load])
    assert np.all(np.diff(clbl) >= 0) and np.all(np.diff(plbl) >= 0)
    assert plbl[-1] == pytest.approx(np.max(np.abs(lumbar)))


def test_live_estimates_follow_the_labs_truth(run):
    """The live path (the fitter's causal states, slope accelerations) against the truth beside
    the bundled recording: lumbar flexion moment within 5 N m RMS (measured 2-3.5 N m on lab
    lifts; the offline path of `exo compare` reaches ~0.7), pelvis normal force within 10 % at
    its truth peak's instant."""
    recording, out, _ = run
    truth = np.load(recording.with_name(f"{recording.stem}.truth.npz"))
    first = min(m.log_time_ns for m in BagReader(recording).messages([topics.MARKERS]))
    joints = _messages(out, topics.HUMAN_JOINTS)
    t = (np.array([convert.header_stamp_ns(m) for m in joints]) - first) * 1e-9
    at = np.clip(np.searchsorted(truth["time"] - truth["time"][0], t - 1e-6), 0, truth["time"].size - 1)
    names = list(joints[0].name)
    est = np.array([m.effort[names.index("lumbar_flexion")] for m in joints])
    true = truth["tau"][:, list(truth["joint_names"]).index("lumbar_flexion")][at]
    assert np.sqrt(np.mean((est - true) ** 2)) < 5.0
    pelvis = np.array([m.wrench.force.x for m in _messages(out, topics.contact_topic("pelvis"))])
    true_pelvis = truth["contact_pelvis_force"][:, 0][at]
    k = int(np.argmax(np.abs(true_pelvis)))
    assert abs(pelvis[k] / true_pelvis[k] - 1.0) < 0.10


def test_without_the_exo_the_human_outputs_only(tmp_path):
    """The bundled lift without the exoskeleton: no exo plate is fitted, so the node estimates
    the human alone: joint states, MTGs and lumbar load for every fitted frame, no contacts."""
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC
    from exo_nodes.launcher import Launcher

    recording = BAGS / "lift_stoop_no_exo.mcap"
    out = tmp_path / "bare.mcap"
    result = Launcher(lift_specs(recording, out), out).run(in_process=True)
    assert result.ok and result.summary()["dropped"] == {}
    fitted = sorted(convert.header_stamp_ns(m) for m in _messages(out, EXO_POSE_TOPIC))
    assert len(fitted) > 500
    for topic in (topics.HUMAN_JOINTS, topics.MUSCLES, topics.LUMBAR_LOAD):
        assert sorted(convert.header_stamp_ns(m) for m in _messages(out, topic)) == fitted, topic
    for topic in (topics.EXO_SUPPORT, topics.contact_topic("pelvis")):
        assert _messages(out, topic) == [], topic
